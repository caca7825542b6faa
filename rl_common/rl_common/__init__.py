"""Shared interfaces, data types and seeding for texplore-ros2.

Everything here except :mod:`rl_common.ros` is plain Python and numpy: it imports without ROS.
"""

from rl_common.experience import EnvDescription, Experience
from rl_common.interfaces import Agent, Environment, InvalidActionError
from rl_common.seeding import make_rng

__all__ = [
    "Agent",
    "EnvDescription",
    "Environment",
    "Experience",
    "InvalidActionError",
    "make_rng",
]
