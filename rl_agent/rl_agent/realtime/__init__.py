"""The real-time architecture: model learning and planning threads beside the acting thread."""

from rl_agent.realtime.parallel import RealTimePlanner, RealTimeStats
from rl_agent.realtime.workers import Worker, WorkerError

__all__ = ["RealTimePlanner", "RealTimeStats", "Worker", "WorkerError"]
