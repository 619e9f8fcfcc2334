"""Results table and learning curves from a sweep (or from plain training run directories).

    python -m allocator.aggregate sweeps/main --out results/sweep-main
    python -m allocator.aggregate runs/n4-dirichlet-s0 runs/n4-dirichlet-s1 --out results/n4

Reads each trial's final run directory (in a sweep: the newest ``checkpoint_*/run`` of every
trial; else a directory with ``config.json`` and ``eval.csv``), groups the runs by fleet size,
policy and every other config field that differs between them, except the seed, and writes:

- ``results.json``: per run, its final deterministic evaluation (``eval.csv``'s last row, paired
  against ``proportional`` on the same episodes); per group, the mean and 95 % t interval over
  seeds (``baselines.stats.mean_ci``) of the allocator's missions, proportional's, and of the
  per-seed paired difference; runs that have not reached their ``total_steps`` are listed apart
  and left out;
- ``results.md``: the same as the README's markdown table (mean ± CI half-width);
- ``training-n<N>.png``: missions per training episode (rolling mean of 10, as in the paper's
  Figure 3), one curve per policy (and other varied setting), the mean over seeds with its 95 %
  interval as the band; ``eval-n<N>.png``: the periodic deterministic evaluation the same way,
  with proportional dashed.

Every seed is evaluated on the same episodes (``eval_seed``), so the interval over seeds measures
the spread of training, not of the evaluation episodes. Needs no Ray.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import re
import shlex
import sys
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

if __package__ in (None, ""):
    sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import numpy as np

import uav_fleet_env
from allocator.cli import flatten
from allocator.plots import WINDOW, read_episodes, rolling
from allocator.run_directory import read_log, read_run_config
from baselines.results_io import output_problem, write_file
from baselines.stats import mean_ci

RESULTS_FORMAT = "uav-fleet-rl/sweep-results/1"
RESULT_FILES = ("results.json", "results.md")
"""What :func:`write_results` writes into ``--out``, besides the plots."""
EVAL_KEYS = (
    "allocator_missions_mean",
    "proportional_missions_mean",
    "diff_mean",
    "diff_ci95_lo",
    "diff_ci95_hi",
)
NOT_GROUPED = ("seed",)
POLICY = "sac.policy"
"""The policy family's setting in a flattened run config."""
"""Config fields that tell seeds apart and so never split a group."""
CURVE_POINTS = 200
"""Steps on the common grid the training curves of the seeds are interpolated to."""
_CHECKPOINT = re.compile(r"checkpoint_(\d+)$")


@dataclass(frozen=True)
class Run:
    """A run directory's config and evaluations."""

    path: Path
    config: dict[str, Any]
    evals: list[dict[str, float]]
    """``eval.csv`` rows (``step`` as int)."""

    @property
    def complete(self) -> bool:
        return bool(self.evals) and self.evals[-1]["step"] >= self.config["total_steps"]

    @property
    def final(self) -> dict[str, float]:
        return self.evals[-1]


def _latest_checkpoint_run(trial: Path) -> Path | None:
    found = []
    for child in trial.iterdir():
        m = _CHECKPOINT.match(child.name)
        if m and (child / "run" / "config.json").is_file():
            found.append((int(m.group(1)), child / "run"))
    return max(found)[1] if found else None


def find_runs(paths: Sequence[str | os.PathLike]) -> list[Path]:
    """Run directories: each path is a run directory, or a sweep directory whose trials' newest
    checkpoints hold them. A run reached twice (the same path given twice, through a sweep and
    directly, or through a symlink) raises ``ValueError``: it is one seed, not two."""
    runs: list[Path] = []
    given: dict[Path, str] = {}  # resolved run -> where it was found
    for p in map(Path, paths):
        if (p / "config.json").is_file():
            found = [p]
        elif p.is_dir():
            trials = [_latest_checkpoint_run(t) for t in sorted(p.iterdir()) if t.is_dir()]
            found = [t for t in trials if t is not None]
            if not found:
                raise FileNotFoundError(
                    f"{p} holds no run directory (no config.json, no trial checkpoints)"
                )
        else:
            raise FileNotFoundError(f"no such run or sweep directory: {p}")
        for r in found:
            real = r.resolve()  # symlinks, '..' and relative paths: one run, one key
            if real in given:
                raise ValueError(
                    f"the same run directory is given twice, {given[real]} and {_origin(r, p)}: "
                    "it would count as two seeds"
                )
            given[real] = _origin(r, p)
            runs.append(r)
    return runs


def _origin(run: Path, arg: Path) -> str:
    return str(run) if run == arg else f"{run} (in {arg})"


def _read_steps(path: Path, columns: Sequence[str]) -> list[dict[str, float]]:
    """{step, column: number} of every row of a run's CSV log, garbage named by file and line
    (``run_directory.read_log``)."""
    log = read_log(path)
    values = {c: log.column(c) for c in ("step", *columns)}
    return [
        {c: int(v[i]) if c == "step" else float(v[i]) for c, v in values.items()}
        for i in range(len(log.rows))
    ]


def load_run(path: str | os.PathLike) -> Run:
    path = Path(path)
    meta_path = path / "config.json"
    config = flatten(read_run_config(meta_path))  # dotted names: "sac.lr"
    for key in ("n_uavs", POLICY, "seed", "total_steps"):
        if key not in config:
            raise ValueError(f"{meta_path} is malformed: its config has no {key!r}")
    eval_csv = path / "eval.csv"
    evals = _read_steps(eval_csv, EVAL_KEYS) if eval_csv.is_file() else []
    return Run(path, config, evals)


def check_distinct(runs: Sequence[Run]) -> None:
    """Two runs with the same config, seed included, are one seed trained twice, not two."""
    seen: dict[str, Run] = {}
    for r in runs:
        key = json.dumps(r.config, sort_keys=True)
        if key in seen:
            raise ValueError(
                f"{seen[key].path} and {r.path} have the same config, seed included: the same "
                "seed trained twice is not two seeds; leave one out"
            )
        seen[key] = r


def _hashable(value: Any) -> Any:
    return tuple(value) if isinstance(value, list) else value


def _show(value: Any) -> str:
    if isinstance(value, list | tuple):
        return "x".join(map(str, value))
    return f"{value:g}" if isinstance(value, float) else str(value)


def varying_fields(runs: Sequence[Run]) -> list[str]:
    """Config fields (besides fleet size, policy and the seed) that differ between runs."""
    keys = sorted({k for r in runs for k in r.config})
    out = []
    for k in keys:
        if k in ("n_uavs", POLICY, *NOT_GROUPED):
            continue
        if len({json.dumps(r.config.get(k)) for r in runs}) > 1:
            out.append(k)
    return out


def _interval(values: Sequence[float]) -> dict[str, Any]:
    s = mean_ci(values)
    lo, hi = s.ci95
    finite = not math.isnan(lo)
    return {
        "mean": s.mean,
        "ci95": [lo, hi] if finite else None,
        "std": s.std if finite else None,
        "n": s.n,
    }


def summarize(runs: Sequence[Run]) -> dict[str, Any]:
    """Per-run finals, groups with mean ± 95 % CI over seeds, and the incomplete runs."""
    complete = [r for r in runs if r.complete]
    varying = varying_fields(complete)
    groups: dict[tuple, list[Run]] = {}
    for r in complete:
        key = (
            r.config["n_uavs"],
            r.config[POLICY],
            *(_hashable(r.config.get(k)) for k in varying),
        )
        groups.setdefault(key, []).append(r)
    group_docs = []
    for key in sorted(groups, key=lambda k: tuple(map(str, k))):
        members = sorted(groups[key], key=lambda r: r.config["seed"])
        finals = [r.final for r in members]
        group_docs.append(
            {
                "n_uavs": key[0],
                "policy": key[1],
                "settings": {k: members[0].config.get(k) for k in varying},
                "seeds": [r.config["seed"] for r in members],
                "step": max(f["step"] for f in finals),
                "allocator_missions": _interval([f["allocator_missions_mean"] for f in finals]),
                "proportional_missions": _interval(
                    [f["proportional_missions_mean"] for f in finals]
                ),
                "diff_vs_proportional": _interval([f["diff_mean"] for f in finals]),
                "runs": [str(r.path) for r in members],
            }
        )
    return {
        "varying": varying,
        "groups": group_docs,
        "runs": [
            {
                "path": str(r.path),
                "n_uavs": r.config["n_uavs"],
                "policy": r.config[POLICY],
                "seed": r.config["seed"],
                **{k: r.config.get(k) for k in varying},
                **r.final,
            }
            for r in complete
        ],
        "incomplete": [
            {
                "path": str(r.path),
                "total_steps": r.config["total_steps"],
                "step": r.evals[-1]["step"] if r.evals else 0,
            }
            for r in runs
            if not r.complete
        ],
    }


def _cell(stat: dict[str, Any], signed: bool = False) -> str:
    if signed:
        text = f"{stat['mean']:+.2f}"
        return text + (f" [{stat['ci95'][0]:+.2f}, {stat['ci95'][1]:+.2f}]" if stat["ci95"] else "")
    text = f"{stat['mean']:.1f}"
    return text + (f" ± {(stat['ci95'][1] - stat['ci95'][0]) / 2:.1f}" if stat["ci95"] else "")


def markdown_table(doc: dict[str, Any]) -> str:
    """README-style table: mean ± 95 % CI half-width over seeds; the paired difference with its
    interval."""
    heads = [
        "fleet",
        "policy",
        *doc["varying"],
        "seeds",
        "steps",
        "allocator missions",
        "proportional missions",
        "allocator − proportional",
    ]
    lines = ["| " + " | ".join(heads) + " |", "|" + "---|" * len(heads)]
    for g in doc["groups"]:
        row = [
            str(g["n_uavs"]),
            g["policy"],
            *(_show(g["settings"][k]) for k in doc["varying"]),
            str(len(g["seeds"])),
            str(g["step"]),
            _cell(g["allocator_missions"]),
            _cell(g["proportional_missions"]),
            _cell(g["diff_vs_proportional"], signed=True),
        ]
        lines.append("| " + " | ".join(row) + " |")
    return "\n".join(lines)


def _band(values: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Mean and 95 % t interval over seeds (rows) at each column; no band for one seed."""
    mean = values.mean(axis=0)
    if values.shape[0] < 2:
        return mean, mean, mean
    half = np.array([mean_ci(col).half_width for col in values.T])
    return mean, mean - half, mean + half


def _curve_groups(
    doc: dict[str, Any], runs: dict[str, Run]
) -> dict[int, list[tuple[str, list[Run]]]]:
    by_fleet: dict[int, list[tuple[str, list[Run]]]] = {}
    for g in doc["groups"]:
        label = ", ".join([g["policy"], *(f"{k}={_show(v)}" for k, v in g["settings"].items())])
        label += f" ({len(g['seeds'])} seeds)"
        by_fleet.setdefault(g["n_uavs"], []).append((label, [runs[p] for p in g["runs"]]))
    return by_fleet


def _figure() -> tuple[Any, Any]:
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=(6.4, 4.0))
    FigureCanvasAgg(fig)
    return fig, fig.add_subplot()


def _finish(fig: Any, ax: Any, out: Path, title: str, ylabel: str) -> Path:
    ax.set_xlabel("training step")
    ax.set_ylabel(ylabel)
    ax.set_title(title)
    ax.grid(alpha=0.3)
    if ax.get_legend_handles_labels()[0]:
        ax.legend(fontsize=7)
    fig.tight_layout()
    write_file(out, lambda f: fig.savefig(f, format="png", dpi=120))
    return out


def training_curves(members: Sequence[Run]) -> tuple[np.ndarray, np.ndarray] | None:
    """(steps, (seeds, steps) rolling missions) on a common grid where every seed has finished
    episodes; None if some seed has none."""
    curves = []
    for r in members:
        path = r.path / "episodes.csv"
        if not path.is_file():
            return None
        steps, missions = read_episodes(path)
        if not len(steps):
            return None
        curves.append((steps, rolling(missions)[0]))
    lo = max(s[0] for s, _ in curves)
    hi = min(s[-1] for s, _ in curves)
    if hi < lo:
        return None
    grid = np.linspace(lo, hi, CURVE_POINTS) if hi > lo else np.array([lo], dtype=float)
    return grid, np.stack([np.interp(grid, s, m) for s, m in curves])


def plot_curves(doc: dict[str, Any], runs: Sequence[Run], out: Path) -> list[Path]:
    """``training-n<N>.png`` and ``eval-n<N>.png`` per fleet size (see the module docstring)."""
    by_path = {str(r.path): r for r in runs}
    written = []
    for n, curves in sorted(_curve_groups(doc, by_path).items()):
        fig, ax = _figure()
        drawn = 0
        for label, members in curves:
            data = training_curves(members)
            if data is None:
                continue
            steps, values = data
            mean, lo, hi = _band(values)
            (line,) = ax.plot(steps, mean, lw=1.2, label=label)
            ax.fill_between(steps, lo, hi, color=line.get_color(), alpha=0.2)
            drawn += 1
        if not drawn:
            ax.text(0.5, 0.5, "no step range where every seed has finished episodes",
                    ha="center", va="center", transform=ax.transAxes)  # fmt: skip
        title = f"N = {n}: training episodes (band: 95 % CI over seeds)"
        written.append(_finish(fig, ax, out / f"training-n{n}.png", title,
                               f"missions completed (rolling mean of {WINDOW})"))  # fmt: skip
        fig, ax = _figure()
        for label, members in curves:
            steps_sets = {tuple(e["step"] for e in r.evals) for r in members}
            if len(steps_sets) != 1:  # seeds evaluated at different steps: no common curve
                continue
            steps = np.array(steps_sets.pop(), dtype=float)
            values = np.array([[e["allocator_missions_mean"] for e in r.evals] for r in members])
            mean, lo, hi = _band(values)
            (line,) = ax.plot(steps, mean, lw=1.2, marker=".", label=label)
            ax.fill_between(steps, lo, hi, color=line.get_color(), alpha=0.2)
            prop = np.mean([[e["proportional_missions_mean"] for e in r.evals] for r in members], 0)
            ax.plot(steps, prop, ls="--", lw=0.8, color=line.get_color())
        ax.plot([], [], ls="--", color="grey", label="proportional (same episodes)")
        written.append(
            _finish(
                fig,
                ax,
                out / f"eval-n{n}.png",
                f"N = {n}: deterministic evaluation (band: 95 % CI over seeds)",
                "missions completed (mean over episodes)",
            )
        )
    return written


def write_results(
    paths: Sequence[str | os.PathLike],
    out: str | os.PathLike,
    overwrite: bool = False,
    command: str = "",
) -> dict[str, Any]:
    """Aggregate the runs under ``paths`` into ``out`` (results.json, results.md, plots)."""
    out = Path(out)
    if (out / "results.json").exists() and not overwrite:
        raise FileExistsError(f"{out}/results.json exists; pass --overwrite to replace it")
    for name in RESULT_FILES:  # before any work: a link to a fifo, a directory, ...
        if problem := output_problem(out / name, overwrite=True):
            raise ValueError(problem)
    runs = [load_run(p) for p in find_runs(paths)]
    check_distinct(runs)
    doc = {
        "format": RESULTS_FORMAT,
        "version": uav_fleet_env.__version__,
        "command": command,
        "sources": [str(p) for p in paths],
        **summarize(runs),
    }
    if not doc["groups"]:
        raise ValueError(
            f"no finished run under {[str(p) for p in paths]} ({len(doc['incomplete'])} unfinished)"
        )
    out.mkdir(parents=True, exist_ok=True)
    table = markdown_table(doc)
    note = (
        "Final deterministic evaluation of each seed, mean ± 95 % CI half-width over seeds "
        "(t interval); every seed on the same evaluation episodes. allocator − proportional: "
        "mean of the per-seed paired differences [95 % CI]."
    )
    md = [table, "", note]
    if doc["incomplete"]:
        md += ["", f"Left out, not finished: {', '.join(r['path'] for r in doc['incomplete'])}"]
    if command:
        md += ["", f"`{command}`"]
    plots = plot_curves(doc, runs, out)
    doc["plots"] = [p.name for p in plots]
    write_file(out / "results.json", json.dumps(doc, indent=1) + "\n")
    write_file(out / "results.md", "\n".join(md) + "\n")
    return doc


def main(argv: Sequence[str] | None = None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    parser = argparse.ArgumentParser(
        prog="python -m allocator.aggregate", description=__doc__.split("\n\n")[0]
    )
    parser.add_argument("paths", nargs="+", type=Path, help="sweep directories or run directories")
    parser.add_argument("--out", type=Path, required=True, help="directory for results and plots")
    parser.add_argument("--overwrite", action="store_true", help="replace existing results")
    args = parser.parse_args(argv)
    command = shlex.join(["python", "-m", "allocator.aggregate", *argv])
    try:
        doc = write_results(args.paths, args.out, overwrite=args.overwrite, command=command)
    except (OSError, ValueError, KeyError) as err:  # OSError: a file not found, not written
        parser.error(str(err))
    print(markdown_table(doc))
    if doc["incomplete"]:
        print(f"left out {len(doc['incomplete'])} unfinished run(s)", file=sys.stderr)
    print(f"wrote {args.out}/results.json, results.md, {', '.join(doc['plots'])}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
