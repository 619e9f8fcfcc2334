"""IPPO on RLlib: PPO (new API stack) with one RLModule shared by every UAV, then the paired
harness.

    python -m benchmarks.marl.ppo_rllib --scenario v0-n4 --seed 0 \
        --out runs/cells/ppo_rllib/v0-n4-s0.json

In the RLlib venv (``.venvs/rllib``: RLlib pins gymnasium 1.2.2, docs/integrations.md). The
recipe of ``examples/rllib_ppo.py``: the PettingZoo ParallelEnv (v1 with ``agent_death="mask"``:
RLlib refuses agents that come back) in ``ray.rllib.env.wrappers.pettingzoo_env.
ParallelPettingZooEnv``, every agent id mapped to the one module ``"shared"`` (a default PPO
``RLModule``: separate 64-64 tanh policy and value MLPs, a diagonal Gaussian whose log std is an
output of the policy net). Each UAV sees its own observation (no agent id), acts with its share
action (``--action-encoding weight``, the default: share weight in [0, 1]; ``logit``: share logit
in [-5, 5]; v1: and the maintenance request) and gets the team's reward. RLlib's new stack has no
reward normalisation, so the env is wrapped on our side (:class:`ScaledReward`, a PettingZoo
``BaseParallelWrapper``): reward x 0.01 (~1 per mission), as MAPPO's ``RewardScaling``.
Actions: ``normalize_actions=False, clip_actions=True``, so the Gaussian lives on the Box itself
and RLlib's module-to-env connector clips the sample to it, as SB3 does for ``ippo_sb3``.

Single process: no Ray workers (``num_env_runners=0``, ``num_learners=0``), ``--num-envs`` fleets
(16) stepped together by the local env runner (gymnasium's sync vector env), torch on one thread,
seeded by ``--seed`` (``.debugging(seed=...)``: torch, numpy and the envs' first reset) and run
with ``PYTHONHASHSEED=0`` (:func:`fixed_hash_seed`), without which runs differ.
Hyperparameters follow ``ippo_sb3`` where RLlib allows: 2048 missions per update (ippo: 128 x 16
fleets), minibatches of 512 agent steps, 4 epochs, lr 3e-4, gamma 0.99, lambda 0.95, clip 0.2, no
entropy bonus, value loss x 0.5, gradient norm 0.5, no KL penalty and no value clipping (RLlib's
defaults, 0.2 and 10, have no SB3 counterpart; RLlib clips the squared value error at 10, no
gradient beyond, which would stall the critic on returns of ~40). ``--steps`` counts environment
steps (missions, summed over the fleets; RLlib's ``num_env_steps_sampled_lifetime``): PPO
iterations run until it is reached.

**Budget.** ``DEFAULT_STEPS`` = 500,000 missions, meant to fit 15 minutes on one core: at the
rates measured with 16 fleets on a machine at load 3-4 on 2 cores (docs/marl_benchmark.md) of
1,000-1,250 missions/s at 4 UAVs (v0 and v1; 987/s over the 300,000-mission run on v0-n4) and
about 550-700 at 8 UAVs, 7-8 minutes at 4 UAVs and 12-15 at 8, plus ~15 s to start Ray and
build the algorithm.

The evaluation is the harness's (:mod:`benchmarks.marl.common`): the trained module's
deterministic action (the Gaussian's mean, what RLlib's ``GetActions`` takes with
``explore=False``), clipped to the Box by RLlib's own ``clip_action`` as its connector does, on
the observations :func:`common.v0_agent_observations` /
:func:`uav_fleet_env.observation.maintained_agent_observations` rebuild (bit for bit the env's).
"""

from __future__ import annotations

import argparse
import math
import os
import sys
from collections.abc import Sequence
from typing import Any

import gymnasium as gym
import numpy as np
from pettingzoo.utils.wrappers import BaseParallelWrapper

from benchmarks.marl import common

# torch and ray are imported where they are used: the command line's refusals and the
# re-execution of fixed_hash_seed() come before those ~3 s.

LEARNER = "ppo_rllib"
DEFAULT_STEPS = 500_000
"""Missions (summed over the fleets) of a full-budget run; see the module's docstring."""
REWARD_SCALE = 0.01
MODULE_ID = "shared"
ENV_NAME = "uav_fleet_marl_benchmark"
HASH_SEED = "0"
"""``PYTHONHASHSEED`` of a run (see :func:`fixed_hash_seed`)."""


class ScaledReward(BaseParallelWrapper):
    """Every agent's reward x ``scale``; everything else is the wrapped ParallelEnv's."""

    def __init__(self, env: Any, scale: float) -> None:
        super().__init__(env)
        self.scale = scale

    def step(self, actions):
        obs, rewards, terms, truncs, infos = self.env.step(actions)
        return obs, {a: self.scale * r for a, r in rewards.items()}, terms, truncs, infos


def env_creator(config: dict) -> Any:
    """RLlib's env (a ``ParallelPettingZooEnv``): ``config`` = ``{"scenario": name,
    "action_encoding": encoding}``."""
    from ray.rllib.env.wrappers.pettingzoo_env import ParallelPettingZooEnv

    scenario = common.get_scenario(config["scenario"])
    env = scenario.make_parallel_env(action_encoding=config["action_encoding"])
    return ParallelPettingZooEnv(ScaledReward(env, REWARD_SCALE))


def shared_policy(agent_id, episode=None, **kwargs) -> str:
    return MODULE_ID


def env_actions(a: np.ndarray, space: gym.spaces.Box, normalize: bool, clip: bool) -> np.ndarray:
    """What RLlib's ``NormalizeAndClipActions`` connector sends the env for module actions ``a``
    (K, D): unsquashed from [-1, 1] to the Box if ``normalize``, else clipped to it if ``clip``."""
    from ray.rllib.utils.spaces.space_utils import clip_action, unsquash_action

    if normalize:
        return np.stack([unsquash_action(x, space) for x in a])
    if clip:
        return np.stack([clip_action(x, space) for x in a])
    return a


def main(argv: Sequence[str] | None = None) -> dict:
    p = common.learner_parser(__doc__ or "", DEFAULT_STEPS, "environment steps (missions)")
    p.add_argument("--num-envs", type=int, default=16, help="fleets stepped together (16)")
    p.add_argument("--train-batch", type=int, default=2048, help="missions per PPO update (2048)")
    args = p.parse_args(argv)
    scenario = common.check_args(p, args)
    if args.num_envs < 1 or args.train_batch < 1:
        p.error("--num-envs and --train-batch must be >= 1")
    return run(args, scenario, argv)


def build_config(args: argparse.Namespace, scenario: common.Scenario) -> tuple[Any, dict]:
    """RLlib's ``PPOConfig`` of a cell and the hyperparameters its record holds."""
    from ray.rllib.algorithms.ppo import PPOConfig
    from ray.rllib.core.rl_module.multi_rl_module import MultiRLModuleSpec
    from ray.rllib.core.rl_module.rl_module import RLModuleSpec

    batch = min(args.train_batch, args.steps)
    hyper: dict[str, Any] = {
        "num_envs_per_env_runner": min(args.num_envs, batch),
        "train_batch_size_per_learner": batch,
        "minibatch_size": min(512, batch),  # RLlib: <= the train batch
        "num_epochs": 4,
        "lr": 3e-4,
        "gamma": 0.99,
        "lambda_": 0.95,
        "clip_param": 0.2,
        "entropy_coeff": 0.0,
        "vf_loss_coeff": 0.5,
        "grad_clip": 0.5,
        "use_kl_loss": False,
        "vf_clip_param": None,  # the record's JSON: inf in RLlib's config
        "fcnet_hiddens": [64, 64],
        "fcnet_activation": "tanh",
        "vf_share_layers": False,
        "normalize_actions": False,
        "clip_actions": True,
    }
    h = hyper
    config = (
        PPOConfig()
        .environment(
            ENV_NAME,
            env_config={"scenario": scenario.name, "action_encoding": args.action_encoding},
            normalize_actions=h["normalize_actions"],
            clip_actions=h["clip_actions"],
        )
        .framework("torch")
        .env_runners(
            num_env_runners=0,
            num_envs_per_env_runner=h["num_envs_per_env_runner"],
            rollout_fragment_length="auto",
        )
        .learners(num_learners=0)
        .multi_agent(policies={MODULE_ID}, policy_mapping_fn=shared_policy)
        .rl_module(
            rl_module_spec=MultiRLModuleSpec(
                rl_module_specs={
                    MODULE_ID: RLModuleSpec(
                        model_config={
                            "fcnet_hiddens": h["fcnet_hiddens"],
                            "fcnet_activation": h["fcnet_activation"],
                            "vf_share_layers": h["vf_share_layers"],
                        }
                    )
                }
            )
        )
        .training(
            train_batch_size_per_learner=batch,
            minibatch_size=h["minibatch_size"],
            num_epochs=h["num_epochs"],
            lr=h["lr"],
            gamma=h["gamma"],
            lambda_=h["lambda_"],
            clip_param=h["clip_param"],
            entropy_coeff=h["entropy_coeff"],
            vf_loss_coeff=h["vf_loss_coeff"],
            grad_clip=h["grad_clip"],
            grad_clip_by="global_norm",
            use_kl_loss=h["use_kl_loss"],
            vf_clip_param=math.inf,
        )
        .debugging(seed=args.seed)
    )
    return config, hyper


def module_act(module: Any, space: gym.spaces.Box, normalize: bool, clip: bool):
    """``obs (K, D) -> env actions (K, action_dim)``: the module's deterministic action (its
    inference distribution's ``to_deterministic()`` sample, the Gaussian's mean), then what
    RLlib's connector does before the env."""
    import torch
    from ray.rllib.core.columns import Columns

    dist_cls = module.get_inference_action_dist_cls()

    def act(obs: np.ndarray) -> np.ndarray:
        with torch.no_grad():
            out = module.forward_inference({Columns.OBS: torch.as_tensor(obs, dtype=torch.float32)})
            a = dist_cls.from_logits(out[Columns.ACTION_DIST_INPUTS]).to_deterministic().sample()
        return env_actions(a.numpy(), space, normalize, clip)

    return act


def run(args: argparse.Namespace, scenario: common.Scenario, argv: Sequence[str] | None) -> dict:
    import ray
    import torch
    from ray.tune.registry import register_env

    torch.set_num_threads(1)
    n = scenario.n_uavs
    enc = args.action_encoding
    register_env(ENV_NAME, env_creator)
    config, hyper = build_config(args, scenario)
    started_here = not ray.is_initialized()
    if started_here:
        ray.init(num_cpus=1, include_dashboard=False, log_to_driver=False)
    try:
        algo = config.build_algo()
        clock = common.Stopwatch()
        env_steps = agent_steps = iterations = 0
        while env_steps < args.steps:
            runners = algo.train()["env_runners"]
            iterations += 1
            env_steps = int(runners["num_env_steps_sampled_lifetime"])
            agent_steps = int(sum(runners["num_agent_steps_sampled_lifetime"].values()))
        train_seconds = clock.seconds()
        module = algo.get_module(MODULE_ID)
        space = env_creator(config.env_config).action_space["uav_0"]
        act = module_act(module, space, hyper["normalize_actions"], hyper["clip_actions"])
        policy_cls = common.SharedAgentFleetPolicy if scenario.is_v1 else common.SharedAgentPolicy
        evaluation = common.evaluate_policies(
            scenario, {LEARNER: policy_cls(act, LEARNER, enc)}, args.episodes, args.eval_seed
        )
        algo.stop()
    finally:
        if started_here:
            ray.shutdown()
    record = common.cell_record(
        learner=LEARNER,
        library="RLlib PPO (new API stack, IPPO)",
        scenario=scenario,
        seed=args.seed,
        env_steps=env_steps,
        agent_steps=agent_steps,
        train_seconds=train_seconds,
        evaluation=evaluation,
        command=common.command_line("benchmarks.marl.ppo_rllib", argv),
        config={
            "iterations": iterations,
            "reward_scale": REWARD_SCALE,
            "action_encoding": enc,
            "num_env_runners": 0,
            "num_learners": 0,
            "pythonhashseed": os.environ.get("PYTHONHASHSEED"),
            **hyper,
        },
        observation="own UAV's observation (v0: C + 2 entries; v1: C + 7), no agent id",
        action=common.action_description(enc, "diagonal Gaussian clipped to the Box"),
        reward=f"team reward per UAV x {REWARD_SCALE} (ScaledReward, env side)",
        versions=common.library_versions("ray"),
        notes=[f"{n} UAVs share the RLModule {MODULE_ID!r}"],
    )
    common.write_new(args.out, record)
    return record


def fixed_hash_seed() -> None:
    """Re-execute this command with ``PYTHONHASHSEED=0`` unless the hash seed is already fixed.

    RLlib's multi-agent connectors batch the agents in the order of sets of agent ids
    (``MultiAgentEpisode.get_agents_to_act()``), and a set of strings iterates in the order of
    their hashes, which Python salts per process: with a random salt the same ``--seed`` pairs the
    exploration noise with other UAVs, and two runs differ. Same process id, same pipes."""
    if os.environ.get("PYTHONHASHSEED", "random") == "random":
        env = {**os.environ, "PYTHONHASHSEED": HASH_SEED}
        os.execve(sys.executable, [sys.executable, *sys.orig_argv[1:]], env)


if __name__ == "__main__":
    fixed_hash_seed()
    print(common.summary_line(main()))
