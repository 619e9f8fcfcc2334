"""Gymnasium's native vector API: ``gym.make_vec`` steps B fleets in one core call.

    python examples/gymnasium_vector_env.py --num-envs 256 --steps 2000

Flies two allocations from the batched observation, the equal split and one proportional to
each UAV's weakest component, on the same episodes (slot ``j`` after ``reset(seed=s)`` is the
single env after ``reset(seed=s + j)``, and auto-resets continue each slot's own stream), and
reports missions per finished episode. Recipe (docs/integrations.md)::

    envs = gym.make_vec("uav_fleet/UAVFleetAllocation-v0", num_envs=256, n_uavs=4)
    obs, infos = envs.reset(seed=0)
    obs, rewards, terminated, truncated, infos = envs.step(weights)  # weights (256, 4)

It asks for the ``SameStep`` autoreset mode (the default is Gymnasium's ``NextStep``): an ended
slot returns its next episode's first observation at once, so every vector step is a mission.
"""

from __future__ import annotations

import argparse
import json
import time

import gymnasium as gym
import numpy as np

import uav_fleet_env  # noqa: F401 - registers the ids

ENV_ID = "uav_fleet/UAVFleetAllocation-v0"


def weakest_health(obs: np.ndarray, n_uavs: int) -> np.ndarray:
    """(B, N) each UAV's lowest component health, from the batched observation."""
    health = obs[:, :-2].reshape(len(obs), n_uavs, -1)  # the last two are the upcoming mission
    return health.min(axis=2)


def fly(policy: str, args: argparse.Namespace) -> dict:
    envs = gym.make_vec(
        ENV_ID, num_envs=args.num_envs, n_uavs=args.n_uavs, autoreset_mode="SameStep"
    )
    obs, _ = envs.reset(seed=args.seed)
    missions = np.zeros(args.num_envs, dtype=np.int64)
    finished: list[int] = []
    start = time.perf_counter()
    for _ in range(args.steps):
        if policy == "equal":
            weights = np.ones((args.num_envs, args.n_uavs), np.float32)
        else:
            weights = weakest_health(obs, args.n_uavs)
        obs, rewards, terminated, truncated, _ = envs.step(weights)
        missions += rewards > 0
        ended = terminated | truncated
        finished.extend(missions[ended].tolist())
        missions[ended] = 0
    elapsed = time.perf_counter() - start
    envs.close()
    return {
        "episodes": len(finished),
        "missions_mean": float(np.mean(finished)) if finished else None,
        "fleet_missions_per_s": args.steps * args.num_envs / elapsed,
    }


def main(argv: list[str] | None = None) -> dict:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    p.add_argument("--num-envs", type=int, default=256)
    p.add_argument("--n-uavs", type=int, default=4)
    p.add_argument("--steps", type=int, default=2000, help="vector steps")
    p.add_argument("--seed", type=int, default=0)
    args = p.parse_args(argv)
    return {policy: fly(policy, args) for policy in ("equal", "weakest_health")}


if __name__ == "__main__":
    print(json.dumps(main(), indent=2))
