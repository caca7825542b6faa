"""Setup script of the rl_experiment package (metadata in setup.cfg)."""

from setuptools import setup

setup()
