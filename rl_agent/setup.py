"""Setup script of the rl_agent package (metadata in setup.cfg)."""

from setuptools import setup

setup()
