"""SuperSuit: the fleet as a gymnasium-style vector env with one slot per UAV per env copy
(``pettingzoo_env_to_vec_env_v1`` + ``concat_vec_envs_v1``), in-process and multiprocess, after
SuperSuit's common observation wrappers.

    python examples/supersuit_vec_env.py --steps 50 --num-cpus 2
    python examples/supersuit_vec_env.py --env v1 --agent-death remove   # UAVs leave and rejoin
    python examples/supersuit_vec_env.py --env v1 --agent-death mask     # every UAV stays

Recipe (docs/integrations.md): build the vector env with ``uav_fleet_env.wrappers.make_vec_env``
(SuperSuit's two calls plus the checks and fixes SuperSuit lacks). If the env's agents can finish
one by one, wrap it in ``uav_fleet_env.wrappers.black_death_v0`` first (SuperSuit 3.11's
``black_death_v3`` never marks an agent done); without it such an env fails with
``AgentSetError``, naming the fix. ``agent_indicator_v0`` appends a one-hot UAV id so one shared
network can tell the UAVs apart.

``--env v1`` flies ``uav_fleet_v1`` (failures, repairs, preventive maintenance; action ``[share
weight, maintenance request > 0.5]``; ``--max-cycles`` is its ``max_cycles``). With
``--agent-death remove`` a UAV that goes down leaves ``env.agents`` and comes back later:
``black_death_v0`` turns that into a slot that is done (truncated; terminated if lost) when the UAV
leaves, holds a placeholder while it is down (``info["black_death"]``) and gets the UAV's first
observation when it is back. With ``--agent-death mask`` every UAV keeps its slot and observes its
availability; the actions of down UAVs are ignored, and every slot is done at the horizon only.
"""

from __future__ import annotations

import argparse
import json
import time

import numpy as np
from supersuit import agent_indicator_v0, clip_actions_v0, dtype_v0, frame_stack_v1

from uav_fleet_env import uav_fleet_v0, uav_fleet_v1
from uav_fleet_env.wrappers import black_death_v0, make_vec_env


def make_env(
    n_uavs: int,
    max_cycles: int,
    frames: int,
    version: str = "v0",
    agent_death: str = "remove",
    scenario: str = "maintenance",
):
    if version == "v1":
        env = uav_fleet_v1.parallel_env(
            n_uavs=n_uavs, max_cycles=max_cycles, scenario=scenario, agent_death=agent_death
        )
    else:
        env = uav_fleet_v0.parallel_env(n_uavs=n_uavs, max_cycles=max_cycles)
    env = clip_actions_v0(env)  # policies' raw actions into Box(0, 1)
    env = agent_indicator_v0(env)  # + one-hot UAV id: parameter sharing can tell UAVs apart
    env = frame_stack_v1(env, frames)  # the last `frames` observations, concatenated
    env = dtype_v0(env, np.float32)
    # v0 and v1 "mask": a no-op (the team ends together); v1 "remove": UAVs leave and rejoin
    return black_death_v0(env)


def run(venv, steps: int, seed: int) -> dict:
    rng = np.random.default_rng(seed)
    obs, infos = venv.reset(seed=seed)
    ends = rewards = 0.0
    failed = []
    # v1 only (v0's infos have no such keys): slot-steps of a down UAV (a black-death placeholder
    # with "remove", a UAV observing itself down with "mask"), UAVs back from the hangar
    down = returns = 0
    t0 = time.perf_counter()
    for _ in range(steps):
        # v1: the second entry is the maintenance request (> 0.5), so about half the UAVs ask
        actions = rng.uniform(0, 1, (venv.num_envs, *venv.action_space.shape)).astype(np.float32)
        obs, rew, term, trunc, infos = venv.step(actions)
        # SuperSuit's observation_space is one slot's space (not a batched one)
        assert all(venv.observation_space.contains(o) for o in obs), "observation out of space"
        rewards += float(rew.sum())
        done = term | trunc
        ends += int(done.sum())
        # at the team end the failing mission's info is in final_info (SuperSuit merged the reset
        # infos over the step's); a slot done alone (v1 "remove": a UAV lost) keeps its own info
        failed += [
            i.get("final_info", i).get("failed_component", -1)
            for i, d in zip(infos, term, strict=True)
            if d
        ]
        down += sum(bool(i.get("black_death")) or not i.get("up", True) for i in infos)
        returns += sum(bool(i.get("returned")) for i in infos)
    return {
        "num_slots": int(venv.num_envs),
        "obs_shape": list(obs.shape),
        "slot_episode_ends": int(ends),
        "failure_reports": int(sum(f >= 0 for f in failed)),
        "down_slot_steps": int(down),
        "returns": int(returns),
        "mean_reward_per_slot_step": rewards / (steps * venv.num_envs),
        "seconds": round(time.perf_counter() - t0, 3),
        "first_obs_checksum": float(np.asarray(obs).sum()),
    }


def main(argv: list[str] | None = None) -> dict:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    p.add_argument("--steps", type=int, default=300, help="vector-env steps (missions per copy)")
    p.add_argument("--n-uavs", type=int, default=4)
    p.add_argument(
        "--max-cycles", type=int, default=100, help="missions before truncation (v1 too)"
    )
    p.add_argument("--num-vec-envs", type=int, default=4, help="env copies")
    p.add_argument("--num-cpus", type=int, default=2, help="worker processes (0: in-process)")
    p.add_argument("--frames", type=int, default=2, help="frame_stack_v1 depth")
    p.add_argument("--env", choices=("v0", "v1"), default="v0", help="uav_fleet_v0 or _v1")
    p.add_argument("--agent-death", choices=("remove", "mask"), default="remove", help="v1 only")
    p.add_argument("--scenario", default="maintenance", help="v1 only")
    p.add_argument("--seed", type=int, default=0)
    args = p.parse_args(argv)
    env = make_env(
        args.n_uavs, args.max_cycles, args.frames, args.env, args.agent_death, args.scenario
    )
    out = {}
    for label, cpus in (("in_process", 0), ("multiprocess", args.num_cpus)):
        if label == "multiprocess" and cpus < 2:
            continue
        venv = make_vec_env(env, num_vec_envs=args.num_vec_envs, num_cpus=cpus)
        try:
            out[label] = run(venv, args.steps, args.seed)
        finally:
            venv.close()
    return out


if __name__ == "__main__":
    print(json.dumps(main(), indent=2))
