"""Training curves of the set allocator per fleet size (issue 17): each run's deterministic
evaluations during training, one panel per size it trained on.

    python scripts/plot_set_curves.py runs/set-gs15 runs/v1 --out results/set-allocator-curves.png

One row per directory of runs (``*/eval.csv`` of ``allocator/train.py --arch set``): on
uav_fleet_v0 the missions against ``proportional``, on uav_fleet_v1 the return against
``wear_aware+life10``, paired on the run's evaluation episodes (seed 1000003, not the reported
ones): the median over the seeds (thick) with the band of their middle half, each seed a thin
line in its own colour, 0 (as good as the baseline) a black line. The critic burn-in's
evaluations (the untrained actor) are left out.

Each panel's y-range is that of its later evaluations (the second half of its steps, clear
outliers left out: beyond 3 interquartile ranges), with 0, widened to the earlier values that
lie within one such range of it. A value beyond it is drawn as a triangle at the edge, in its
seed's colour, and annotated with the value, so one seed's collapse or the untrained start does
not flatten where the curves end.
"""

from __future__ import annotations

import argparse
import csv
import sys
from pathlib import Path
from typing import NamedTuple

if __package__ in (None, ""):
    sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import numpy as np
from matplotlib.axes import Axes
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure
from matplotlib.lines import Line2D
from matplotlib.patches import Patch

from allocator.run_directory import actor_learned, read_run_config
from baselines.results_io import write_file

OUTLIER_FENCE = 3.0
"""Later values beyond this many interquartile ranges from the quartiles are outliers."""
REACH = 0.5
"""Earlier values within this many times the later values' range of it widen the y-range."""
CROWDED = 0.3
"""Annotations of steps closer than this fraction of the axis width are stacked..."""
STACK = 3
"""...on this many levels."""
MEDIAN_COLOR = "black"


class Series(NamedTuple):
    seed: str
    steps: np.ndarray
    values: np.ndarray


class Row(NamedTuple):
    env: str
    versus: str
    """What the values are (the quantity minus the baseline)."""
    sizes: list[int]
    per_size: dict[int, list[Series]]

    @property
    def label(self) -> str:
        return f"{self.env}: {self.versus}"


def curves(runs: Path) -> Row:
    """A directory of set runs: per fleet size, each seed's evaluations after the burn-in."""
    if not runs.is_dir():
        raise ValueError(f"{runs} is not a directory of runs")
    found = sorted(p for p in runs.iterdir() if (p / "eval.csv").is_file())
    if not found:
        raise ValueError(f"no run with an eval.csv in {runs}")
    per_size: dict[int, list[Series]] = {}
    envs = set()
    for run in found:
        cfg = read_run_config(run / "config.json")
        if cfg["arch"] != "set":
            raise ValueError(f"{run} is not an arch 'set' run")
        envs.add(cfg["env"])
        with (run / "eval.csv").open(newline="") as f:
            rows = [
                r for r in csv.DictReader(f)
                if actor_learned(int(r["step"]), cfg["warmup_steps"], cfg["updates_per_step"],
                                 cfg["update_every"], cfg["actor_delay"])
            ]  # fmt: skip
        for n in cfg["n_uavs_list"]:
            if rows and f"n{n}_diff_mean" not in rows[0]:
                raise ValueError(f"{run}/eval.csv has no column n{n}_diff_mean (not a set run's)")
            steps = np.array([int(r["step"]) for r in rows], dtype=int)
            diff = np.array([float(r[f"n{n}_diff_mean"]) for r in rows])
            per_size.setdefault(n, []).append(Series(f"seed {cfg['seed']}", steps, diff))
    if len(envs) != 1:
        raise ValueError(f"{runs} mixes runs of {sorted(envs)}: one env per directory")
    env = envs.pop()
    versus = "missions − proportional" if env == "uav_fleet_v0" else "return − wear_aware+life10"
    return Row(env, versus, sorted(per_size), per_size)


def seed_summary(series: list[Series]) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """(steps, median, lower and upper quartile) over the seeds evaluated at each step."""
    steps = np.unique(np.concatenate([s.steps for s in series]))
    stats = []
    for t in steps:
        at = np.array([v for s in series for v in s.values[s.steps == t]])
        stats.append(np.percentile(at, [50, 25, 75]))
    median, q1, q3 = np.array(stats).reshape(-1, 3).T
    return steps, median, q1, q3


def y_limits(steps: np.ndarray, values: np.ndarray, pad: float = 0.08) -> tuple[float, float]:
    """The y-range of a panel's points (every seed's): that of the later half of the steps
    without their clear outliers (``OUTLIER_FENCE``) and with 0, widened to the values within
    ``REACH`` times that range of it, and padded."""
    steps, values = np.asarray(steps), np.asarray(values, dtype=float)
    finite = np.isfinite(values)
    steps, values = steps[finite], values[finite]
    if not values.size:
        return -1.0, 1.0
    late = values[steps > (steps.min() + steps.max()) / 2]
    if not late.size:  # a single step
        late = values
    q1, q3 = np.percentile(late, [25, 75])
    iqr = q3 - q1
    if iqr > 0:
        late = late[(late >= q1 - OUTLIER_FENCE * iqr) & (late <= q3 + OUTLIER_FENCE * iqr)]
    lo, hi = min(float(late.min()), 0.0), max(float(late.max()), 0.0)
    span = hi - lo or max(abs(lo), abs(hi), 1.0)
    near = values[(values >= lo - REACH * span) & (values <= hi + REACH * span)]
    lo, hi = min(lo, float(near.min())), max(hi, float(near.max()))
    margin = pad * (hi - lo or span)
    return lo - margin, hi + margin


def short(value: float) -> str:
    """A value for an annotation: 3 significant figures at most, thousands as k."""
    size = abs(value)
    if size >= 10_000:
        text = f"{value / 1000:.0f}k"
    elif size >= 1000:
        text = f"{value / 1000:.1f}k"
    elif size >= 10:
        text = f"{value:.0f}"
    else:
        text = f"{value:.2g}" if size < 1 else f"{value:.1f}"
    return text.replace("-", "−")


def mark_out_of_range(ax: Axes, series: list[Series], colors: dict[str, str]) -> list[str]:
    """Triangles at the y-edges for the points beyond the axis, each step's annotated with
    their values (stacked where steps are close); the annotations' texts."""
    lo, hi = ax.get_ylim()
    x0, x1 = ax.get_xlim()
    texts = []
    for side, edge, marker, sign in (("low", lo, "v", 1), ("high", hi, "^", -1)):
        beyond: dict[int, list[tuple[str, float]]] = {}
        for s in series:
            out = s.values < lo if side == "low" else s.values > hi
            for t, v in zip(s.steps[out], s.values[out], strict=True):
                beyond.setdefault(int(t), []).append((s.seed, float(v)))
                ax.plot([t], [edge], marker=marker, ms=6, color=colors[s.seed], mec="k",
                        mew=0.5, ls="none", clip_on=False, zorder=5)  # fmt: skip
        level, before = 0, -1.0
        for t, points in sorted(beyond.items()):
            values = sorted(v for _, v in points)
            if len(points) == 1:
                text = f"{points[0][0]}: {short(values[0])}"
            else:
                text = f"{len(points)} seeds: {short(values[0])}…{short(values[-1])}"
            where = (t - x0) / ((x1 - x0) or 1.0)
            level = (level + 1) % STACK if where - before < CROWDED else 0
            before = where
            ha = "left" if where < 0.2 else "right" if where > 0.8 else "center"
            ax.annotate(text, (t, edge), xytext=(0, sign * (7 + 10 * level)),
                        textcoords="offset points", ha=ha, va="bottom" if sign > 0 else "top",
                        fontsize=6.5, color="0.15", annotation_clip=False, zorder=6,
                        bbox={"boxstyle": "round,pad=0.15", "fc": "white", "ec": "0.7",
                              "lw": 0.5, "alpha": 0.9})  # fmt: skip
            texts.append(text)
    return texts


def seed_colors(rows: list[Row]) -> dict[str, str]:
    """One colour per seed, the same in every panel."""
    seeds = sorted({s.seed for r in rows for ss in r.per_size.values() for s in ss},
                   key=lambda label: (len(label), label))  # fmt: skip
    return {seed: f"C{k % 10}" for k, seed in enumerate(seeds)}


def figure(rows: list[Row]) -> Figure:
    """One row per directory of runs, one panel per fleet size."""
    width = max(len(r.sizes) for r in rows)
    colors = seed_colors(rows)
    fig = Figure(figsize=(4.4 * width, 3.2 * len(rows) + 0.8), layout="constrained")
    FigureCanvasAgg(fig)
    axes = fig.subplots(len(rows), width, squeeze=False)
    for i, row in enumerate(rows):
        for j in range(width):
            ax = axes[i, j]
            if j >= len(row.sizes):
                ax.set_visible(False)
                continue
            n = row.sizes[j]
            series = row.per_size[n]
            steps, median, q1, q3 = seed_summary(series)
            ax.axhline(0.0, color="k", lw=1.0, zorder=1)
            ax.fill_between(steps, q1, q3, color="0.5", alpha=0.25, lw=0, zorder=2)
            for s in series:
                ax.plot(s.steps, s.values, color=colors[s.seed], lw=0.9, marker="o", ms=2.5,
                        alpha=0.8, zorder=3)  # fmt: skip
            ax.plot(steps, median, color=MEDIAN_COLOR, lw=2.2, zorder=4)
            ax.set_ylim(*y_limits(np.concatenate([s.steps for s in series]),
                                  np.concatenate([s.values for s in series])))  # fmt: skip
            ax.margins(x=0.04)
            mark_out_of_range(ax, series, colors)
            ax.set_title(f"{row.env}, N = {n}", fontsize=9)
            ax.set_xlabel("training step")
            if j == 0:
                ax.set_ylabel(row.versus, fontsize=8)
            ax.grid(alpha=0.3)
    handles: list = [Line2D([], [], color=c, lw=0.9, marker="o", ms=2.5) for c in colors.values()]
    labels = list(colors)
    handles += [
        Line2D([], [], color=MEDIAN_COLOR, lw=2.2),
        Patch(color="0.5", alpha=0.25, lw=0),
        Line2D([], [], color="k", lw=1.0),
        Line2D([], [], marker="v", color="0.5", mec="k", mew=0.5, ls="none", ms=6),
    ]
    labels += ["median over seeds", "middle half of the seeds", "0: the baseline",
               "beyond the axis (value annotated)"]  # fmt: skip
    fig.legend(handles, labels, loc="outside upper center", ncol=len(labels), fontsize=8,
               frameon=False)  # fmt: skip
    return fig


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("runs", type=Path, nargs="+", help="directories of set runs, one row each")
    parser.add_argument("--out", type=Path, required=True, help="the PNG to write")
    args = parser.parse_args(argv)
    try:
        rows = [curves(r) for r in args.runs]
    except (ValueError, KeyError) as err:
        parser.error(str(err))
    fig = figure(rows)
    write_file(args.out, lambda f: fig.savefig(f, format="png", dpi=110))
    print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
