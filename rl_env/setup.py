"""Setup script of the rl_env package (metadata in setup.cfg)."""

from setuptools import setup

setup()
