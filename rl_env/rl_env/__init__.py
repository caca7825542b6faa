"""Benchmark domains of the TEXPLORE release, a registry by name, and the ROS 2 env node.

Domains live in ``rl_env.envs``, the registry of the original's names in ``rl_env.registry``
and the env node in ``rl_env.nodes``.

Everything but ``rl_env.nodes`` imports without ROS.
"""

from rl_env.registry import ENVIRONMENTS, make, option_specs

__all__ = ["ENVIRONMENTS", "make", "option_specs"]
