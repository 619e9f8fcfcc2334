"""RLlib: a few PPO iterations with one policy shared by all UAVs, on a local Ray instance,
through ``ray.rllib.env.wrappers.pettingzoo_env.ParallelPettingZooEnv``.

    python examples/rllib_ppo.py --steps 400      # in the RLlib venv (see below)
    python examples/rllib_ppo.py --steps 400 --env v1 --agent-death mask
    python examples/rllib_ppo.py --steps 400 --env v1 --agent-death remove --scenario attrition

RLlib pins gymnasium 1.2.2, so it lives in its own environment::

    python -m venv .venvs/rllib
    .venvs/rllib/bin/pip install torch==2.13.0 -e ".[rllib]"

Recipe (docs/integrations.md): register an env creator that returns
``ParallelPettingZooEnv(uav_fleet_v0.parallel_env(**config))``, map every agent id to one module
(``policy_mapping_fn=lambda agent_id, *a, **k: "shared"``). ``ParallelPettingZooEnv.render()``
calls ``render(self.render_mode)`` positionally: our ``render`` accepts that.

``--env v1`` trains on ``uav_fleet_v1`` (``--max-cycles`` is its ``max_cycles``; action ``[share
weight, maintenance request > 0.5]``). RLlib lets agents leave an episode but not come back:
``--agent-death mask`` (every UAV stays; a down UAV observes it is down, its action is ignored)
works in every scenario; ``--agent-death remove`` only where UAVs never return (``--scenario
attrition``: a failed UAV is lost, and leaves for good). With repairs or maintenance RLlib's
``MultiAgentEpisode`` refuses the UAV that is back: ``MultiAgentEnvError: Agent uav_0 already had
its `SingleAgentEpisode.is_done` set to True, but still received data in a following step!``.
"""

from __future__ import annotations

import argparse
import json

import ray
import torch
from ray.rllib.algorithms.ppo import PPOConfig
from ray.rllib.core.rl_module.multi_rl_module import MultiRLModuleSpec
from ray.rllib.core.rl_module.rl_module import RLModuleSpec
from ray.rllib.env.wrappers.pettingzoo_env import ParallelPettingZooEnv
from ray.tune.registry import register_env

from uav_fleet_env import uav_fleet_v0, uav_fleet_v1

ENV_NAME = "uav_fleet_v0"
ENV_NAME_V1 = "uav_fleet_v1"


def env_creator(config: dict) -> ParallelPettingZooEnv:
    return ParallelPettingZooEnv(uav_fleet_v0.parallel_env(**config))


def env_creator_v1(config: dict) -> ParallelPettingZooEnv:
    return ParallelPettingZooEnv(uav_fleet_v1.parallel_env(**config))


def shared_policy(agent_id, episode=None, **kwargs) -> str:
    return "shared"


def main(argv: list[str] | None = None) -> dict:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    p.add_argument("--steps", type=int, default=4000, help="env steps in total (all iterations)")
    p.add_argument("--iterations", type=int, default=2)
    p.add_argument("--n-uavs", type=int, default=4)
    p.add_argument("--max-cycles", type=int, default=50, help="missions before truncation (v1 too)")
    p.add_argument("--env", choices=("v0", "v1"), default="v0", help="uav_fleet_v0 or _v1")
    p.add_argument("--agent-death", choices=("remove", "mask"), default="mask", help="v1 only")
    p.add_argument("--scenario", default="maintenance", help="v1 only")
    p.add_argument(
        "--max-distance", type=float, default=None, help="v1 only: longer missions wear faster"
    )
    p.add_argument("--seed", type=int, default=0)
    args = p.parse_args(argv)
    torch.set_num_threads(1)

    if args.env == "v1":
        name, creator = ENV_NAME_V1, env_creator_v1
        env_config = {
            "n_uavs": args.n_uavs,
            "max_cycles": args.max_cycles,
            "scenario": args.scenario,
            "agent_death": args.agent_death,
        }
        if args.max_distance is not None:
            env_config["max_distance"] = args.max_distance
    else:
        name, creator = ENV_NAME, env_creator
        env_config = {"n_uavs": args.n_uavs, "max_cycles": args.max_cycles}
    probe = creator({**env_config, "render_mode": "ansi"})
    probe.reset(seed=args.seed)
    rendered = probe.render()  # RLlib's positional render(mode) call
    register_env(name, creator)
    batch = max(64, args.steps // args.iterations)
    config = (
        PPOConfig()
        .environment(name, env_config=env_config)
        .framework("torch")
        .env_runners(num_env_runners=0, rollout_fragment_length="auto")
        .learners(num_learners=0)
        .multi_agent(policies={"shared"}, policy_mapping_fn=shared_policy)
        .rl_module(
            rl_module_spec=MultiRLModuleSpec(
                rl_module_specs={"shared": RLModuleSpec(model_config={"fcnet_hiddens": [64, 64]})}
            )
        )
        .training(train_batch_size_per_learner=batch, minibatch_size=min(64, batch), num_epochs=2)
        .debugging(seed=args.seed)
    )
    started_here = not ray.is_initialized()
    if started_here:
        ray.init(num_cpus=1, include_dashboard=False, log_to_driver=False)
    try:
        algo = config.build_algo()
        results = [algo.train() for _ in range(args.iterations)]
        algo.stop()
    finally:
        if started_here:
            ray.shutdown()
    last = results[-1]
    runners = last.get("env_runners", {})
    out = {
        "iterations": len(results),
        "env_steps_sampled": int(runners.get("num_env_steps_sampled_lifetime", 0)),
        "agent_steps_sampled": int(
            sum(runners.get("num_agent_steps_sampled_lifetime", {}).values())
            if isinstance(runners.get("num_agent_steps_sampled_lifetime"), dict)
            else runners.get("num_agent_steps_sampled_lifetime", 0)
        ),
        "episode_return_mean": runners.get("episode_return_mean"),
        "episode_len_mean": runners.get("episode_len_mean"),
        "render_is_text": isinstance(rendered, str),
        "learner_modules": sorted(k for k in last.get("learners", {}) if not k.startswith("__")),
    }
    return out


if __name__ == "__main__":
    print(json.dumps(main(), indent=2, default=str))
