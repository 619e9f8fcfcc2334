"""Where a training run's wall time goes: the env (the batched fleets: core step, auto-reset,
observation) and the allocator's features (its prognostic wear filter and action mapping, which
``AllocatorEnv`` wraps around the env) against acting, SAC updates, evaluation and checkpoints.

    python benchmarks/bench_train.py [--n-uavs 4] [--total-steps 5000] [--repeats 3]

Trains with ``allocator/train.py``'s defaults (32 fleets, 1 update per step) into a temporary
run directory, timing each part by wrapping its method; reports each part's share of the run's
wall time, median over ``--repeats`` runs (target: the env's share <= 10 %). Time a part spends
inside another timed part (the fleets an evaluation steps) counts for the outer one.
"""

from __future__ import annotations

import argparse
import statistics
import tempfile
import time
from collections import defaultdict
from collections.abc import Callable
from pathlib import Path
from typing import Any

from allocator import train as train_mod
from allocator.env import AllocatorEnv
from allocator.features import FleetFeatures
from allocator.sac import SACAgent
from uav_fleet_env.batched import FleetBatch

PARTS: tuple[tuple[str, Any, str], ...] = (
    *(("env: fleets (step, auto-reset, observation)", cls, m)
      for cls, m in ((FleetBatch, "step"), (FleetBatch, "reset_slots"),
                     (AllocatorEnv, "_observation"))),
    *(("allocator features (wear filter, action mapping)", FleetFeatures, m)
      for m in ("observe", "record", "reset", "allocation")),
    ("act", SACAgent, "act"),
    ("SAC update", SACAgent, "update"),
    ("evaluation (paired, 200 episodes)", train_mod.Trainer, "_evaluate"),
    ("checkpoint", train_mod.Trainer, "save_checkpoint"),
)  # fmt: skip


def timed(fn: Callable[..., Any], spent: dict[str, float], name: str) -> Callable[..., Any]:
    def wrapper(*args: Any, **kwargs: Any) -> Any:
        nested = spent["_depth"] > 0  # e.g. act inside an evaluation: the evaluation's time
        spent["_depth"] += 1
        start = time.perf_counter()
        try:
            return fn(*args, **kwargs)
        finally:
            spent["_depth"] -= 1
            if not nested:
                spent[name] += time.perf_counter() - start

    return wrapper


def one_run(args: argparse.Namespace) -> dict[str, float]:
    spent: dict[str, float] = defaultdict(float)
    originals = [(owner, attr, getattr(owner, attr)) for _, owner, attr in PARTS]
    for (name, owner, attr), (_, _, fn) in zip(PARTS, originals, strict=True):
        setattr(owner, attr, timed(fn, spent, name))
    try:
        with tempfile.TemporaryDirectory() as tmp:
            config = train_mod.TrainConfig(
                n_uavs=args.n_uavs, total_steps=args.total_steps, eval_every=2000
            )
            start = time.perf_counter()
            train_mod.train(config, Path(tmp) / "run")
            total = time.perf_counter() - start
    finally:
        for owner, attr, fn in originals:
            setattr(owner, attr, fn)
    shares = {name: spent[name] / total for name, _, _ in PARTS}
    shares["other (loop, replay add, logging)"] = 1.0 - sum(shares.values())
    shares["total wall time (s)"] = total
    return shares


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--n-uavs", type=int, default=4)
    parser.add_argument("--total-steps", type=int, default=5000)
    parser.add_argument("--repeats", type=int, default=3)
    args = parser.parse_args()
    runs = [one_run(args) for _ in range(args.repeats)]
    print(f"| part of a training run, N = {args.n_uavs} | median of {args.repeats} |")
    print("|---|---:|")
    for key in runs[0]:
        med = statistics.median(r[key] for r in runs)
        cell = f"{med:.1f}" if key.startswith("total") else f"{100 * med:.1f} %"
        print(f"| {key} | {cell} |")


if __name__ == "__main__":
    main()
