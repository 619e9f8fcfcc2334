"""A trace of every public API on fixed seeds and actions (issue 26: a refactor changes no
result). ``python tests/trace_record.py --out F`` records it; ``tests/test_trace.py`` replays it
against ``tests/data/trace.npz``. Floats are compared to 1e-9 relative (numpy's transcendentals
may differ in the last bit between CPUs), counts exactly. The streams' version (issue 27) will
change it on purpose: re-record it then, in the same commit."""

from __future__ import annotations

import argparse
import io
from pathlib import Path

import gymnasium as gym
import numpy as np

import uav_fleet_env  # noqa: F401  (the Gymnasium ids)
from allocator.policy import AllocatorPolicy
from baselines.harness import evaluate, evaluate_availability
from baselines.results_io import write_file
from uav_fleet_env import uav_fleet_v0, uav_fleet_v1
from uav_fleet_env.core.maintenance import scenario_params

N = 4
V1_SCENARIOS = ("maintenance", "repair", "attrition")


def actions(width: int, steps: int, seed: int, requests: bool = False) -> np.ndarray:
    a = np.random.default_rng(seed).random((steps, width)).astype(np.float32)
    if requests:  # [share, request] pairs per UAV, some requests
        a[:, 1::2] = (a[:, 1::2] > 0.93).astype(np.float32)
    return a


def parallel_episode(env, acts: np.ndarray, seed: int, pair: bool) -> dict[str, np.ndarray]:
    obs, _ = env.reset(seed=seed)
    rewards, firsts = [], [np.concatenate([obs[a] for a in env.possible_agents])]
    k = 0
    while env.agents and k < len(acts):
        row = acts[k]
        act = {a: (row[2 * i : 2 * i + 2] if pair else row[i : i + 1])
               for i, a in enumerate(env.possible_agents) if a in env.agents}  # fmt: skip
        obs, rew, _, _, _ = env.step(act)
        rewards.append(sum(float(rew[a]) for a in rew))
        k += 1
    last = np.concatenate([obs[a] for a in env.possible_agents if a in obs])
    return {"rewards": np.array(rewards), "first_obs": firsts[0], "last_obs": last,
            "steps": np.array([k])}  # fmt: skip


def gym_episode(env, acts: np.ndarray, seed: int) -> dict[str, np.ndarray]:
    obs, _ = env.reset(seed=seed)
    first, rewards, k = obs, [], 0
    done = False
    while not done and k < len(acts):
        obs, r, term, trunc, _ = env.step(acts[k])
        rewards.append(float(r))
        done = term or trunc
        k += 1
    return {
        "rewards": np.array(rewards),
        "first_obs": first,
        "last_obs": obs,
        "steps": np.array([k]),
    }


def vector_run(env, acts: np.ndarray, seed: int) -> dict[str, np.ndarray]:
    obs, _ = env.reset(seed=seed)
    rewards, ends = [], []
    for a in acts:
        obs, r, term, trunc, _ = env.step(a)
        rewards.append(r)
        ends.append(term | trunc)
    return {"rewards": np.array(rewards), "ends": np.array(ends), "last_obs": obs}


def record() -> dict[str, np.ndarray]:
    out: dict[str, np.ndarray] = {}

    def put(prefix: str, parts: dict[str, np.ndarray]) -> None:
        out.update({f"{prefix}/{k}": np.asarray(v) for k, v in parts.items()})

    for s in (0, 1):
        put(f"v0_parallel/s{s}", parallel_episode(uav_fleet_v0.parallel_env(n_uavs=N),
                                                  actions(N, 400, s), s, pair=False))  # fmt: skip
        put(f"v0_gym/s{s}", gym_episode(gym.make("uav_fleet/UAVFleetAllocation-v0", n_uavs=N),
                                        actions(N, 400, s), s))  # fmt: skip
    b = 8
    vec = gym.make_vec("uav_fleet/UAVFleetAllocation-v0", num_envs=b, n_uavs=N)
    put("v0_vector", vector_run(vec, actions(N, 150, 5).reshape(150, 1, N).repeat(b, 1), 3))
    for sc in V1_SCENARIOS:
        env = uav_fleet_v1.parallel_env(n_uavs=N, scenario=sc, max_cycles=80)
        put(f"v1_parallel/{sc}", parallel_episode(env, actions(2 * N, 80, 7, True), 2, pair=True))
        g = gym.make("uav_fleet/MaintainedFleetAllocation-v0", n_uavs=N, scenario=sc,
                     max_cycles=80)  # fmt: skip
        acts = actions(2 * N, 80, 8, True)
        flat = np.concatenate([acts[:, 0::2], acts[:, 1::2]], axis=1)  # shares, then requests
        put(f"v1_gym/{sc}", gym_episode(g, flat, 4))
    vec1 = gym.make_vec("uav_fleet/MaintainedFleetAllocation-v0", num_envs=b, n_uavs=N,
                        scenario="attrition", max_cycles=60)  # fmt: skip
    acts = actions(2 * N, 150, 9, True)
    flat = np.concatenate([acts[:, 0::2], acts[:, 1::2]], axis=1)
    put("v1_vector/attrition", vector_run(vec1, flat.reshape(150, 1, 2 * N).repeat(b, 1), 6))
    res = evaluate(["equal", "proportional", "wear_aware_tuned", "oracle"], n_uavs=N,
                   max_distance=200, episodes=24, seed=0)  # fmt: skip
    for name in res.policies:
        out[f"harness_v0/{name}"] = res.metrics[name].missions
    v1 = evaluate_availability(["equal+rtf", "wear_aware+life10", "oracle+life10"], N,
                               scenario_params("maintenance"), 12, 0)  # fmt: skip
    for name, m in v1.items():
        out[f"harness_v1/{name}"] = m.ret
    for name in ("uav_fleet_v0-n4", "uav_fleet_v0-set"):
        pol = AllocatorPolicy.from_pretrained(name, **({"n_uavs": 6} if "set" in name else {}))
        r = evaluate({"allocator": pol}, n_uavs=6 if "set" in name else N, max_distance=200,
                     episodes=12, seed=1)  # fmt: skip
        out[f"pretrained/{name}"] = r.metrics["allocator"].missions
    return out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--out", type=Path, required=True)
    args = parser.parse_args()
    buf = io.BytesIO()
    np.savez_compressed(buf, **record())
    write_file(args.out, buf.getvalue())
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
