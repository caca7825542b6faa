"""Runs an agent against an environment in one process, without message passing.

``rl_experiment.cli`` is the ``experiment`` command; ``config`` resolves an experiment's
options through the agent and environment registries, ``runner`` is the episode loop,
``sweep`` runs trials in this process, worker processes or on Ray, ``results`` and ``plot``
write the files. Nothing here imports ROS.
"""

from rl_experiment.config import ExperimentConfig, resolve
from rl_experiment.runner import trial

__all__ = ["ExperimentConfig", "resolve", "trial"]
