"""Training curves of the allocator runs in the paper's Figure 3 style, one panel per fleet size.

    python scripts/plot_training_curves.py runs/allocators --out results/training_curves.png

One row per action mode (residual, the default, and the paper's direct actions), one panel per
fleet size, one line per policy family: each seed's missions per training episode averaged in
bins of training steps, then the median over the family's seeds, with a band from the lowest to
the highest seed. A family keeps its colour in every panel; the legend is shared. The y-axis
spans the curves after the warm-up (shaded, with the critic burn-in: the actor does not learn
there), so the short episodes that end first do not set the scale. Training episodes fly the
stochastic policy, so they sit below the deterministic evaluations.
"""

from __future__ import annotations

import argparse
import math
import sys
from pathlib import Path
from typing import NamedTuple

if __package__ in (None, ""):
    sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure
from matplotlib.lines import Line2D
from matplotlib.patches import Patch

from allocator.plots import read_episodes
from allocator.run_directory import read_run_config
from baselines.results_io import write_file

MIN_EPISODES_PER_BIN = 20
"""A seed's episodes per bin of training steps, on average (wider bins for fewer episodes)."""
MAX_BINS = 50
"""Most bins of a panel (more only show the noise of the episodes)."""
SPARSE_BIN = 0.25
"""A seed's bin with fewer episodes than this fraction of its typical bin is left out: the
first episodes to end are the short ones, so the first bins' means are biased low."""
WARMUP_COLOR, BURN_IN_COLOR = "0.82", "0.92"
BAND_ALPHA = 0.18


class Run(NamedTuple):
    family: str
    seed: int
    steps: np.ndarray
    missions: np.ndarray


class Panel:
    """The runs of one (action mode, fleet size)."""

    def __init__(self, action: str, n_uavs: int) -> None:
        self.action, self.n_uavs = action, n_uavs
        self.runs: list[Run] = []
        self.total_steps = self.warmup_steps = 0
        self.actor_start = 0
        """The first step at which the actor learns (after the warm-up and the critic burn-in)."""


def read_panels(runs: Path) -> list[Panel]:
    """Every run with an episodes.csv in ``runs``, grouped per (action mode, fleet size)."""
    if not runs.is_dir():
        raise ValueError(f"{runs} is not a directory of runs")
    found = sorted(p for p in runs.iterdir() if (p / "episodes.csv").is_file())
    if not found:
        raise ValueError(f"no run with an episodes.csv in {runs}")
    panels: dict[tuple[str, int], Panel] = {}
    for run in found:
        cfg = read_run_config(run / "config.json")
        features = cfg["features"]
        action = ("direct actions" if features["action"] == "direct"
                  else f"residual actions on {features['prior']}")  # fmt: skip
        n = int(cfg["n_uavs"])
        panel = panels.setdefault((action, n), Panel(action, n))
        steps, missions = read_episodes(run / "episodes.csv")
        panel.runs.append(Run(cfg["sac"]["policy"], int(cfg["seed"]), steps, missions))
        burn_in = cfg["update_every"] * math.ceil(cfg["actor_delay"] / cfg["updates_per_step"])
        panel.total_steps = max(
            panel.total_steps, int(cfg["total_steps"]), int(steps.max(initial=0))
        )
        panel.warmup_steps = max(panel.warmup_steps, int(cfg["warmup_steps"]))
        panel.actor_start = max(panel.actor_start, int(cfg["warmup_steps"]) + burn_in)
    return list(panels.values())


def nice_width(width: float) -> float:
    """The smallest of 1, 2, 2.5 or 5 times a power of ten that is at least ``width``."""
    power = 10.0 ** math.floor(math.log10(width))
    return next(k * power for k in (1, 2, 2.5, 5, 10) if k * power >= width)


def bin_edges(panel: Panel) -> np.ndarray:
    """Common bins of training steps for the panel's runs, of a round width: at most
    ``MAX_BINS``, ``MIN_EPISODES_PER_BIN`` episodes per bin for its run with the fewest."""
    fewest = min(len(r.steps) for r in panel.runs)
    total = max(panel.total_steps, 1)
    bins = max(1, min(MAX_BINS, fewest // MIN_EPISODES_PER_BIN))
    width = nice_width(total / bins)
    return np.arange(0, total + width, width)[: math.ceil(total / width) + 1]


def binned_mean(steps: np.ndarray, values: np.ndarray, edges: np.ndarray) -> np.ndarray:
    """Mean of ``values`` per bin of ``steps``; NaN where a bin has fewer than ``SPARSE_BIN``
    times the median count of the bins."""
    k = np.clip(np.searchsorted(edges, steps, side="right") - 1, 0, len(edges) - 2)
    counts = np.bincount(k, minlength=len(edges) - 1)
    sums = np.bincount(k, weights=values, minlength=len(edges) - 1)
    enough = (counts > 0) & (counts >= SPARSE_BIN * np.median(counts))
    return np.where(enough, sums / np.maximum(counts, 1), np.nan)


def family_curve(runs: list[Run], edges: np.ndarray) -> tuple[np.ndarray, ...]:
    """(median, lowest, highest) over the seeds of their binned means, per bin."""
    per_seed = np.array([binned_mean(r.steps, r.missions, edges) for r in runs])
    seen = ~np.isnan(per_seed).all(axis=0)
    median, low, high = (np.full(per_seed.shape[1], np.nan) for _ in range(3))
    median[seen] = np.nanmedian(per_seed[:, seen], axis=0)
    low[seen] = np.nanmin(per_seed[:, seen], axis=0)
    high[seen] = np.nanmax(per_seed[:, seen], axis=0)
    return median, low, high


def family_colors(panels: list[Panel]) -> dict[str, str]:
    """One colour per policy family, the same in every panel."""
    families = sorted({r.family for p in panels for r in p.runs})
    return {f: f"C{k % 10}" for k, f in enumerate(families)}


def figure(panels: list[Panel]) -> Figure:
    """The figure: one row per action mode (residual on top), one column per fleet size."""
    actions = sorted({p.action for p in panels}, reverse=True)  # residual (the default) on top
    sizes = sorted({p.n_uavs for p in panels})
    colors = family_colors(panels)
    fig = Figure(figsize=(4.4 * len(sizes), 3.3 * len(actions) + 0.9), layout="constrained")
    FigureCanvasAgg(fig)
    axes = fig.subplots(len(actions), len(sizes), squeeze=False)
    for ax in axes.ravel():
        ax.set_visible(False)
    for panel in sorted(panels, key=lambda p: (actions.index(p.action), p.n_uavs)):
        ax = axes[actions.index(panel.action), sizes.index(panel.n_uavs)]
        ax.set_visible(True)
        edges = bin_edges(panel)
        centres = (edges[:-1] + edges[1:]) / 2
        ax.axvspan(0, panel.warmup_steps, color=WARMUP_COLOR, lw=0, zorder=0)
        ax.axvspan(panel.warmup_steps, panel.actor_start, color=BURN_IN_COLOR, lw=0, zorder=0)
        after_warmup = centres >= panel.warmup_steps
        shown = []
        seeds = set()
        for family in sorted({r.family for r in panel.runs}):
            runs = [r for r in panel.runs if r.family == family]
            seeds.add(len(runs))
            median, low, high = family_curve(runs, edges)
            ax.fill_between(centres, low, high, color=colors[family], alpha=BAND_ALPHA, lw=0)
            ax.plot(centres, median, color=colors[family], lw=1.6)
            shown += [low[after_warmup], high[after_warmup]]
        values = np.concatenate(shown)
        values = values[np.isfinite(values)]
        if values.size:
            lo, hi = float(values.min()), float(values.max())
            margin = 0.06 * (hi - lo or max(abs(hi), 1.0))
            ax.set_ylim(lo - margin, hi + margin)
        ax.set_xlim(0, panel.total_steps)
        each = "/".join(str(s) for s in sorted(seeds))
        ax.set_title(f"{panel.n_uavs} UAVs, {panel.action}\n({each} seeds per family)", fontsize=9)
        ax.set_xlabel("training step")
        width = edges[1] - edges[0]
        ax.set_ylabel(f"missions per episode\n(mean per {width:.0f} steps)", fontsize=8)
        ax.grid(alpha=0.3)
    handles: list = [
        (Patch(color=colors[f], alpha=BAND_ALPHA, lw=0), Line2D([], [], color=colors[f], lw=1.6))
        for f in colors
    ]
    labels = list(colors)
    handles += [Patch(color=WARMUP_COLOR), Patch(color=BURN_IN_COLOR)]
    labels += ["warm-up", "critic burn-in (the actor does not learn yet)"]
    fig.legend(handles, labels, loc="outside upper center", ncol=len(labels), fontsize=8,
               title="policy family: median over seeds, band from the lowest to the highest seed",
               title_fontsize=8, frameon=False)  # fmt: skip
    return fig


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("runs", type=Path, help="a directory of allocator runs (episodes.csv)")
    parser.add_argument("--out", type=Path, default=Path("results/training_curves.png"))
    args = parser.parse_args(argv)
    try:
        panels = read_panels(args.runs)
    except (ValueError, KeyError) as err:
        parser.error(str(err))
    fig = figure(panels)
    write_file(args.out, lambda f: fig.savefig(f, format="png", dpi=110))
    print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
