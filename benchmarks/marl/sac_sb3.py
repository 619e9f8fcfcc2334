"""Centralized SAC: Stable-Baselines3 SAC on the Gymnasium allocation view, then the paired harness.

    python -m benchmarks.marl.sac_sb3 --scenario v0-n4 --seed 0 \
        --out runs/cells/sac_sb3/v0-n4-s0.json

One controller sees the fleet's ``state()`` (every UAV's healths and the upcoming mission, in [0,
1]; on v1 also every UAV's availability and the hangar) and outputs all N share actions
(``uav_fleet/UAVFleetAllocation-v0``; on v1 ``uav_fleet/MaintainedFleetAllocation-v0``, the N
shares then the N maintenance requests), SB3's tanh-squashed Gaussian rescaled to the Box
(``--action-encoding weight``, the default, share weights in [0, 1]; ``logit``, share logits in
[-5, 5] whose softmax is the allocation); rewards are scaled by 0.01 (``TransformReward``: ~1 per
mission, so that SAC's entropy term is not negligible). ``--steps`` counts environment steps
(missions). The evaluation is the harness's (:mod:`benchmarks.marl.common`), with deterministic
actions (the squashed mean).
"""

from __future__ import annotations

import argparse
from collections.abc import Sequence

import gymnasium as gym
import numpy as np
import torch
from stable_baselines3 import SAC

import uav_fleet_env  # noqa: F401  (registers the Gymnasium ids)
from benchmarks.marl import common

LEARNER = "sac_sb3"
DEFAULT_STEPS = 15_000
"""Missions of a full-budget run (``run_table``'s budget); docs/marl_benchmark.md times it."""
REWARD_SCALE = 0.01


def make_env(scenario: common.Scenario, action_encoding: str = "weight") -> gym.Env:
    kw = scenario.env_kwargs(action_encoding=action_encoding)
    if scenario.is_v1:
        del kw["agent_death"]  # the centralized view is v1's "mask" env seen by one agent
        env = gym.make("uav_fleet/MaintainedFleetAllocation-v0", **kw)
    else:
        env = gym.make("uav_fleet/UAVFleetAllocation-v0", **kw)
    return gym.wrappers.TransformReward(env, lambda r: REWARD_SCALE * r)


def main(argv: Sequence[str] | None = None) -> dict:
    p = common.learner_parser(__doc__ or "", DEFAULT_STEPS, "environment steps (missions)")
    p.add_argument("--learning-starts", type=int, default=1000, help="random steps first (1000)")
    args = p.parse_args(argv)
    scenario = common.check_args(p, args)
    if args.learning_starts < 0:
        p.error("--learning-starts must be >= 0")
    return run(args, scenario, argv)


def run(args: argparse.Namespace, scenario: common.Scenario, argv: Sequence[str] | None) -> dict:
    torch.set_num_threads(1)
    enc = args.action_encoding
    env = make_env(scenario, enc)
    hyper = {
        "learning_starts": min(args.learning_starts, args.steps // 2),
        "batch_size": 256,
        "buffer_size": 1_000_000,
        "learning_rate": 3e-4,
        "gamma": 0.99,
        "train_freq": 1,
        "policy_kwargs": {"net_arch": [256, 256]},
    }
    model = SAC("MlpPolicy", env, seed=args.seed, device="cpu", verbose=0, **hyper)
    clock = common.Stopwatch()
    model.learn(total_timesteps=args.steps)
    train_seconds = clock.seconds()
    env.close()

    def act(state: np.ndarray) -> np.ndarray:
        a, _ = model.predict(state, deterministic=True)
        return np.asarray(a).reshape(len(state), -1)

    central = common.CentralFleetPolicy if scenario.is_v1 else common.CentralPolicy
    evaluation = common.evaluate_policies(
        scenario, {LEARNER: central(act, LEARNER, enc)}, args.episodes, args.eval_seed
    )
    v1 = scenario.is_v1
    record = common.cell_record(
        learner=LEARNER,
        library="stable-baselines3 SAC",
        scenario=scenario,
        seed=args.seed,
        env_steps=model.num_timesteps,
        agent_steps=model.num_timesteps,
        train_seconds=train_seconds,
        evaluation=evaluation,
        command=common.command_line("benchmarks.marl.sac_sb3", argv),
        config={"reward_scale": REWARD_SCALE, "action_encoding": enc, **hyper},
        observation="the fleet's state(): "
        + (
            "N (C + 2) + 5: healths, availability, missions until back, hangar, mission, time"
            if v1
            else "N C healths + upcoming hover and cruise (N C + 2)"
        ),
        action=f"all N share {'logits, softmax' if enc == 'logit' else 'weights'}"
        + (" then all N maintenance requests (> 0.5)" if v1 else "")
        + ", tanh-squashed Gaussian rescaled to the Box",
        reward=f"{'the team reward' if v1 else 'mission distance'} x {REWARD_SCALE} "
        "(TransformReward)",
        versions=common.library_versions("stable-baselines3"),
    )
    common.write_new(args.out, record)
    return record


if __name__ == "__main__":
    print(common.summary_line(main()))
