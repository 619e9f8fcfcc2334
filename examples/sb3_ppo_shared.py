"""Stable-Baselines3 PPO with parameter sharing: one policy for every UAV (one vector slot per UAV
per fleet), on the native batched vec env (all fleets in one core call) or on SuperSuit's.

    python examples/sb3_ppo_shared.py --steps 2048                       # native (default)
    python examples/sb3_ppo_shared.py --steps 2048 --backend supersuit   # SuperSuit + wrappers
    python examples/sb3_ppo_shared.py --steps 2048 --env v1 --agent-death mask     # uav_fleet_v1
    python examples/sb3_ppo_shared.py --steps 2048 --env v1 --agent-death remove

Recipe (docs/integrations.md): ``VecMonitor(make_native_sb3_vec_env(num_envs=B, n_uavs=N))``, or
with SuperSuit's wrappers (here ``agent_indicator_v0``, a one-hot UAV id)
``VecMonitor(make_sb3_vec_env(env, num_vec_envs, num_cpus))``. Both give the same slots, seeding and
truncation signals. SuperSuit's own ``base_class="stable_baselines3"`` merges truncation into
``dones`` without ``TimeLimit.truncated`` (SB3 then never bootstraps the value of a truncated
episode) and fails on ``PPO(seed=...)``; :class:`uav_fleet_env.wrappers.SB3VecEnvAdapter` keeps
both.
Rewards are the mission distance (~100 per mission): ``VecNormalize`` scales them for PPO.

``--env v1`` trains on ``uav_fleet_v1`` (failures, repairs, preventive maintenance; ``--max-cycles``
is its ``max_cycles``) through the SuperSuit route, or natively with ``--agent-death mask``. Each
slot's action is ``[share weight, maintenance request > 0.5]``. ``--agent-death mask``: every UAV
keeps its slot (a down UAV observes it is down; its action is ignored), slots are done at the
horizon.
``--agent-death remove``: ``black_death_v0`` makes the slot of a UAV that goes down done
(``TimeLimit.truncated``: it comes back, so SB3 bootstraps), then a placeholder until the UAV is
back (``info["black_death"]``: SB3 learns from those transitions too, with reward 0).
"""

from __future__ import annotations

import argparse
import json

import numpy as np
import torch
from stable_baselines3 import PPO
from stable_baselines3.common.callbacks import BaseCallback
from stable_baselines3.common.vec_env import VecMonitor, VecNormalize
from supersuit import agent_indicator_v0, clip_actions_v0

from uav_fleet_env import uav_fleet_v0, uav_fleet_v1
from uav_fleet_env.wrappers import black_death_v0, make_native_sb3_vec_env, make_sb3_vec_env


def make_venv(
    n_uavs: int,
    max_cycles: int,
    num_vec_envs: int,
    num_cpus: int,
    backend: str,
    version: str = "v0",
    agent_death: str = "remove",
):
    if backend == "native":
        # SB3 clips PPO's Gaussian actions to the Box itself; the env reads them as share weights
        raw = make_native_sb3_vec_env(
            num_envs=num_vec_envs, n_uavs=n_uavs, max_cycles=max_cycles,
            env=f"uav_fleet_{version}",
        )  # fmt: skip
    else:
        if version == "v1":
            env = uav_fleet_v1.parallel_env(
                n_uavs=n_uavs, max_cycles=max_cycles, agent_death=agent_death
            )
        else:
            env = uav_fleet_v0.parallel_env(n_uavs=n_uavs, max_cycles=max_cycles)
        env = agent_indicator_v0(clip_actions_v0(env))  # + one-hot UAV id for the shared policy
        if version == "v1" and agent_death == "remove":
            env = black_death_v0(env)  # UAVs leave and rejoin: placeholder slots while down
        raw = make_sb3_vec_env(env, num_vec_envs=num_vec_envs, num_cpus=num_cpus)
    return VecNormalize(VecMonitor(raw), norm_obs=False, norm_reward=True, gamma=0.99)


class AvailabilityCounter(BaseCallback):
    """Counts, over training, the slot-steps of down UAVs (v1: a black-death placeholder with
    "remove", ``info["up"]`` False with "mask") and the UAVs back from the hangar. v0: zeros."""

    def __init__(self) -> None:
        super().__init__()
        self.down_slot_steps = self.returns = self.maintenance_started = 0

    def _on_step(self) -> bool:
        for info in self.locals["infos"]:
            self.down_slot_steps += bool(info.get("black_death")) or not info.get("up", True)
            self.returns += bool(info.get("returned"))
            self.maintenance_started += bool(info.get("maintenance_started"))
        return True


def main(argv: list[str] | None = None) -> dict:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    p.add_argument("--steps", type=int, default=20_000, help="total timesteps (slot steps)")
    p.add_argument("--n-uavs", type=int, default=4)
    p.add_argument(
        "--max-cycles", type=int, default=100, help="missions before truncation (v1 too)"
    )
    p.add_argument("--num-vec-envs", type=int, default=2)
    p.add_argument(
        "--num-cpus", type=int, default=0, help="SuperSuit's worker processes (0: in-process)"
    )
    p.add_argument(
        "--backend",
        choices=("native", "supersuit"),
        default=None,
        help="default: native for v0, supersuit for v1 (native there: --agent-death mask)",
    )
    p.add_argument("--n-steps", type=int, default=64, help="PPO rollout length per slot")
    p.add_argument("--env", choices=("v0", "v1"), default="v0", help="uav_fleet_v0 or _v1")
    p.add_argument("--agent-death", choices=("remove", "mask"), default="remove", help="v1 only")
    p.add_argument("--seed", type=int, default=0)
    args = p.parse_args(argv)
    if args.backend is None:
        args.backend = "supersuit" if args.env == "v1" else "native"
    if args.env == "v1" and args.backend == "native" and args.agent_death != "mask":
        p.error("--env v1 --backend native runs --agent-death mask (every UAV keeps its slot); "
                "'remove' runs on --backend supersuit (black_death_v0)")  # fmt: skip
    torch.set_num_threads(1)

    venv = make_venv(
        args.n_uavs,
        args.max_cycles,
        args.num_vec_envs,
        args.num_cpus,
        args.backend,
        args.env,
        args.agent_death,
    )
    model = PPO(
        "MlpPolicy",
        venv,
        n_steps=args.n_steps,
        batch_size=min(256, args.n_steps * venv.num_envs),
        n_epochs=4,
        seed=args.seed,
        device="cpu",
        policy_kwargs={"net_arch": [64, 64]},
        verbose=0,
    )
    counter = AvailabilityCounter()
    model.learn(total_timesteps=args.steps, callback=counter)
    # evaluate the shared policy: deterministic share weights, one episode per env copy
    obs = venv.reset()
    missions = np.zeros(venv.num_envs)
    done_once = np.zeros(venv.num_envs, bool)
    while not done_once.all():
        action, _ = model.predict(obs, deterministic=True)
        obs, _, dones, _ = venv.step(action)
        missions += ~done_once
        done_once |= dones
    logs = model.logger.name_to_value
    out = {
        "num_slots": int(venv.num_envs),
        "timesteps": int(model.num_timesteps),
        "ep_info_buffer": len(model.ep_info_buffer),
        "ep_len_mean": float(np.mean([e["l"] for e in model.ep_info_buffer]))
        if model.ep_info_buffer
        else None,
        "eval_missions_mean": float(missions.mean()),
        "value_loss": float(logs.get("train/value_loss", np.nan)),
    }
    if args.env == "v1":
        out |= {
            "down_slot_steps": counter.down_slot_steps,
            "returns": counter.returns,
            "maintenance_started": counter.maintenance_started,
        }
    venv.close()
    return out


if __name__ == "__main__":
    print(json.dumps(main(), indent=2))
