"""Training curves in the paper's Figure 3 style: rolling mean over 10 episodes, std band."""

from __future__ import annotations

import os
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from allocator.run_directory import RunDirectory, read_log
from baselines.results_io import write_file

WINDOW = 10


def rolling(values: np.ndarray, window: int = WINDOW) -> tuple[np.ndarray, np.ndarray]:
    """Trailing rolling mean and std (shorter windows at the start)."""
    means = np.empty(len(values))
    stds = np.empty(len(values))
    for i in range(len(values)):
        chunk = values[max(0, i - window + 1) : i + 1]
        means[i], stds[i] = chunk.mean(), chunk.std()
    return means, stds


def read_episodes(
    path: str | os.PathLike, column: str = "missions"
) -> tuple[np.ndarray, np.ndarray]:
    """(training step at episode end, ``column``: missions completed or the return) from a
    run's episodes.csv; ``ValueError`` naming the file and line of a malformed row."""
    log = read_log(path)
    return log.column("step").astype(int), log.column(column)


def training_curve(
    episode_files: Sequence[str | os.PathLike],
    out: str | os.PathLike,
    title: str = "",
    labels: Sequence[str] | None = None,
    column: str = "missions",
) -> Path:
    """One curve per run: missions completed (or ``column``: "return") vs training step,
    rolling mean +- std."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=(6.4, 4.0))
    FigureCanvasAgg(fig)
    ax = fig.add_subplot()
    for k, path in enumerate(episode_files):
        steps, missions = read_episodes(path, column)
        if not len(steps):
            continue
        mean, std = rolling(missions)
        label = labels[k] if labels else Path(path).parent.name
        (line,) = ax.plot(steps, mean, lw=1.2, label=label)
        ax.fill_between(steps, mean - std, mean + std, color=line.get_color(), alpha=0.2)
    ax.set_xlabel("training step")
    what = "missions completed" if column == "missions" else "episode return"
    ax.set_ylabel(f"{what} (rolling mean of {WINDOW} episodes)")
    ax.set_title(title)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7)
    fig.tight_layout()
    out = Path(out)
    write_file(out, lambda f: fig.savefig(f, format="png", dpi=120))
    return out


def plot_run(run: RunDirectory) -> None:
    """A run's ``training_curve.png`` from its episodes.csv (missions on v0, the return on v1)."""
    episodes = run.path / "episodes.csv"
    if episodes.exists():
        title = f"N = {run.config['n_uavs']}, {run.config['sac']['policy']}"
        column = "return" if run.config["env"] == "uav_fleet_v1" else "missions"
        training_curve([episodes], run.path / "training_curve.png", title=title, column=column)
