"""Training curves of the set allocator per fleet size (issue 17): each run's deterministic
evaluations during training, one panel per size it trained on.

    python scripts/plot_set_curves.py runs/set-gs15 runs/v1 --out results/set-allocator-curves.png

One row per directory of runs (``*/eval.csv`` of ``allocator/train.py --arch set``): on
uav_fleet_v0 the missions against ``proportional``, on uav_fleet_v1 the return against
``wear_aware+life10``, paired on the run's evaluation episodes (seed 1000003, not the reported
ones), one line per seed. The critic burn-in's evaluations (the untrained actor) are left out.
"""

from __future__ import annotations

import argparse
import csv
import sys
from pathlib import Path

if __package__ in (None, ""):
    sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

from allocator.run_directory import actor_learned, read_run_config
from baselines.results_io import write_file


def curves(runs: Path) -> tuple[str, list[int], dict[int, list[tuple[str, list, list]]]]:
    """(the row's label, its fleet sizes, per size each seed's (label, steps, differences))."""
    if not runs.is_dir():
        raise ValueError(f"{runs} is not a directory of runs")
    found = sorted(p for p in runs.iterdir() if (p / "eval.csv").is_file())
    if not found:
        raise ValueError(f"no run with an eval.csv in {runs}")
    per_size: dict[int, list[tuple[str, list, list]]] = {}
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
                                 cfg["actor_delay"])
            ]  # fmt: skip
        for n in cfg["fleet_sizes"]:
            steps = [int(r["step"]) for r in rows]
            if rows and f"n{n}_diff_mean" not in rows[0]:
                raise ValueError(f"{run}/eval.csv has no column n{n}_diff_mean (not a set run's)")
            diff = [float(r[f"n{n}_diff_mean"]) for r in rows]
            per_size.setdefault(n, []).append((f"seed {cfg['seed']}", steps, diff))
    if len(envs) != 1:
        raise ValueError(f"{runs} mixes runs of {sorted(envs)}: one env per directory")
    env = envs.pop()
    versus = "missions − proportional" if env == "uav_fleet_v0" else "return − wear_aware+life10"
    return f"{env}: {versus}", sorted(per_size), per_size


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("runs", type=Path, nargs="+", help="directories of set runs, one row each")
    parser.add_argument("--out", type=Path, required=True, help="the PNG to write")
    args = parser.parse_args(argv)
    try:
        rows = [curves(r) for r in args.runs]
    except (ValueError, KeyError) as err:
        parser.error(str(err))
    width = max(len(sizes) for _, sizes, _ in rows)
    fig = Figure(figsize=(4.2 * width, 3.2 * len(rows)))
    FigureCanvasAgg(fig)
    for i, (label, sizes, per_size) in enumerate(rows):
        for j, n in enumerate(sizes):
            ax = fig.add_subplot(len(rows), width, i * width + j + 1)
            for seed, steps, diff in per_size[n]:
                ax.plot(steps, diff, marker="o", ms=3, lw=1.2, label=seed)
            ax.axhline(0.0, color="k", lw=0.8)
            ax.set_title(f"N = {n}", fontsize=9)
            ax.set_xlabel("training step")
            ax.set_ylabel(label, fontsize=8)
            ax.grid(alpha=0.3)
            ax.legend(fontsize=6)
    fig.tight_layout()
    write_file(args.out, lambda f: fig.savefig(f, format="png", dpi=110))
    print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
