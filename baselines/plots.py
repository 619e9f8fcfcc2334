"""Figures of evaluation results (matplotlib, headless: functions return Figures).

Figures are built without pyplot, each on its own Agg canvas: nothing depends on (or changes) the
global backend, and no figure lingers in pyplot's registry. In a notebook, ``display(fig)``.

- :func:`plot_missions`: distribution of successful missions per policy, one panel per
  (fleet size, max distance).
- :func:`plot_failure_shares`: which component failed first, share per component and policy
  (the paper's Table 2 analogue).
- :func:`plot_health_trace`: component healths of one episode, one panel per UAV, titled with
  what the episode shows (:func:`crossing_titles`).

Legends sit below the panels (figure legends, constrained layout), never on bars or curves.
"""

from __future__ import annotations

import math
import textwrap
from collections.abc import Sequence
from functools import partial
from pathlib import Path

import numpy as np
from matplotlib.axes import Axes
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

from .harness import EvaluationResult, HealthTrace, trace_episode
from .registry import make_policy
from .results_io import write_file

PANEL_SIZE = (4.2, 3.2)
"""Inches per panel."""
MAX_COLUMNS = 3
LEGEND_ENTRIES_PER_PANEL = 3
"""Legend entries per row of a figure legend, per panel column (keeps it within the figure)."""
LEGEND_ROW_HEIGHT = 0.2
"""Inches added to a figure per row of its legend below the panels."""
TITLE_CHARS_PER_INCH_AT_1PT = 130
"""Where a figure's title is wrapped: characters per inch of figure width times the font size
in points (about 13 characters an inch at 10 pt)."""


def _grid(
    n: int, extra_height: float = 0.0, constrained: bool = False
) -> tuple[Figure, np.ndarray]:
    """``n`` panels (and ``extra_height`` inches, e.g. for a legend below them)."""
    cols = min(n, MAX_COLUMNS)
    rows = math.ceil(n / cols)
    fig = Figure(
        figsize=(PANEL_SIZE[0] * cols, PANEL_SIZE[1] * rows + extra_height),
        layout="constrained" if constrained else None,
    )
    FigureCanvasAgg(fig)
    axes = fig.subplots(rows, cols, squeeze=False)
    for ax in axes.ravel()[n:]:
        ax.set_visible(False)
    return fig, axes.ravel()


def _legend_shape(n_entries: int, n_panels: int) -> tuple[int, int]:
    """``(columns, rows)`` of a legend of ``n_entries`` below ``n_panels`` panels."""
    widest = max(1, LEGEND_ENTRIES_PER_PANEL * min(n_panels, MAX_COLUMNS))
    rows = math.ceil(n_entries / widest)
    return math.ceil(n_entries / rows), rows


def _legend_below(fig: Figure, ax: Axes, ncol: int) -> None:
    """``ax``'s entries as one figure legend below all panels: it covers no bar or curve."""
    handles, labels = ax.get_legend_handles_labels()
    fig.legend(handles, labels, loc="outside lower center", ncol=ncol, fontsize=7, frameon=False)


def _suptitle(fig: Figure, text: str, fontsize: float) -> None:
    """``text`` as the figure's title, each line wrapped to the figure's width."""
    width = max(20, int(TITLE_CHARS_PER_INCH_AT_1PT / fontsize * fig.get_figwidth()))
    wrapped = "\n".join(textwrap.fill(line, width) for line in text.split("\n"))
    fig.suptitle(wrapped, fontsize=fontsize)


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
    """Grouped bars: share of failed episodes whose first failure was each component.

    The policies' legend is a figure legend below the panels."""
    ncol, rows = _legend_shape(len(results[0].policies), len(results))
    fig, axes = _grid(len(results), LEGEND_ROW_HEIGHT * rows, constrained=True)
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
    _legend_below(fig, axes[0], ncol)
    _suptitle(fig, "Which component fails first (paper Table 2 analogue)", 12)
    return fig


def crossing_titles(trace: HealthTrace) -> tuple[str, list[str]]:
    """What a health trace shows, in words: ``(summary, one title per UAV)``.

    The UAVs that crossed 0 are those with a component below 0 after the last mission (an episode
    ends with the first mission in which any component crosses 0, so all of them crossed in that
    one). Which crossing came first, the failure that ended the episode, is the env's own
    attribution, ``trace.failed_uav`` / ``trace.failed_component``
    (``MaintenanceOutcome.first_failure``: crossings ordered on the mission's timeline,
    ``MissionParams.segment_order``); it need not be the lowest health at the mission's end.
    ``trace.failed_uav < 0``: truncated, nothing crossed.
    """
    n = trace.health.shape[1]
    last = trace.missions
    below = trace.health[-1] < 0  # (N, C) after the last mission
    first_uav = trace.failed_uav
    if first_uav < 0:
        summary = f"no component crossed 0 in {last} missions (truncated)"
        return summary, [f"UAV {i}" for i in range(n)]
    below[first_uav, trace.failed_component] = True
    crossed = np.flatnonzero(below.any(axis=1))
    component = trace.component_names[trace.failed_component]
    first = f"UAV {first_uav}'s {component}"
    if len(crossed) > 1:
        listed = ", ".join(map(str, crossed[:-1])) + f" and {crossed[-1]}"
        who = f"all {n} UAVs" if len(crossed) == n else f"UAVs {listed}"
        summary = (
            f"{who} crossed 0 in mission {last}, the last; "
            f"{first} crossed first and ended the episode"
        )
    elif (k := int(below[first_uav].sum())) > 1:
        summary = (
            f"only UAV {first_uav} crossed 0, in mission {last}: {k} of its components; "
            f"its {component} crossed first and ended the episode"
        )
    else:
        only = "only " if n > 1 else ""
        summary = f"{only}{first} crossed 0, in mission {last}, and ended the episode"
    several = int(below.sum()) > 1
    titles = []
    for i in range(n):
        if i == first_uav:
            titles.append(f"UAV {i}: {component} crossed 0" + (" first" if several else ""))
        elif i in crossed:
            titles.append(f"UAV {i}: also crossed 0 in mission {last}")
        else:
            titles.append(f"UAV {i}")
    return summary, titles


def plot_health_trace(trace: HealthTrace, title: str = "") -> Figure:
    """Every component's health over one episode, one panel per UAV; the UAV's share of each
    mission as grey shading on a twin axis (right).

    The figure's title is ``title`` (default: the mission count) over :func:`crossing_titles`'s
    summary, the panels' titles are its per-UAV titles; the components' legend is a figure legend
    below the panels.
    """
    t, n, c = trace.health.shape
    ncol, rows = _legend_shape(c, n)
    fig, axes = _grid(n, LEGEND_ROW_HEIGHT * rows + 0.3, constrained=True)
    summary, panel_titles = crossing_titles(trace)
    missions = np.arange(t)
    for i, ax in enumerate(axes[:n]):
        for j in range(c):
            ax.plot(missions, trace.health[:, i, j], lw=1, label=trace.component_names[j])
        ax.axhline(0.0, color="k", lw=0.5)
        share = ax.twinx()  # the share as grey shading behind the curves
        share.set_zorder(ax.get_zorder() - 1)
        ax.patch.set_visible(False)
        share.fill_between(missions, np.append(trace.allocation[:, i], trace.allocation[-1, i]),
                           step="post", color="0.88", lw=0)  # fmt: skip
        share.set_ylim(0, 1)
        share.set_ylabel("share", color="0.5", fontsize=8)
        ax.set_title(panel_titles[i], fontsize=9)
        ax.set_xlabel("mission")
        ax.set_ylabel("health")
    _legend_below(fig, axes[0], ncol)
    heading = title or f"Health trajectories, {trace.missions} missions"
    _suptitle(fig, f"{heading}\n{summary}", 10)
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
