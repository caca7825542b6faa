"""The learning curve: mean reward per episode over seeds, with its 95% t-interval."""

from __future__ import annotations

from pathlib import Path

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure
from matplotlib.ticker import MaxNLocator

from rl_experiment.results import Summary


def plot_curve(path: Path, summary: Summary, title: str, xlabel: str = "episode") -> None:
    """Write the learning curve of ``summary`` as a PNG at ``path`` (Agg, no display needed)."""
    episodes = np.arange(1, len(summary.mean) + 1)
    figure = Figure(figsize=(6.4, 3.6), dpi=100, layout="constrained")
    FigureCanvasAgg(figure)
    axes = figure.subplots()
    axes.plot(episodes, summary.mean, color="tab:blue", linewidth=1.5, label="mean")
    if summary.seeds > 1:
        low, high = summary.mean - summary.ci95, summary.mean + summary.ci95
        axes.fill_between(episodes, low, high, color="tab:blue", alpha=0.25, linewidth=0,
                          label="95% t-interval")
        axes.legend(loc="lower right", frameon=False)
    axes.set_title(f"{title} ({summary.seeds} seed{'s' * (summary.seeds > 1)})")
    axes.set_xlabel(xlabel)
    axes.xaxis.set_major_locator(MaxNLocator(integer=True))
    axes.set_ylabel("reward")
    axes.grid(alpha=0.3)
    figure.savefig(path)
