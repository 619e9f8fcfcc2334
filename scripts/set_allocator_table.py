"""The set allocator against the fixed-size MLP and the baselines (issue 17; docs/set_allocator.md).

    python scripts/set_allocator_table.py runs/set --out results/set-allocator.json

Reads the runs of ``scripts/train_set_allocators.sh``: each run's ``best.pt`` (chosen during
training on its evaluation episodes, seed 1000003, which these are not) is flown at every fleet
size in the paired harness next to ``equal``, ``proportional``, ``wear_aware_tuned`` and the
privileged ``oracle`` on the same ``--episodes`` episodes (seed ``--seed``). The set runs fly the
sizes they trained on (4, 8, 12) and, zero-shot, sizes they never saw; each MLP flies its own
size only. A policy's normalised score is ``(missions - equal) / (oracle - equal)`` on those
episodes (equal = 0, oracle = 1), per training seed; the table gives its mean and 95 % t
interval over the seeds. Writes the JSON (refusing to replace it without ``--overwrite``) and
prints the markdown table (``--table FILE`` prints it from a written JSON instead).
"""

from __future__ import annotations

import argparse
import json
import shlex
import sys
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path
from typing import Any

if __package__ in (None, ""):
    sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import numpy as np

import uav_fleet_env
from allocator.checkpoint_file import POLICY_FORMAT, read_checkpoint
from allocator.policy import AllocatorPolicy
from allocator.sac import set_torch_threads
from baselines.harness import evaluate
from baselines.registry import make_policies
from baselines.results_io import output_problem, write_file
from baselines.stats import mean_ci

TRAINED = (4, 8, 12)
ZERO_SHOT = (2, 3, 6, 16, 24, 32)
BASELINES = ("equal", "proportional", "wear_aware_tuned", "oracle")
SEEDS = (0, 1, 2, 3, 4)


def portable(path: Path) -> str:
    """``path`` as given when relative (``runs/set/set-s0/best.pt``), else from its run
    directory's parent on: no absolute path of this machine in the results."""
    return path.as_posix() if not path.is_absolute() else Path(*path.parts[-3:]).as_posix()


def runs_at(runs: Path, n: int) -> dict[str, list[Path]]:
    """The checkpoints flown at fleet size ``n``, by kind: the mixed-size set runs, the MLP at
    ``n`` and the set run trained at ``n`` alone (where they exist)."""
    found = {
        "set": [runs / f"set-s{s}" / "best.pt" for s in SEEDS],
        "mlp": [runs / f"mlp-n{n}-s{s}" / "best.pt" for s in SEEDS],
        "set_alone": [runs / f"set-n{n}-s0" / "best.pt"],
    }
    return {k: [p for p in v if p.is_file()] for k, v in found.items()}


def evaluate_size(runs: Path, n: int, episodes: int, seed: int) -> dict[str, Any]:
    paths = runs_at(runs, n)
    if not paths["set"]:
        raise FileNotFoundError(f"no set run in {runs} (set-s<seed>/best.pt)")
    allocators = {
        f"{kind}{i}": AllocatorPolicy.from_checkpoint(p, n)
        for kind, ps in paths.items()
        for i, p in enumerate(ps)
    }
    result = evaluate({**allocators, **make_policies(BASELINES)}, n_uavs=n,
                      max_distance=200.0, episodes=episodes, seed=seed)  # fmt: skip
    missions = {name: result.summary(name).mean for name in result.metrics}
    equal, oracle = missions["equal"], missions["oracle"]

    def score(m: float) -> float:
        return (m - equal) / (oracle - equal)

    sizes = read_checkpoint(paths["set"][0], POLICY_FORMAT)["train_config"]["n_uavs_list"]
    row: dict[str, Any] = {"n_uavs": n, "trained": n in sizes, "missions": missions}
    for kind, ps in paths.items():
        names = [f"{kind}{i}" for i in range(len(ps))]
        row[kind] = {
            "checkpoints": [portable(p) for p in ps],
            "missions": [missions[k] for k in names],
            "score": [score(missions[k]) for k in names],
        }
        if len(ps) > 1:
            s = mean_ci(row[kind]["score"])
            row[kind]["score_mean"], row[kind]["score_ci95"] = s.mean, list(s.ci95)
            row[kind]["missions_mean"] = float(np.mean(row[kind]["missions"]))
        elif ps:
            row[kind]["score_mean"], row[kind]["missions_mean"] = row[kind]["score"][0], \
                row[kind]["missions"][0]  # fmt: skip
    row["baseline_score"] = {b: score(missions[b]) for b in BASELINES}
    return row


V1_BEST, V1_CEILING = "wear_aware+life10", "oracle+life10"
"""The best tuned non-privileged rule of the maintenance scenario and its privileged ceiling
(``results/v1_calibration.json``)."""


def evaluate_v1_size(runs: Path, n: int, episodes: int, seed: int) -> dict[str, Any]:
    """The set runs flying the ``maintenance`` scenario at ``n`` UAVs (their shares, the
    ``life10`` rule) on the episodes of ``wear_aware+life10`` and ``oracle+life10``."""
    from allocator.policy import SetFleetPolicy
    from baselines.harness import evaluate_availability, paired
    from baselines.registry import make_fleet_policy
    from uav_fleet_env.core.maintenance import scenario_params

    paths = runs_at(runs, n)["set"]
    if not paths:
        raise FileNotFoundError(f"no set run in {runs} (set-s<seed>/best.pt)")
    policies = {
        f"set{i}": SetFleetPolicy(AllocatorPolicy.from_checkpoint(p, n))
        for i, p in enumerate(paths)
    }
    policies.update({b: make_fleet_policy(b) for b in (V1_BEST, V1_CEILING)})
    result = evaluate_availability(policies, n, scenario_params("maintenance"), episodes, seed)
    ret = {name: float(m.ret.mean()) for name, m in result.items()}
    best, ceiling = ret[V1_BEST], ret[V1_CEILING]
    diffs = [paired(result[f"set{i}"], result[V1_BEST]) for i in range(len(paths))]
    gap = [(ret[f"set{i}"] - best) / (ceiling - best) for i in range(len(paths))]
    d, g = mean_ci([x.mean for x in diffs]), mean_ci(gap)
    return {
        "n_uavs": n,
        "scenario": "maintenance",
        "returns": ret,
        "checkpoints": [portable(p) for p in paths],
        "diff_vs_best": [{"mean": x.mean, "ci95": list(x.ci95)} for x in diffs],
        "diff_vs_best_mean": d.mean,
        "diff_vs_best_ci95": list(d.ci95),
        "gap_closed": gap,
        "gap_closed_mean": g.mean,
        "gap_closed_ci95": list(g.ci95),
    }


def v1_table(doc: dict[str, Any]) -> str:
    head = ["N", "set+life10 (seed mean)", V1_BEST, V1_CEILING,
            f"set − {V1_BEST} [95 % CI over seeds]",
            "share of the gap to the ceiling closed"]  # fmt: skip
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for row in doc["v1_rows"]:
        r = row["returns"]
        sets = [v for k, v in r.items() if k.startswith("set")]
        lo, hi = row["diff_vs_best_ci95"]
        glo, ghi = row["gap_closed_ci95"]
        gap = f"{row['gap_closed_mean']:+.0%} [{glo:+.0%}, {ghi:+.0%}]"
        if r[V1_CEILING] - r[V1_BEST] < 1.0:  # no gap to close: a share of it means nothing
            gap = "n/a: the ceiling is not above the rule"
        lines.append(
            f"| {row['n_uavs']} | {np.mean(sets):.0f} | {r[V1_BEST]:.0f} | {r[V1_CEILING]:.0f} "
            f"| {row['diff_vs_best_mean']:+.0f} [{lo:+.0f}, {hi:+.0f}] | {gap} |"
        )
    return "\n".join(lines)


def table(doc: dict[str, Any]) -> str:
    # each column says what its interval is over: training seeds, or none (one evaluation)
    head = ["N", "", "set (mixed 4, 8, 12) [95 % CI over seeds]", "MLP at N [95 % CI over seeds]",
            "set at N alone (one seed)", "proportional (same episodes)",
            "wear_aware_tuned (same episodes)", "set missions vs set at N"]  # fmt: skip
    caption = ("Normalised score (equal = 0, oracle = 1): learned, mean [95 % CI over seeds];"
               " baselines, one evaluation of the same episodes.")  # fmt: skip
    lines = [caption, "", "| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for row in doc["rows"]:

        def cell(kind: str, row: dict[str, Any] = row) -> str:
            part = row[kind]
            if "score_mean" not in part:
                return "-"
            if "score_ci95" in part:
                lo, hi = part["score_ci95"]
                return f"{part['score_mean']:.2f} [{lo:.2f}, {hi:.2f}]"
            return f"{part['score_mean']:.2f}"

        alone = row["set_alone"]
        versus = "-"
        if "missions_mean" in alone:
            versus = f"{100 * (row['set']['missions_mean'] / alone['missions_mean'] - 1):+.1f} %"
        b = row["baseline_score"]
        lines.append(
            f"| {row['n_uavs']} | {'trained' if row['trained'] else 'zero-shot'} | "
            f"{cell('set')} | {cell('mlp')} | {cell('set_alone')} | {b['proportional']:.2f} | "
            f"{b['wear_aware_tuned']:.2f} | {versus} |"
        )
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("runs", type=Path, nargs="?", help="the runs of train_set_allocators.sh")
    parser.add_argument("--out", type=Path, help="JSON file to write")
    parser.add_argument("--overwrite", action="store_true", help="replace an existing --out")
    parser.add_argument("--episodes", type=int, default=1000, help="paired episodes per size")
    parser.add_argument("--seed", type=int, default=0, help="root seed of the episodes")
    parser.add_argument("--sizes", type=int, nargs="+", default=[*TRAINED, *ZERO_SHOT])
    parser.add_argument(
        "--v1-sizes",
        type=int,
        nargs="*",
        default=list(TRAINED),
        help="sizes of the uav_fleet_v1 maintenance rows (none: no v1 rows)",
    )
    parser.add_argument("--v1-episodes", type=int, default=200, help="paired v1 episodes")
    parser.add_argument("--jobs", type=int, default=1, help="processes (one torch thread each)")
    parser.add_argument("--table", type=Path, help="print the table of this JSON and stop")
    args = parser.parse_args(argv)
    if args.table is not None:
        doc = json.loads(args.table.read_text())
        print(table(doc) + ("\n\n" + v1_table(doc) if doc.get("v1_rows") else ""))
        return 0
    if args.runs is None or args.out is None:
        parser.error("give RUNS and --out (or --table FILE)")
    if args.episodes < 2 or args.v1_episodes < 2 or args.seed < 0:
        parser.error("--episodes and --v1-episodes must be >= 2, --seed >= 0")
    if min(args.sizes + args.v1_sizes) < 2:
        parser.error("every fleet size must be >= 2")
    problem = output_problem(args.out, args.overwrite)
    if problem:
        parser.error(f"--out {problem}")
    if args.jobs < 1:
        parser.error(f"--jobs must be >= 1, got {args.jobs}")
    set_torch_threads(1)
    t0 = time.perf_counter()
    tasks = [(evaluate_size, n, args.episodes) for n in args.sizes]
    tasks += [(evaluate_v1_size, n, args.v1_episodes) for n in args.v1_sizes]
    try:
        # each size is a harness call of its own: the results do not depend on --jobs
        if args.jobs == 1:
            done = [f(args.runs, n, e, args.seed) for f, n, e in tasks]
        else:
            with ProcessPoolExecutor(args.jobs, initializer=set_torch_threads) as pool:
                futures = [pool.submit(f, args.runs, n, e, args.seed) for f, n, e in tasks]
                done = [f.result() for f in futures]
    except (FileNotFoundError, ValueError) as err:
        parser.error(str(err))
    rows, v1_rows = done[: len(args.sizes)], done[len(args.sizes) :]
    doc = {
        "command": shlex.join(["python", "scripts/set_allocator_table.py", *argv]),
        "version": uav_fleet_env.__version__,
        "episodes": args.episodes,
        "v1_episodes": args.v1_episodes,
        "seed": args.seed,
        "wall_seconds": round(time.perf_counter() - t0, 1),
        "rows": rows,
        "v1_rows": v1_rows,
    }
    try:
        write_file(args.out, json.dumps(doc, indent=1) + "\n")
    except OSError as err:
        parser.error(str(err))
    print(table(doc))
    if v1_rows:
        print("\n" + v1_table(doc))
    print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
