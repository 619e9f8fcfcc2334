"""Faster training recipes against the one they would replace, on paired episodes (issue 27;
docs/allocator.md#speed).

    python scripts/training_speed_table.py runs/speed --arms loop fused big \
        --out results/allocator-speed.json

Reads ``<runs>/<arm>-s<seed>/``: runs of ``allocator/train.py`` that differ only in their update
recipe (the first arm is the reference). Every run's ``best.pt`` flies the same ``--episodes``
paired episodes (seed ``--seed``) at its fleet size next to ``wear_aware_tuned`` (the best
non-privileged baseline), ``proportional``, ``equal`` and the privileged ``oracle``. Per arm: its
recipe (what its config sets apart from the reference's), its training time (``elapsed_s`` of the
run's last ``metrics.csv`` row, median and range over the seeds: the wall clock of whatever else
the machine ran, so a speed figure is a separate, quiet measurement), the mean over the seeds of
its missions minus ``wear_aware_tuned``'s and minus the reference arm's of the same seed, each
with its 95 % t interval over the seeds (the replicates). Writes the JSON (``--overwrite`` to
replace it) and prints the table (``--table FILE`` prints it from a written JSON).
"""

from __future__ import annotations

import argparse
import csv
import json
import shlex
import statistics
import sys
import time
from pathlib import Path
from typing import Any

if __package__ in (None, ""):
    sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import uav_fleet_env
from allocator.policy import AllocatorPolicy
from allocator.run_directory import read_run_config
from allocator.sac import set_torch_threads
from baselines.harness import evaluate
from baselines.registry import make_policies
from baselines.results_io import add_result_arguments, result_table_or_checked_output, write_file
from baselines.stats import mean_ci

BASELINES = ("equal", "proportional", "wear_aware_tuned", "oracle")
RECIPE = ("update_every", "updates_per_step", "actor_delay", "sac.batch_size", "sac.fused_adam")
"""The settings a recipe may change (the table names those that differ from the reference's)."""


def _setting(config: dict[str, Any], key: str) -> Any:
    for part in key.split("."):
        config = config[part]
    return config


def find_runs(runs: Path, arms: list[str]) -> dict[str, dict[int, Path]]:
    """``{arm: {seed: run directory}}``; every arm must have the same seeds, each a finished run
    (a ``best.pt``), all of one fleet size, and differ from the reference only in :data:`RECIPE`."""
    found: dict[str, dict[int, Path]] = {}
    for arm in arms:
        dirs = {int(d.name.removeprefix(f"{arm}-s")): d for d in runs.glob(f"{arm}-s*")
                if d.is_dir() and d.name.removeprefix(f"{arm}-s").isdigit()}  # fmt: skip
        if not dirs:
            raise FileNotFoundError(f"no {arm}-s<seed> run in {runs}")
        found[arm] = dict(sorted(dirs.items()))
    seeds = {arm: list(d) for arm, d in found.items()}
    if len({tuple(s) for s in seeds.values()}) != 1:
        raise ValueError(f"the arms have different seeds: {seeds}")
    configs = {}
    for arm, dirs in found.items():
        for seed, d in dirs.items():
            if not (d / "best.pt").is_file():
                raise FileNotFoundError(f"{d} has no best.pt (an unfinished run?)")
            configs[arm, seed] = read_run_config(d / "config.json")
    reference = configs[arms[0], seeds[arms[0]][0]]
    for (arm, seed), cfg in configs.items():
        rest = {
            k: v
            for k, v in cfg.items()
            if k not in ("seed", "sac", "actor_delay", "update_every", "updates_per_step")
        }
        want = {k: v for k, v in reference.items() if k in rest}
        sac = {k: v for k, v in cfg["sac"].items() if k not in ("batch_size", "fused_adam")}
        want_sac = {k: v for k, v in reference["sac"].items() if k in sac}
        if rest != want or sac != want_sac:
            raise ValueError(f"{arm}-s{seed} differs from the reference in more than its recipe")
    return found


def recipe(config: dict[str, Any], reference: dict[str, Any]) -> str:
    changed = [f"{k}={_setting(config, k)}" for k in RECIPE
               if _setting(config, k) != _setting(reference, k)]  # fmt: skip
    return ", ".join(changed) if changed else "the reference"


def training_seconds(run: Path) -> float:
    with (run / "metrics.csv").open(newline="") as f:
        rows = list(csv.DictReader(f))
    return float(rows[-1]["elapsed_s"])


def _ci(s: Any) -> str:
    return f"{s.mean:+.3f} [{s.ci95[0]:+.3f}, {s.ci95[1]:+.3f}]"


def table(doc: dict[str, Any]) -> str:
    arms, seeds, ref = doc["arms"], doc["seeds"], doc["arms"][0]
    missions = doc["missions"]
    lines = [
        "| arm | recipe | training time, s (median [range] over seeds) | missions (seed mean) "
        "| − wear_aware_tuned [95 % CI over seeds] | − " + ref + " [95 % CI over seeds] |",
        "|---|---|---|---|---|---|",
    ]
    for arm in arms:
        times = sorted(doc["training_seconds"][arm].values())
        mine = [missions[f"{arm}-s{s}"] for s in seeds]
        vs_rule = mean_ci([m - missions["wear_aware_tuned"] for m in mine])
        vs_ref = mean_ci([m - missions[f"{ref}-s{s}"] for m, s in zip(mine, seeds, strict=True)])
        cells = [
            arm,
            doc["recipes"][arm],
            f"{statistics.median(times):.0f} [{times[0]:.0f}, {times[-1]:.0f}]",
            f"{sum(mine) / len(mine):.3f}",
            _ci(vs_rule),
            "-" if arm == ref else _ci(vs_ref),
        ]
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("runs", nargs="?", type=Path, help="the folder of <arm>-s<seed> run directories")
    p.add_argument("--arms", nargs="+", default=["loop", "fused", "big"],
                   help="run name prefixes, the reference first")  # fmt: skip
    add_result_arguments(p)
    args = p.parse_args(argv)
    if result_table_or_checked_output(p, args, table):
        return 0
    if args.runs is None:
        p.error("give the runs folder (or --table FILE)")
    if len(set(args.arms)) != len(args.arms):
        p.error(f"--arms must be distinct, got {args.arms}")
    try:
        found = find_runs(args.runs, args.arms)
    except (FileNotFoundError, ValueError) as err:
        p.error(str(err))
    set_torch_threads(1)
    start = time.perf_counter()
    first = next(iter(found[args.arms[0]].values()))
    reference = read_run_config(first / "config.json")
    n = int(reference["n_uavs"])
    policies = {f"{arm}-s{seed}": AllocatorPolicy.from_checkpoint(d / "best.pt")
                for arm, dirs in found.items() for seed, d in dirs.items()}  # fmt: skip
    result = evaluate({**policies, **make_policies(BASELINES)}, n_uavs=n,
                      max_distance=float(reference["max_distance"]), episodes=args.episodes,
                      seed=args.seed)  # fmt: skip
    doc = {
        "command": shlex.join(
            [
                "python",
                "scripts/training_speed_table.py",
                *(argv if argv is not None else sys.argv[1:]),
            ]
        ),
        "version": uav_fleet_env.__version__,
        "n_uavs": n,
        "arms": args.arms,
        "seeds": list(found[args.arms[0]]),
        "recipes": {
            arm: recipe(read_run_config(next(iter(d.values())) / "config.json"), reference)
            for arm, d in found.items()
        },
        "training_seconds": {
            arm: {str(s): training_seconds(d) for s, d in dirs.items()}
            for arm, dirs in found.items()
        },
        "episodes": args.episodes,
        "seed": args.seed,
        "wall_seconds": round(time.perf_counter() - start, 1),
        "missions": {name: result.summary(name).mean for name in result.policies},
    }
    if args.out is not None:
        write_file(args.out, json.dumps(doc, indent=1) + "\n")
    print(table(doc))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
