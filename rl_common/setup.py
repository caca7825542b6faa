"""Setup script of the rl_common package (metadata in setup.cfg)."""

from setuptools import setup

setup()
