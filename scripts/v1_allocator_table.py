"""The set allocator trained on uav_fleet_v1 (shares and maintenance requests learned together)
against the v1 baselines (issue 17; docs/set_allocator.md#uav_fleet_v1).

    python scripts/v1_allocator_table.py runs/v1 --out results/set-allocator-v1.json

Reads each ``RUNS/v1-s<seed>/best.pt`` (chosen during training on its own evaluation episodes,
seed 1000003, which these are not) and flies it on the ``maintenance`` scenario at every fleet
size, on the same ``--episodes`` episodes (seed ``--seed``) as ``equal+rtf``, the best tuned
non-privileged rule ``wear_aware+life10``, its PRIVILEGED ceiling ``oracle+life10``, the v0 set
allocator with the rule's maintenance (``set+life10``, the shipped ``uav_fleet_v0-set``), each
seed's shares with the rule's maintenance on the same filter (an ablation: which part loses) and,
with ``--planner``, the non-privileged rollout planner ``rollout+life10``. Per training seed: the
paired difference with ``wear_aware+life10`` and the share of its gap to the ceiling closed;
the table gives their means with 95 % t intervals over the seeds. The share of the gap is
given only where the ceiling is above the rule with its paired 95 % CI (over the episodes)
above 0; elsewhere the table shows that difference instead. Writes the JSON (refusing to
replace it without ``--overwrite``) and prints the markdown table (``--table FILE``: from a
written JSON).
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
from allocator.checkpoint import load_actor
from allocator.maintained import MaintenanceHeadPolicy
from allocator.policy import AllocatorPolicy, SetFleetPolicy
from allocator.sac import set_torch_threads
from baselines.harness import evaluate_availability, paired
from baselines.registry import make_fleet_policy
from baselines.results_io import output_problem, write_file
from baselines.stats import mean_ci
from uav_fleet_env.core.maintenance import scenario_params

SIZES = (4, 8, 12)
SEEDS = (0, 1, 2, 3, 4)
EQUAL, BEST, CEILING, PLANNER = "equal+rtf", "wear_aware+life10", "oracle+life10", "rollout+life10"
V0_SET = "set+life10"
SCENARIO = "maintenance"


def portable(path: Path) -> str:
    """``path`` as given when relative, else from its run directory's parent on: no absolute
    path of this machine in the results."""
    return path.as_posix() if not path.is_absolute() else Path(*path.parts[-3:]).as_posix()


def checkpoints(runs: Path) -> list[Path]:
    found = [
        runs / f"v1-s{s}" / "best.pt" for s in SEEDS if (runs / f"v1-s{s}" / "best.pt").is_file()
    ]
    if not found:
        raise FileNotFoundError(f"no uav_fleet_v1 run in {runs} (v1-s<seed>/best.pt)")
    return found


def evaluate_size(runs: Path, n: int, episodes: int, seed: int, planner: bool) -> dict[str, Any]:
    paths = checkpoints(runs)
    policies: dict[str, Any] = {}
    for i, path in enumerate(paths):
        agent, features, _ = load_actor(path)
        if agent.kind != "set" or agent.maintenance is None:
            raise ValueError(f"{path} has no maintenance head: not a uav_fleet_v1 run")
        policies[f"learned{i}"] = MaintenanceHeadPolicy(agent, features.for_fleet(n))
        # an ablation: its shares with the rule's visits, to tell which part loses
        policies[f"shares{i}"] = MaintenanceHeadPolicy(agent, features.for_fleet(n), rule="life10")
    policies[V0_SET] = SetFleetPolicy(AllocatorPolicy.from_pretrained("uav_fleet_v0-set", n))
    for name in (EQUAL, BEST, CEILING, *((PLANNER,) if planner else ())):
        policies[name] = make_fleet_policy(name)
    result = evaluate_availability(policies, n, scenario_params(SCENARIO), episodes, seed)
    stats = {
        name: {
            "return": float(m.ret.mean()),
            "maintenance": float(m.maintenance.mean()),
            "failures": float(m.failures.mean()),
            "availability": float(m.availability.mean()),
            "seconds_per_decision": m.seconds_per_decision,
        }
        for name, m in result.items()
    }
    ret = {name: s["return"] for name, s in stats.items()}
    best, ceiling, equal = ret[BEST], ret[CEILING], ret[EQUAL]
    learned = [f"learned{i}" for i in range(len(paths))]
    mine = {*learned, *(f"shares{i}" for i in range(len(paths)))}
    diffs = [paired(result[k], result[BEST]) for k in learned]
    scores = [(ret[k] - equal) / (ceiling - equal) for k in learned]
    headroom = paired(result[CEILING], result[BEST])
    # a share of a gap is only defined where the ceiling is measurably above the rule
    gap = [(ret[k] - best) / (ceiling - best) for k in learned] if headroom.ci95[0] > 0 else []
    d, s = mean_ci([x.mean for x in diffs]), mean_ci(scores)
    row: dict[str, Any] = {
        "n_uavs": n,
        "policies": stats,
        "checkpoints": [portable(p) for p in paths],
        "diff_vs_best": [{"mean": x.mean, "ci95": list(x.ci95)} for x in diffs],
        "diff_vs_best_mean": d.mean,
        "diff_vs_best_ci95": list(d.ci95),
        "ceiling_vs_best": {"mean": headroom.mean, "ci95": list(headroom.ci95)},
        "score": scores,
        "score_mean": s.mean,
        "score_ci95": list(s.ci95),
        "baseline_score": {k: (ret[k] - equal) / (ceiling - equal) for k in ret if k not in mine},
    }
    if gap:
        g = mean_ci(gap)
        row.update(gap_closed=gap, gap_closed_mean=g.mean, gap_closed_ci95=list(g.ci95))
    shares = [paired(result[f"shares{i}"], result[BEST]) for i in range(len(paths))]
    sh = mean_ci([x.mean for x in shares])
    row.update(shares_vs_best=[x.mean for x in shares], shares_vs_best_mean=sh.mean,
               shares_vs_best_ci95=list(sh.ci95))  # fmt: skip
    if planner:
        row["diff_vs_planner"] = [paired(result[k], result[PLANNER]).mean for k in learned]
    return row


def table(doc: dict[str, Any]) -> str:
    planner = any(PLANNER in r["policies"] for r in doc["rows"])
    head = ["N", "learned (seed mean)", "its visits / failures", BEST, "visits / failures",
            CEILING, V0_SET, *((PLANNER,) if planner else ()),
            f"learned − {BEST} [95 % CI over seeds]",
            f"its shares with life10 − {BEST}", "normalised score [95 % CI over seeds]",
            "gap to the ceiling closed [95 % CI]"]  # fmt: skip
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for row in doc["rows"]:
        p = row["policies"]
        learned = [v for k, v in p.items() if k.startswith("learned")]
        lo, hi = row["diff_vs_best_ci95"]
        slo, shi = row["score_ci95"]
        hlo, hhi = row["ceiling_vs_best"]["ci95"]
        gap = f"n/a: ceiling − rule {row['ceiling_vs_best']['mean']:+.0f} [{hlo:+.0f}, {hhi:+.0f}]"
        if "gap_closed_mean" in row:
            glo, ghi = row["gap_closed_ci95"]
            gap = f"{row['gap_closed_mean']:+.0%} [{glo:+.0%}, {ghi:+.0%}]"
        cells = [
            str(row["n_uavs"]),
            f"{np.mean([v['return'] for v in learned]):.0f}",
            f"{np.mean([v['maintenance'] for v in learned]):.1f} / "
            f"{np.mean([v['failures'] for v in learned]):.1f}",
            f"{p[BEST]['return']:.0f}",
            f"{p[BEST]['maintenance']:.1f} / {p[BEST]['failures']:.1f}",
            f"{p[CEILING]['return']:.0f}",
            f"{p[V0_SET]['return']:.0f}",
            *((f"{p[PLANNER]['return']:.0f}",) if planner else ()),
            f"{row['diff_vs_best_mean']:+.0f} [{lo:+.0f}, {hi:+.0f}]",
            f"{row['shares_vs_best_mean']:+.0f} [{row['shares_vs_best_ci95'][0]:+.0f}, "
            f"{row['shares_vs_best_ci95'][1]:+.0f}]",
            f"{row['score_mean']:.3f} [{slo:.3f}, {shi:.3f}]",
            gap,
        ]
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("runs", type=Path, nargs="?", help="directory of the v1-s<seed> runs")
    parser.add_argument("--out", type=Path, help="JSON file to write")
    parser.add_argument("--overwrite", action="store_true", help="replace an existing --out")
    parser.add_argument("--episodes", type=int, default=1000, help="paired episodes per size")
    parser.add_argument("--seed", type=int, default=0, help="root seed of the episodes")
    parser.add_argument("--sizes", type=int, nargs="+", default=list(SIZES))
    parser.add_argument("--planner", action="store_true", help=f"also fly {PLANNER} (slow)")
    parser.add_argument("--jobs", type=int, default=1, help="processes (one torch thread each)")
    parser.add_argument("--table", type=Path, help="print the table of this JSON and stop")
    args = parser.parse_args(argv)
    if args.table is not None:
        try:
            print(table(json.loads(args.table.read_text())))
        except (OSError, ValueError, KeyError) as err:
            parser.error(f"--table {args.table}: not a JSON of this script ({err!r})")
        return 0
    if args.runs is None or args.out is None:
        parser.error("give RUNS and --out (or --table FILE)")
    if args.episodes < 2 or args.seed < 0:
        parser.error("--episodes must be >= 2, --seed >= 0")
    if min(args.sizes) < 2:
        parser.error("every fleet size must be >= 2")
    if args.jobs < 1:
        parser.error(f"--jobs must be >= 1, got {args.jobs}")
    problem = output_problem(args.out, args.overwrite)
    if problem:
        parser.error(f"--out {problem}")
    try:
        checkpoints(args.runs)
    except FileNotFoundError as err:
        parser.error(str(err))
    set_torch_threads(1)
    t0 = time.perf_counter()
    task = (args.runs, args.episodes, args.seed, args.planner)
    try:
        # each size is a harness call of its own: the results do not depend on --jobs
        if args.jobs == 1:
            rows = [evaluate_size(args.runs, n, *task[1:]) for n in args.sizes]
        else:
            with ProcessPoolExecutor(args.jobs, initializer=set_torch_threads) as pool:
                futures = [pool.submit(evaluate_size, args.runs, n, *task[1:]) for n in args.sizes]
                rows = [f.result() for f in futures]
    except (FileNotFoundError, ValueError) as err:
        parser.error(str(err))
    doc = {
        "command": shlex.join(["python", "scripts/v1_allocator_table.py", *argv]),
        "version": uav_fleet_env.__version__,
        "scenario": SCENARIO,
        "episodes": args.episodes,
        "seed": args.seed,
        "wall_seconds": round(time.perf_counter() - t0, 1),
        "rows": rows,
    }
    try:
        write_file(args.out, json.dumps(doc, indent=1) + "\n")
    except OSError as err:
        parser.error(str(err))
    print(table(doc))
    print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
