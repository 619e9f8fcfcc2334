"""MAPPO: TorchRL's multi-agent PPO recipe with a centralized critic on ``state()``, then the
paired harness.

    python -m benchmarks.marl.mappo_torchrl --scenario v0-n4 --seed 0 \
        --out runs/cells/mappo_torchrl/v0-n4-s0.json

The recipe of TorchRL's multi-agent PPO tutorial: ``PettingZooWrapper(return_state=True)`` (one
group ``"uav"``), a ``MultiAgentMLP`` actor shared by every UAV (``share_params=True``,
``centralized=False``) giving a ``TanhNormal`` on the action Box (``--action-encoding weight``, the
default: share weights in [0, 1]; ``logit``: share logits in [-5, 5], the env's softmax encoding),
``ClipPPOLoss`` with GAE, a ``Collector`` and a replay buffer sampled without replacement. MAPPO's
centralized critic reads the env's global ``state()`` (every UAV's healths and the mission; v1:
availability and hangar too) and gives every UAV the same value. Rewards are scaled by 0.01
(TorchRL's ``RewardScaling``: ~1 per mission). v1 runs with ``agent_death="mask"`` (a fixed agent
set that ends together: TorchRL's defaults fit). ``--steps`` counts environment steps (missions;
TorchRL's frames). The evaluation is the harness's (:mod:`benchmarks.marl.common`), with
deterministic actions (TorchRL's deterministic sample of the ``TanhNormal``: the tanh of
the Gaussian's mean, rescaled to the Box).
"""

from __future__ import annotations

import argparse
from collections.abc import Sequence

import numpy as np
import torch
from tensordict import TensorDict
from tensordict.nn import NormalParamExtractor, TensorDictModule
from torch import nn
from torchrl.collectors import Collector
from torchrl.data import LazyTensorStorage, ReplayBuffer, SamplerWithoutReplacement
from torchrl.envs import RewardScaling, TransformedEnv
from torchrl.envs.libs.pettingzoo import PettingZooWrapper
from torchrl.envs.utils import ExplorationType, set_exploration_type
from torchrl.modules import MLP, MultiAgentMLP, ProbabilisticActor, TanhNormal
from torchrl.objectives import ClipPPOLoss, ValueEstimators

from benchmarks.marl import common

LEARNER = "mappo_torchrl"
DEFAULT_STEPS = 50_000
"""Missions of a full-budget run (``run_table``'s budget); docs/marl_benchmark.md times it."""
REWARD_SCALE = 0.01
GROUP = "uav"


class StateCritic(nn.Module):
    """V(state) for the whole team, repeated for each of the ``n_agents`` UAVs (the shape of the
    group's rewards that GAE pairs it with)."""

    def __init__(self, state_dim: int, n_agents: int, num_cells: int) -> None:
        super().__init__()
        self.n_agents = n_agents
        self.mlp = MLP(
            in_features=state_dim,
            out_features=1,
            depth=2,
            num_cells=num_cells,
            activation_class=nn.Tanh,
        )

    def forward(self, state: torch.Tensor) -> torch.Tensor:
        v = self.mlp(state)
        return v.unsqueeze(-2).expand(*v.shape[:-1], self.n_agents, 1)


def make_env(
    scenario: common.Scenario, seed: int, action_encoding: str = "weight"
) -> TransformedEnv:
    base = PettingZooWrapper(
        env=scenario.make_parallel_env(action_encoding=action_encoding),
        return_state=True,
        categorical_actions=False,
        seed=seed,
    )
    return TransformedEnv(
        base, RewardScaling(loc=0.0, scale=REWARD_SCALE, in_keys=[(GROUP, "reward")])
    )


def build(env: TransformedEnv, n_agents: int, num_cells: int):
    obs_dim = env.observation_spec[GROUP, "observation"].shape[-1]
    state_dim = env.observation_spec["state"].shape[-1]
    action_spec = env.full_action_spec_unbatched[GROUP, "action"]
    act_dim = action_spec.shape[-1]
    actor_net = nn.Sequential(
        MultiAgentMLP(
            n_agent_inputs=obs_dim,
            n_agent_outputs=2 * act_dim,
            n_agents=n_agents,
            centralized=False,
            share_params=True,
            depth=2,
            num_cells=num_cells,
            activation_class=nn.Tanh,
        ),
        NormalParamExtractor(),
    )
    actor = ProbabilisticActor(
        TensorDictModule(
            actor_net,
            in_keys=[(GROUP, "observation")],
            out_keys=[(GROUP, "loc"), (GROUP, "scale")],
        ),
        spec=action_spec,
        in_keys=[(GROUP, "loc"), (GROUP, "scale")],
        out_keys=[(GROUP, "action")],
        distribution_class=TanhNormal,
        distribution_kwargs={"low": action_spec.space.low, "high": action_spec.space.high},
        return_log_prob=True,
    )
    critic = TensorDictModule(
        StateCritic(state_dim, n_agents, num_cells),
        in_keys=["state"],
        out_keys=[(GROUP, "state_value")],
    )
    return actor, critic, act_dim


def main(argv: Sequence[str] | None = None) -> dict:
    p = common.learner_parser(__doc__ or "", DEFAULT_STEPS, "environment steps (missions)")
    p.add_argument("--frames-per-batch", type=int, default=2000, help="frames per update (2000)")
    args = p.parse_args(argv)
    scenario = common.check_args(p, args)
    if args.frames_per_batch < 1:
        p.error("--frames-per-batch must be >= 1")
    return run(args, scenario, argv)


def run(args: argparse.Namespace, scenario: common.Scenario, argv: Sequence[str] | None) -> dict:
    torch.set_num_threads(1)
    torch.manual_seed(args.seed)
    n = scenario.n_uavs
    hyper = {
        "frames_per_batch": min(args.frames_per_batch, args.steps),
        "num_epochs": 4,
        "minibatch_size": 400,
        "lr": 3e-4,
        "max_grad_norm": 1.0,
        "clip_epsilon": 0.2,
        "gamma": 0.99,
        "lmbda": 0.95,
        "entropy_coeff": 1e-4,
        "num_cells": 64,
    }
    enc = args.action_encoding
    env = make_env(scenario, args.seed, enc)
    actor, critic, act_dim = build(env, n, hyper["num_cells"])
    total = (args.steps // hyper["frames_per_batch"]) * hyper["frames_per_batch"]
    total = max(total, hyper["frames_per_batch"])
    collector = Collector(
        env,
        actor,
        frames_per_batch=hyper["frames_per_batch"],
        total_frames=total,
        auto_register_policy_transforms=False,  # the policy is stateless: no InitTracker
    )
    buffer = ReplayBuffer(
        storage=LazyTensorStorage(hyper["frames_per_batch"]),
        sampler=SamplerWithoutReplacement(),
        batch_size=min(hyper["minibatch_size"], hyper["frames_per_batch"]),
    )
    loss = ClipPPOLoss(
        actor_network=actor,
        critic_network=critic,
        clip_epsilon=hyper["clip_epsilon"],
        entropy_coeff=hyper["entropy_coeff"],
        normalize_advantage=False,
    )
    loss.set_keys(
        reward=(GROUP, "reward"),
        action=(GROUP, "action"),
        value=(GROUP, "state_value"),
        done=(GROUP, "done"),
        terminated=(GROUP, "terminated"),
    )
    loss.make_value_estimator(ValueEstimators.GAE, gamma=hyper["gamma"], lmbda=hyper["lmbda"])
    optim = torch.optim.Adam(loss.parameters(), hyper["lr"])
    clock = common.Stopwatch()
    frames = 0
    for data in collector:
        frames += data.numel()
        with torch.no_grad():
            loss.value_estimator(
                data,
                params=loss.critic_network_params,
                target_params=loss.target_critic_network_params,
            )
        buffer.extend(data.reshape(-1))
        for _ in range(hyper["num_epochs"]):
            for _ in range(max(1, len(buffer) // buffer.batch_size)):
                parts = loss(buffer.sample())
                value = parts["loss_objective"] + parts["loss_critic"] + parts["loss_entropy"]
                value.backward()
                torch.nn.utils.clip_grad_norm_(loss.parameters(), hyper["max_grad_norm"])
                optim.step()
                optim.zero_grad()
        collector.update_policy_weights_()
    collector.shutdown()
    train_seconds = clock.seconds()

    def act(obs: np.ndarray) -> np.ndarray:
        td = TensorDict(
            {(GROUP, "observation"): torch.as_tensor(obs).reshape(-1, n, obs.shape[-1])},
            batch_size=[len(obs) // n],
        )
        with torch.no_grad(), set_exploration_type(ExplorationType.DETERMINISTIC):
            a = actor(td)[GROUP, "action"]
        return a.reshape(len(obs), act_dim).numpy()

    policy_cls = common.SharedAgentFleetPolicy if scenario.is_v1 else common.SharedAgentPolicy
    evaluation = common.evaluate_policies(
        scenario, {LEARNER: policy_cls(act, LEARNER, enc)}, args.episodes, args.eval_seed
    )
    record = common.cell_record(
        learner=LEARNER,
        library="TorchRL ClipPPOLoss (MAPPO)",
        scenario=scenario,
        seed=args.seed,
        env_steps=frames,
        agent_steps=frames * n,
        train_seconds=train_seconds,
        evaluation=evaluation,
        command=common.command_line("benchmarks.marl.mappo_torchrl", argv),
        config={"reward_scale": REWARD_SCALE, "action_encoding": enc, **hyper},
        observation="actor: own UAV's observation (v0: C + 2; v1: C + 7); critic: state()",
        action=common.action_description(enc, "TanhNormal on the Box"),
        reward=f"team reward per UAV x {REWARD_SCALE} (RewardScaling)",
        versions=common.library_versions("torchrl", "tensordict"),
    )
    common.write_new(args.out, record)
    return record


if __name__ == "__main__":
    print(common.summary_line(main()))
