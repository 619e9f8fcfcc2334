"""Which component fails first: the paper's Table 2 analogue.

    python scripts/failure_spread.py --runs 1000 --seed 0

One UAV flies every mission (share 1) until its first component fails, ``--runs`` times; prints
the share of runs in which each component was the first to fail, as a markdown table.
"""

from __future__ import annotations

import argparse

import numpy as np

from uav_fleet_env.core import FleetSimulator, MissionParams, episode_seeds

PAPER_TABLE_2 = [13, 10, 8, 11, 7, 6, 11, 8, 16, 9]
"""Percent, hover bearings 1-4, hover coils 1-4, pusher bearing, pusher coil."""


def failure_spread(runs: int, seed: int, max_distance: float = 200.0) -> tuple[np.ndarray, float]:
    sim = FleetSimulator(1, mission=MissionParams(max_distance=max_distance))
    sim.reset(episode_seeds(seed, runs))
    first = []
    while not sim.done.all():
        out = sim.step(np.ones((runs, 1)))
        first.extend(out.first_failure[out.terminated, 1])
    share = np.bincount(first, minlength=sim.n_components) / runs
    return share, float(sim.missions_completed.mean())


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--runs", type=int, default=1000)
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args()
    share, missions = failure_spread(args.runs, args.seed)
    names = FleetSimulator(1).layout.names
    print(f"| component | first to fail (ours, {args.runs} runs) | paper Table 2 |")
    print("|---|---:|---:|")
    for name, s, paper in zip(names, share, PAPER_TABLE_2, strict=True):
        print(f"| {name} | {s:.1%} | {paper}% |")
    bearing = FleetSimulator(1).layout.is_bearing
    print(
        f"| all bearings / all coils | {share[bearing].sum():.0%} / {share[~bearing].sum():.0%}"
        " | 58% / 41% |"
    )
    print(f"\nmean missions completed by one UAV: {missions:.2f}")


if __name__ == "__main__":
    main()
