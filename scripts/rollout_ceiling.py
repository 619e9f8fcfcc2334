"""How far above the oracle can any policy get? A clairvoyant rollout planner as a higher ceiling.

    python scripts/rollout_ceiling.py --n-uavs-list 4 8 12 --episodes 200 --candidates 8 \\
        --seed 0 --out results/rollout_ceiling.json

The noise streams of an episode never depend on the actions, so a copy of the simulator *is* the
episode's future. Before every mission the planner takes the oracle's allocation and M - 1
random multiplicative perturbations of it (``oracle * n * Dirichlet(concentration)``), flies
each on a copy of the simulator and then the oracle to the end, and keeps the candidate that
completes the most missions (the oracle's own on ties). It sees the whole future (missions and
wear noise), which no deployable policy can: its gain over the oracle is an optimistic bound on
what better planning could add, and far above what a causal policy can reach. All episodes and
candidates run as one batch; the same episode seeds as the harness, so the differences to
``oracle`` and ``wear_aware`` are paired.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np

from baselines.harness import evaluate
from baselines.oracle import OraclePolicy
from baselines.results_io import output_problem, write_file
from baselines.stats import mean_ci
from uav_fleet_env.core import FleetSimulator, MissionParams, episode_seeds
from uav_fleet_env.observation import fleet_observation


def plan(n_uavs: int, max_distance: float, episodes: int, candidates: int, seed: int,
         concentration: float) -> np.ndarray:  # fmt: skip
    """Missions completed per episode by the clairvoyant rollout planner."""
    mission = MissionParams(max_distance=max_distance)
    m = candidates
    sim = FleetSimulator(n_uavs, mission=mission)
    sim.reset([s for s in episode_seeds(seed, episodes) for _ in range(m)])
    oracle = OraclePolicy()
    rng = np.random.default_rng(np.random.SeedSequence(seed, spawn_key=(11,)))
    groups = np.arange(episodes)
    while not sim.done.all():
        base = oracle.act(fleet_observation(sim, privileged=True))
        pert = rng.dirichlet(np.full(n_uavs, concentration), size=len(base)) * n_uavs
        pert[::m] = 1.0  # replica 0 of every episode flies the oracle's allocation
        cand = base * pert
        cand /= cand.sum(axis=1, keepdims=True)
        scratch = FleetSimulator(n_uavs, mission=mission)
        scratch.load_state_dict(sim.state_dict())
        scratch.step(cand)
        while not scratch.done.all():
            scratch.step(oracle.act(fleet_observation(scratch, privileged=True)))
        best = scratch.missions_completed.reshape(episodes, m).argmax(axis=1)  # first on ties
        chosen = cand.reshape(episodes, m, n_uavs)[groups, best]
        sim.step(np.repeat(chosen, m, axis=0))
    return sim.missions_completed[::m].astype(float)


def _record(summary) -> dict:
    return {"mean": summary.mean, "std": summary.std, "ci95": list(summary.ci95), "n": summary.n}


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--n-uavs-list", type=int, nargs="+", default=[4, 8, 12])
    parser.add_argument("--max-distance", type=float, default=200.0)
    parser.add_argument("--episodes", type=int, default=200)
    parser.add_argument("--candidates", type=int, default=8, help="allocations tried per mission")
    parser.add_argument("--concentration", type=float, default=50.0,
                        help="Dirichlet concentration per UAV of the perturbations")  # fmt: skip
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--out", type=Path)
    parser.add_argument("--overwrite", action="store_true")
    args = parser.parse_args(argv)
    if args.candidates < 2 or args.episodes < 2 or min(args.n_uavs_list) < 2:
        parser.error("--candidates and --episodes must be >= 2, fleet sizes >= 2")
    if not args.concentration > 0:
        parser.error(f"--concentration must be > 0, got {args.concentration}")
    if args.out and (problem := output_problem(args.out, args.overwrite)):
        parser.error(problem)
    rows = []
    for n in args.n_uavs_list:
        start = time.perf_counter()
        planner = plan(n, args.max_distance, args.episodes, args.candidates, args.seed,
                       args.concentration)  # fmt: skip
        base = evaluate(["wear_aware", "oracle"], n, args.max_distance, args.episodes, args.seed)
        row: dict = {"n_uavs": n, "seconds": round(time.perf_counter() - start, 1)}
        for name, missions in (("planner", planner),
                               *((p, base.metrics[p].missions.astype(float))
                                 for p in ("wear_aware", "oracle"))):  # fmt: skip
            row[name] = _record(mean_ci(missions))
        for vs in ("oracle", "wear_aware"):
            diff = planner - base.metrics[vs].missions
            row[f"planner_minus_{vs}"] = _record(mean_ci(diff))
        rows.append(row)
        d = row["planner_minus_wear_aware"]
        print(f"N={n}: planner {row['planner']['mean']:.2f}, oracle {row['oracle']['mean']:.2f}, "
              f"wear_aware {row['wear_aware']['mean']:.2f}; planner - wear_aware "
              f"{d['mean']:+.2f} [{d['ci95'][0]:+.2f}, {d['ci95'][1]:+.2f}] "
              f"({row['seconds']} s)")  # fmt: skip
    if args.out:
        doc = {"command": " ".join(["python", "scripts/rollout_ceiling.py", *sys.argv[1:]]),
               "episodes": args.episodes, "candidates": args.candidates, "seed": args.seed,
               "concentration": args.concentration, "max_distance": args.max_distance,
               "fleets": rows}  # fmt: skip
        write_file(args.out, json.dumps(doc, indent=2) + "\n")


if __name__ == "__main__":
    main()
