"""Figures of evaluation results (matplotlib, headless: functions return Figures).

Figures are built without pyplot, each on its own Agg canvas: nothing depends on (or changes) the
global backend, and no figure lingers in pyplot's registry. In a notebook, ``display(fig)``.

- :func:`plot_missions`: distribution of successful missions per policy, one panel per
  (fleet size, max distance).
- :func:`plot_failure_shares`: which component failed first, share per component and policy
  (the paper's Table 2 analogue).
- :func:`plot_health_trace`: component healths of one episode, one panel per UAV.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from functools import partial
from pathlib import Path

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

from .harness import EvaluationResult, HealthTrace, trace_episode
from .registry import make_policy
from .results_io import write_file

PANEL_SIZE = (4.2, 3.2)
"""Inches per panel."""
MAX_COLUMNS = 3


def _grid(n: int) -> tuple[Figure, np.ndarray]:
    cols = min(n, MAX_COLUMNS)
    rows = math.ceil(n / cols)
    fig = Figure(figsize=(PANEL_SIZE[0] * cols, PANEL_SIZE[1] * rows))
    FigureCanvasAgg(fig)
    axes = fig.subplots(rows, cols, squeeze=False)
    for ax in axes.ravel()[n:]:
        ax.set_visible(False)
    return fig, axes.ravel()


def _title(r: EvaluationResult) -> str:
    return f"N = {r.n_uavs}, D < {r.max_distance:g}, {r.episodes} episodes"


def plot_missions(results: Sequence[EvaluationResult]) -> Figure:
    """Box plots of successful missions per policy (privileged ones marked *)."""
    fig, axes = _grid(len(results))
    for ax, r in zip(axes, results, strict=False):
        names = r.policies
        ax.boxplot([r.metrics[p].missions for p in names], showmeans=True)
        ax.set_xticks(range(1, len(names) + 1))
        ax.set_xticklabels(
            [p + ("*" if r.privileged.get(p) else "") for p in names], rotation=30, ha="right"
        )
        ax.set_ylabel("successful missions")
        ax.set_title(_title(r), fontsize=9)
    fig.suptitle("Missions completed per episode (* = privileged ceiling)")
    fig.tight_layout()
    return fig


def plot_failure_shares(results: Sequence[EvaluationResult]) -> Figure:
    """Grouped bars: share of failed episodes whose first failure was each component."""
    fig, axes = _grid(len(results))
    for ax, r in zip(axes, results, strict=False):
        names = r.policies
        width = 0.8 / len(names)
        x = np.arange(len(r.component_names))
        for k, p in enumerate(names):
            ax.bar(x + (k - (len(names) - 1) / 2) * width, 100 * r.failure_shares(p), width,
                   label=p)  # fmt: skip
        ax.set_xticks(x)
        ax.set_xticklabels(r.component_names, rotation=60, ha="right", fontsize=7)
        ax.set_ylabel("first failures (%)")
        ax.set_title(_title(r), fontsize=9)
    axes[0].legend(fontsize=7)
    fig.suptitle("Which component fails first (paper Table 2 analogue)")
    fig.tight_layout()
    return fig


def plot_health_trace(trace: HealthTrace, title: str = "") -> Figure:
    """Every component's health over one episode, one panel per UAV; share on a twin axis."""
    t, n, c = trace.health.shape
    fig, axes = _grid(n)
    missions = np.arange(t)
    for i, ax in enumerate(axes[:n]):
        for j in range(c):
            ax.plot(missions, trace.health[:, i, j], lw=1, label=trace.component_names[j])
        ax.axhline(0.0, color="k", lw=0.5)
        share = ax.twinx()
        share.step(missions[:-1], trace.allocation[:, i], where="post", color="0.6", lw=0.8)
        share.set_ylim(0, 1)
        share.set_ylabel("share", color="0.5", fontsize=8)
        failed = " (failed first)" if i == trace.failed_uav else ""
        ax.set_title(f"UAV {i}{failed}", fontsize=9)
        ax.set_xlabel("mission")
        ax.set_ylabel("health")
    axes[0].legend(fontsize=6, ncol=2)
    fig.suptitle(title or f"Health trajectories, {trace.missions} missions")
    fig.tight_layout()
    return fig


def save_all(
    results: Sequence[EvaluationResult], out_dir: Path | str, trace_policy: str = "wear_aware"
) -> list[Path]:
    """Write the three figures as PNGs into ``out_dir``; the paths written.

    The health trace is episode 0 of the first result, flown by ``trace_policy``.
    """
    if not results:
        raise ValueError("save_all needs at least one EvaluationResult")
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    first = results[0]
    trace = trace_episode(make_policy(trace_policy), first.n_uavs, first.max_distance, first.seed)
    figures = {
        "missions.png": plot_missions(results),
        "first_failures.png": plot_failure_shares(results),
        "health_trace.png": plot_health_trace(
            trace, f"{trace_policy}, N = {first.n_uavs}, episode 0 of seed {first.seed}"
        ),
    }
    paths = []
    for name, fig in figures.items():
        write_file(out / name, partial(fig.savefig, format="png", dpi=110))
        paths.append(out / name)
    return paths
