"""Stable-Baselines3 SAC on the centralized view ``uav_fleet/UAVFleetAllocation-v0``: one
controller sees the fleet's state and outputs all UAVs' share weights.

    python examples/sb3_sac_allocation.py --steps 500

Recipe (docs/integrations.md): ``gym.make("uav_fleet/UAVFleetAllocation-v0", n_uavs=4)`` after
``import uav_fleet_env`` (which registers it), ``TimeLimit`` is not needed (``max_cycles`` truncates
and the env reports ``truncated``). Rewards are mission distances (~100): scale them
(``TransformReward``) or SAC's entropy bonus is negligible. SB3's squashed Gaussian is not a
simplex policy; ``allocator/`` has the Dirichlet SAC of the paper.
"""

from __future__ import annotations

import argparse
import json

import gymnasium as gym
import numpy as np
import torch
from stable_baselines3 import SAC
from stable_baselines3.common.env_checker import check_env
from stable_baselines3.common.evaluation import evaluate_policy
from stable_baselines3.common.monitor import Monitor

import uav_fleet_env  # noqa: F401  (registers the Gymnasium ids)

REWARD_SCALE = 0.01  # mission distance units -> ~1 per mission


def make_env(n_uavs: int, max_cycles: int) -> gym.Env:
    env = gym.make("uav_fleet/UAVFleetAllocation-v0", n_uavs=n_uavs, max_cycles=max_cycles)
    return Monitor(gym.wrappers.TransformReward(env, lambda r: REWARD_SCALE * r))


def main(argv: list[str] | None = None) -> dict:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    p.add_argument("--steps", type=int, default=20_000, help="total timesteps (missions)")
    p.add_argument("--n-uavs", type=int, default=4)
    p.add_argument("--max-cycles", type=int, default=1000, help="missions before truncation")
    p.add_argument("--learning-starts", type=int, default=100)
    p.add_argument("--eval-episodes", type=int, default=2)
    p.add_argument("--seed", type=int, default=0)
    args = p.parse_args(argv)
    torch.set_num_threads(1)

    check_env(gym.make("uav_fleet/UAVFleetAllocation-v0", n_uavs=args.n_uavs))
    env = make_env(args.n_uavs, args.max_cycles)
    model = SAC(
        "MlpPolicy",
        env,
        learning_starts=min(args.learning_starts, args.steps // 2),
        batch_size=64,
        seed=args.seed,
        device="cpu",
        policy_kwargs={"net_arch": [64, 64]},
        verbose=0,
    )
    model.learn(total_timesteps=args.steps)
    eval_env = make_env(args.n_uavs, args.max_cycles)
    eval_env.reset(seed=args.seed + 10_000)
    rewards, lengths = evaluate_policy(
        model, eval_env, n_eval_episodes=args.eval_episodes, return_episode_rewards=True
    )
    out = {
        "timesteps": int(model.num_timesteps),
        "episodes_trained": len(env.get_episode_lengths()),
        "eval_missions_mean": float(np.mean(lengths)),
        "eval_distance_mean": float(np.mean(rewards)) / REWARD_SCALE,
        "ent_coef": float(torch.exp(model.log_ent_coef.detach()).item()),
    }
    env.close()
    return out


if __name__ == "__main__":
    print(json.dumps(main(), indent=2))
