"""Setup script of the car_interface package (metadata in setup.cfg)."""

from setuptools import setup

setup()
