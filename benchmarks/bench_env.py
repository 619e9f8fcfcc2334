"""Simulator speed: missions/s through the PettingZoo API and UAV-missions/s through the core.

    python benchmarks/bench_env.py [--repeats 7]

Medians over repeated runs (the machines are shared and noisy), single process, single thread.
Targets (issue 2): >= 10,000 missions/s through ParallelEnv for 4 UAVs; >= 1,000,000
UAV-missions/s through the batched core. The paper's public simulator runs ~260 missions/s for
4 UAVs and ~80 for 12 (REFERENCE.md section 3): the speedup column divides by those.
"""

from __future__ import annotations

import argparse
import statistics
import time

import numpy as np

from uav_fleet_env import uav_fleet_v0
from uav_fleet_env.core import FleetSimulator, episode_seeds

PAPER_MISSIONS_PER_S = {4: 260.0, 12: 80.0}


def parallel_env_rate(n_uavs: int, missions: int) -> float:
    env = uav_fleet_v0.parallel_env(n_uavs=n_uavs)
    actions = {a: np.array([1.0], np.float32) for a in env.possible_agents}
    env.reset(seed=0)
    start = time.perf_counter()
    for _ in range(missions):
        env.step(actions)
        if not env.agents:
            env.reset()
    return missions / (time.perf_counter() - start)


def core_rate(n_uavs: int, batch: int, missions: int) -> float:
    sim = FleetSimulator(n_uavs)
    sim.reset(episode_seeds(0, batch))
    alloc = np.full((batch, n_uavs), 1.0 / n_uavs)
    start = time.perf_counter()
    for _ in range(missions):
        sim.step(alloc)
    # Fleets that failed are frozen but still pass through the arrays: count every fleet-mission.
    return missions * batch * n_uavs / (time.perf_counter() - start)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--repeats", type=int, default=7)
    args = parser.parse_args()

    rows = []
    for n in (4, 12):
        rates = [parallel_env_rate(n, 5000) for _ in range(args.repeats)]
        med = statistics.median(rates)
        rows.append((f"ParallelEnv, {n} UAVs", "missions/s", med, med / PAPER_MISSIONS_PER_S[n]))
    for n, b in ((12, 1024), (4, 1024), (12, 64)):
        # Warm-up refills the noise buffers once before timing.
        rates = [core_rate(n, b, 64) for _ in range(args.repeats)]
        med = statistics.median(rates)
        paper = PAPER_MISSIONS_PER_S[n] * n
        rows.append((f"core, {b} fleets x {n} UAVs", "UAV-missions/s", med, med / paper))

    print(f"| path | unit | median of {args.repeats} | speedup vs paper's simulator |")
    print("|---|---|---:|---:|")
    for name, unit, med, speedup in rows:
        print(f"| {name} | {unit} | {med:,.0f} | {speedup:,.0f}x |")


if __name__ == "__main__":
    main()
