"""Tianshou: the AEC view of the fleet through ``tianshou.env.PettingZooEnv`` and a short
collection run with one policy shared by all UAVs (parameter sharing).

    python examples/tianshou_pettingzoo.py --steps 100
    python examples/tianshou_pettingzoo.py --steps 100 --env v1   # uav_fleet_v1, agent_death="mask"

Recipe (docs/integrations.md): Tianshou's ``PettingZooEnv`` takes AEC envs only, so wrap
``uav_fleet_v0.env()`` (which is ``parallel_to_aec(parallel_env())``), never the ParallelEnv.
Agents act in turn; the mission is flown after the last UAV acted, so a collected "step" is one
agent's action and a mission takes ``n_uavs`` steps. Rewards come as one vector per step (one entry
per agent). Our action space is continuous, so there is no action mask in the observation, and
Tianshou 2.0.1's ``MultiAgentPolicy.forward`` then fails during collection (it reads
``batch.obs_next``, absent there: ``AttributeError: 'dict' object has no attribute 'obs_next'``).
With parameter sharing no dispatcher is needed: one ``Policy`` reads ``batch.obs.obs`` (the UAV's
observation) and ``batch.obs.agent_id``.

``--env v1`` collects on ``uav_fleet_v1.env(agent_death="mask")`` (``--max-cycles`` is its
``max_cycles``): every UAV acts in turn for the whole episode (a down UAV observes it is down, its
action is ignored). The action is ``[share weight, maintenance request > 0.5]``: the policy asks
for maintenance when the weakest component is below ``--maintain-below``. Not ``"remove"``:
Tianshou's ``PettingZooEnv`` reports the flags of the next agent to act, and the AEC view selects
a UAV that just went down first (to step it with ``None``), so Tianshou ends the whole episode
there (``truncated=True``) and resets the env at every UAV that goes down.
"""

from __future__ import annotations

import argparse
import json

import numpy as np
import torch
from tianshou.algorithm.algorithm_base import Policy
from tianshou.data import Batch, Collector, VectorReplayBuffer
from tianshou.env import DummyVectorEnv, PettingZooEnv

from uav_fleet_env import uav_fleet_v0, uav_fleet_v1

V1_OWN_FEATURES = 7
"""v1's observation: C healths, then 7 entries (mission legs, availability, hangar, time)."""


class MinHealthPolicy(Policy):
    """Share weight = the UAV's weakest component health (a strong heuristic, docs/baselines.md);
    v1 (``maintain_below`` set): and a maintenance request when it is below ``maintain_below``.

    A learned actor goes here the same way: ``batch.obs.obs`` is ``(batch, obs_dim)``.
    """

    def __init__(
        self, env: PettingZooEnv, n_components: int, maintain_below: float | None = None
    ) -> None:
        super().__init__(action_space=env.action_space, observation_space=env.observation_space)
        self.n_components = n_components
        self.maintain_below = maintain_below

    def forward(self, batch, state=None, **kwargs):
        obs = np.asarray(batch.obs.obs)
        weakest = obs[:, : self.n_components].min(axis=1, keepdims=True)
        act = np.maximum(weakest, 1e-3)
        if self.maintain_below is not None:  # v1: [share weight, maintenance request]
            act = np.concatenate([act, weakest < self.maintain_below], axis=1)
        return Batch(act=act.astype(np.float32))


def make_env(n_uavs: int, max_cycles: int, version: str = "v0") -> PettingZooEnv:
    if version == "v1":  # every UAV stays in the episode (see the module docstring)
        return PettingZooEnv(
            uav_fleet_v1.env(n_uavs=n_uavs, max_cycles=max_cycles, agent_death="mask")
        )
    return PettingZooEnv(uav_fleet_v0.env(n_uavs=n_uavs, max_cycles=max_cycles))


def main(argv: list[str] | None = None) -> dict:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    p.add_argument("--steps", type=int, default=400, help="agent steps to collect")
    p.add_argument("--n-uavs", type=int, default=4)
    p.add_argument("--max-cycles", type=int, default=30, help="missions before truncation (v1 too)")
    p.add_argument("--num-envs", type=int, default=2)
    p.add_argument("--env", choices=("v0", "v1"), default="v0", help="uav_fleet_v0 or _v1")
    p.add_argument(
        "--maintain-below", type=float, default=0.6, help="v1: request maintenance below this"
    )
    p.add_argument("--seed", type=int, default=0)
    args = p.parse_args(argv)
    torch.set_num_threads(1)

    probe = make_env(args.n_uavs, args.max_cycles, args.env)
    if args.env == "v1":
        n_components = probe.observation_space.shape[0] - V1_OWN_FEATURES
        policy = MinHealthPolicy(probe, n_components, maintain_below=args.maintain_below)
    else:
        policy = MinHealthPolicy(probe, n_components=probe.observation_space.shape[0] - 2)
    envs = DummyVectorEnv(
        [lambda: make_env(args.n_uavs, args.max_cycles, args.env) for _ in range(args.num_envs)]
    )
    envs.seed(args.seed)
    collector = Collector(policy, envs, VectorReplayBuffer(args.steps + 64, args.num_envs))
    collector.reset()
    stats = collector.collect(n_step=args.steps)
    buf = collector.buffer
    idx = buf.sample_indices(0)  # every stored transition (the sub-buffers are not contiguous)
    acts = buf.act[idx]
    out = {
        "agents": probe.agents,
        "n_collected_steps": int(stats.n_collected_steps),
        "n_collected_episodes": int(stats.n_collected_episodes),
        "buffer_len": len(buf),
        "agent_ids_seen": sorted(set(map(str, buf.obs.agent_id[idx]))),
        "action_range": [float(acts.min()), float(acts.max())],
        "reward_shape": list(buf.rew[idx].shape),
    }
    if args.env == "v1":
        obs = np.asarray(buf.obs.obs[idx])
        out["down_agent_steps"] = int((obs[:, n_components + 2] == 0).sum())  # own availability
        out["maintenance_requests"] = int((acts[:, 1] > 0.5).sum())
        out["share_weight_range"] = [float(acts[:, 0].min()), float(acts[:, 0].max())]
    envs.close()
    return out


if __name__ == "__main__":
    print(json.dumps(main(), indent=2))
