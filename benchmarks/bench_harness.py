"""Benchmark: 1000 paired episodes x 3 fleet sizes x every default policy through the harness.

    python benchmarks/bench_harness.py [--episodes 1000] [--repeats 3] [--max-distance 200]

Target: under 60 s on one core for the whole grid. Prints the median wall time over repeats per
(fleet size, policy) and for the whole grid, and the grid's CPU time. Thread pools are pinned to
one thread before numpy is imported (the work is element-wise; extra threads only contend).
"""

from __future__ import annotations

import os

for _var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

import argparse  # noqa: E402 - after the thread pins
import statistics  # noqa: E402
import time  # noqa: E402

from baselines.harness import evaluate  # noqa: E402
from baselines.registry import DEFAULT_POLICIES, make_policy  # noqa: E402

FLEET_SIZES = (4, 8, 12)
TARGET_SECONDS = 60.0


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--episodes", type=int, default=1000)
    p.add_argument("--repeats", type=int, default=3)
    p.add_argument("--max-distance", type=float, default=200.0)
    args = p.parse_args()
    times: dict[tuple[int, str], list[float]] = {}
    totals, cpu_totals = [], []
    for _ in range(args.repeats):
        total, cpu0 = 0.0, time.process_time()
        for n in FLEET_SIZES:
            for name in DEFAULT_POLICIES:
                t0 = time.perf_counter()
                evaluate({name: make_policy(name)}, n, args.max_distance, args.episodes, seed=0)
                dt = time.perf_counter() - t0
                times.setdefault((n, name), []).append(dt)
                total += dt
        totals.append(total)
        cpu_totals.append(time.process_time() - cpu0)
    print(f"{args.episodes} paired episodes, max_distance {args.max_distance:g}, "
          f"median of {args.repeats} repeats (s):")  # fmt: skip
    print("policy           " + "".join(f"   N={n:<4}" for n in FLEET_SIZES))
    for name in DEFAULT_POLICIES:
        cells = "".join(f"{statistics.median(times[(n, name)]):9.2f}" for n in FLEET_SIZES)
        print(f"{name:<17}{cells}")
    med = statistics.median(totals)
    verdict = "OK" if med < TARGET_SECONDS else "OVER TARGET"
    print(f"whole grid: median {med:.1f} s (min {min(totals):.1f}, max {max(totals):.1f}); "
          f"target < {TARGET_SECONDS:.0f} s: {verdict}")  # fmt: skip
    # CPU time is what one uncontended core would take; wall time includes other load.
    print(f"whole grid CPU time: median {statistics.median(cpu_totals):.1f} s")


if __name__ == "__main__":
    main()
