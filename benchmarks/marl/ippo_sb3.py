"""IPPO: Stable-Baselines3 PPO with one policy shared by every UAV, then the paired harness.

    python -m benchmarks.marl.ippo_sb3 --scenario v0-n4 --seed 0 \
        --out runs/cells/ippo_sb3/v0-n4-s0.json

Each UAV is one slot of an SB3 ``VecEnv`` (``num_fleets x N`` slots): on v0 the native batched vec
env (``make_native_sb3_vec_env``: every fleet in one core call), on v1 the SuperSuit route
(``make_sb3_vec_env``, ``agent_death="mask"``: the native vec env is v0's). The policy sees its
UAV's own observation, acts with its share action (v1: and the maintenance request), and gets the
team's reward; ``--action-encoding`` is the env's ``action_encoding``: ``weight`` (the default) a
share weight in [0, 1], ``logit`` a softmax logit in [-5, 5] (docs/marl_benchmark.md: PPO collapses
onto the equal split with either, at the Box's lower corner); rewards (~100 per mission) are scaled
by ``VecNormalize(norm_obs=False)`` (the observations already lie in [0, 1]). ``--steps`` counts
environment steps (missions, summed over the fleets); SB3's ``total_timesteps`` is that times N. The
evaluation is the harness's (:mod:`benchmarks.marl.common`): deterministic actions (the Gaussian's
mean, clipped to the Box).
"""

from __future__ import annotations

import argparse
from collections.abc import Sequence

import numpy as np
import torch
from stable_baselines3 import PPO
from stable_baselines3.common.vec_env import VecMonitor, VecNormalize

from benchmarks.marl import common

LEARNER = "ippo_sb3"
DEFAULT_STEPS = 1_000_000
"""Missions (summed over the fleets) of a full-budget run (``run_table``'s budget)."""


def make_venv(scenario: common.Scenario, num_fleets: int, action_encoding: str = "weight"):
    from uav_fleet_env.wrappers import make_native_sb3_vec_env, make_sb3_vec_env

    enc = {"action_encoding": action_encoding}
    if scenario.is_v1:
        raw = make_sb3_vec_env(scenario.make_parallel_env(**enc), num_vec_envs=num_fleets)
    else:
        raw = make_native_sb3_vec_env(num_envs=num_fleets, **scenario.env_kwargs(**enc))
    return VecNormalize(VecMonitor(raw), norm_obs=False, norm_reward=True, gamma=0.99)


def main(argv: Sequence[str] | None = None) -> dict:
    p = common.learner_parser(__doc__ or "", DEFAULT_STEPS, "environment steps (missions)")
    p.add_argument("--num-fleets", type=int, default=16, help="fleets stepped together (16)")
    p.add_argument("--n-steps", type=int, default=128, help="PPO rollout length per slot (128)")
    args = p.parse_args(argv)
    scenario = common.check_args(p, args)
    if args.num_fleets < 1 or args.n_steps < 1:
        p.error("--num-fleets and --n-steps must be >= 1")
    return run(args, scenario, argv)


def run(args: argparse.Namespace, scenario: common.Scenario, argv: Sequence[str] | None) -> dict:
    torch.set_num_threads(1)
    n = scenario.n_uavs
    enc = args.action_encoding
    venv = make_venv(scenario, args.num_fleets, enc)
    hyper = {
        "n_steps": args.n_steps,
        "batch_size": min(512, args.n_steps * venv.num_envs),
        "n_epochs": 4,
        "learning_rate": 3e-4,
        "gamma": 0.99,
        "gae_lambda": 0.95,
        "ent_coef": 0.0,
        "policy_kwargs": {"net_arch": [64, 64]},
    }
    model = PPO("MlpPolicy", venv, seed=args.seed, device="cpu", verbose=0, **hyper)
    clock = common.Stopwatch()
    model.learn(total_timesteps=args.steps * n)
    train_seconds = clock.seconds()
    venv.close()
    action_dim = 2 if scenario.is_v1 else 1

    def act(obs: np.ndarray) -> np.ndarray:
        a, _ = model.predict(obs, deterministic=True)
        return np.asarray(a).reshape(len(obs), action_dim)

    policy_cls = common.SharedAgentFleetPolicy if scenario.is_v1 else common.SharedAgentPolicy
    evaluation = common.evaluate_policies(
        scenario, {LEARNER: policy_cls(act, LEARNER, enc)}, args.episodes, args.eval_seed
    )
    record = common.cell_record(
        learner=LEARNER,
        library="stable-baselines3 PPO",
        scenario=scenario,
        seed=args.seed,
        env_steps=model.num_timesteps // n,
        agent_steps=model.num_timesteps,
        train_seconds=train_seconds,
        evaluation=evaluation,
        command=common.command_line("benchmarks.marl.ippo_sb3", argv),
        config={
            "num_fleets": args.num_fleets,
            "slots": venv.num_envs,
            "action_encoding": enc,
            **hyper,
        },
        observation="own UAV's observation (v0: C + 2 entries; v1: C + 7), no agent id",
        action=common.action_description(enc, "Gaussian clipped to the Box"),
        reward="team reward per UAV, VecNormalize(norm_reward=True)",
        versions=common.library_versions("stable-baselines3", "supersuit"),
    )
    common.write_new(args.out, record)
    return record


if __name__ == "__main__":
    print(common.summary_line(main()))
