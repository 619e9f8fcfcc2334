"""Where the set allocator's drift lives: in its evaluation action, or in the policy it samples
(issue 30; docs/set_allocator.md).

    python scripts/set_policy_sampling.py runs/drift --steps 4000 10000 \
        --out results/set-policy-sampling.json

Reads ``<runs>/s<seed>-<step>.pt``: a run's ``last.pt`` copied when it reached ``step`` (a
resumed run is the uninterrupted one). Each is flown twice at every ``--sizes`` fleet size on the
same ``--episodes`` paired episodes (seed ``--seed``) next to ``equal`` and the privileged
``oracle``: as it is evaluated and shipped (``mean``: the policy's deterministic action, the
Dirichlet's mean) and as SAC trains it (``sampled``: a fresh action of the policy every mission,
the sampling seeded from ``--seed`` and the checkpoint's index, so a rerun draws the same). Its
score is ``(missions - equal) / (oracle - equal)``; the table gives, per step and size, the mean
over the seeds with its 95 % t interval. If SAC's drift after the critic burn-in were the
deterministic action leaving the policy's good samples behind, the sampled scores would hold
where the mean's fall. Writes the JSON (``--overwrite`` to replace it) and prints the table
(``--table FILE`` prints it from a written JSON).
"""

from __future__ import annotations

import argparse
import json
import re
import shlex
import sys
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path
from typing import Any

if __package__ in (None, ""):
    sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import uav_fleet_env
from allocator.checkpoint import load_policy
from allocator.policy import AllocatorPolicy
from allocator.sac import set_torch_threads
from baselines.harness import evaluate
from baselines.registry import make_policies
from baselines.results_io import add_result_arguments, result_table_or_checked_output, write_file
from baselines.stats import mean_ci

MODES = ("mean", "sampled")
NAME = re.compile(r"s(\d+)-(\d+)\.pt")


def checkpoints(runs: Path, steps: list[int]) -> list[tuple[int, int, Path]]:
    """(seed, step, path) of every ``s<seed>-<step>.pt`` in ``runs`` at ``steps``, in order."""
    found = []
    for path in sorted(runs.glob("s*-*.pt")):
        m = NAME.fullmatch(path.name)
        if m and int(m[2]) in steps:
            found.append((int(m[1]), int(m[2]), path))
    missing = [s for s in steps if s not in {step for _, step, _ in found}]
    if missing:
        raise FileNotFoundError(f"no s<seed>-<step>.pt in {runs} for step(s) {missing}")
    # the table pairs each seed's steps: a seed short of one is named now, not after the work
    have = {(seed, step) for seed, step, _ in found}
    absent = [f"s{seed}-{step}.pt" for seed in sorted({s for s, _ in have}) for step in steps
              if (seed, step) not in have]  # fmt: skip
    if absent:
        raise FileNotFoundError(f"{runs} has not every seed at every step: no {absent}")
    return sorted(found, key=lambda f: (f[1], f[0]))


def evaluate_size(found: list[tuple[int, int, Path]], n: int, episodes: int, seed: int) -> dict:
    set_torch_threads(1)
    policies = {}
    for index, (s, step, path) in enumerate(found):
        for mode in MODES:
            agent, features, _ = load_policy(path)
            agent.generator.manual_seed(seed * 1_000 + index)  # (sampled: the same draws again)
            policies[f"s{s}-{step}-{mode}"] = AllocatorPolicy(
                agent, features.for_fleet(n), deterministic=mode == "mean"
            )
    result = evaluate({**policies, **make_policies(("equal", "oracle"))}, n_uavs=n,
                      max_distance=200.0, episodes=episodes, seed=seed)  # fmt: skip
    missions = {name: result.summary(name).mean for name in result.metrics}
    equal, oracle = missions["equal"], missions["oracle"]
    return {
        "n_uavs": n,
        "missions": missions,
        "score": {k: (m - equal) / (oracle - equal) for k, m in missions.items()},
    }


def table(doc: dict[str, Any]) -> str:
    lines = [
        "| step | N | mean: score [95 % CI over seeds] | sampled: score [95 % CI over seeds] "
        "| sampled − mean |",
        "|---|---|---|---|---|",
    ]
    for step in doc["steps"]:
        for row in doc["rows"]:
            cells = []
            scores = {}
            for mode in MODES:
                xs = [row["score"][f"s{s}-{step}-{mode}"] for s in doc["seeds"]]
                scores[mode] = xs
                c = mean_ci(xs)
                cells.append(f"{c.mean:.2f} [{c.ci95[0]:.2f}, {c.ci95[1]:.2f}]")
            gap = mean_ci([b - a for a, b in zip(scores["mean"], scores["sampled"], strict=True)])
            cells.append(f"{gap.mean:+.2f} [{gap.ci95[0]:+.2f}, {gap.ci95[1]:+.2f}]")
            lines.append(f"| {step} | {row['n_uavs']} | " + " | ".join(cells) + " |")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("runs", nargs="?", type=Path, help="the folder of s<seed>-<step>.pt files")
    p.add_argument("--steps", type=int, nargs="+", default=[4000, 10000])
    p.add_argument("--sizes", type=int, nargs="+", default=[4, 8, 12])
    p.add_argument("--jobs", type=int, default=1, help="processes (one torch thread each)")
    add_result_arguments(p)
    args = p.parse_args(argv)
    if result_table_or_checked_output(p, args, table):
        return 0
    if args.runs is None:
        p.error("give the runs folder (or --table FILE)")
    if args.jobs < 1 or min(args.sizes) < 1:
        p.error("--jobs must be >= 1 and every size >= 1")
    found = checkpoints(args.runs, args.steps)
    start = time.perf_counter()
    # each size is a harness call of its own: the results do not depend on --jobs
    if args.jobs == 1:
        rows = [evaluate_size(found, n, args.episodes, args.seed) for n in args.sizes]
    else:
        with ProcessPoolExecutor(args.jobs) as pool:
            jobs = [pool.submit(evaluate_size, found, n, args.episodes, args.seed)
                    for n in args.sizes]  # fmt: skip
            rows = [job.result() for job in jobs]
    doc = {
        "command": shlex.join(
            [
                "python",
                "scripts/set_policy_sampling.py",
                *(argv if argv is not None else sys.argv[1:]),
            ]
        ),
        "version": uav_fleet_env.__version__,
        "steps": args.steps,
        "seeds": sorted({s for s, _, _ in found}),
        # as given when relative, else from the runs folder on: no path of this machine
        "checkpoints": [
            (path if not path.is_absolute() else Path(*path.parts[-2:])).as_posix()
            for _, _, path in found
        ],
        "episodes": args.episodes,
        "seed": args.seed,
        "wall_seconds": round(time.perf_counter() - start, 1),
        "rows": rows,
    }
    if args.out is not None:
        write_file(args.out, json.dumps(doc, indent=1) + "\n")
    print(table(doc))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
