"""Reinforcement-learning agents, a registry of them by name, and the ROS 2 agent node.

Agents live in ``rl_agent.agents``, the registry in ``rl_agent.registry`` and the agent
node in ``rl_agent.nodes``.

Everything but ``rl_agent.nodes`` imports without ROS.
"""

from rl_agent.registry import AGENTS, agent_options, make_agent

__all__ = ["AGENTS", "agent_options", "make_agent"]
