"""Tianshou: the AEC view of the fleet through ``tianshou.env.PettingZooEnv`` and a short
collection run with one policy shared by all UAVs (parameter sharing).

    python examples/tianshou_pettingzoo.py --steps 100

Recipe (docs/integrations.md): Tianshou's ``PettingZooEnv`` takes AEC envs only, so wrap
``uav_fleet_v0.env()`` (which is ``parallel_to_aec(parallel_env())``), never the ParallelEnv.
Agents act in turn; the mission is flown after the last UAV acted, so a collected "step" is one
agent's action and a mission takes ``n_uavs`` steps. Rewards come as one vector per step (one entry
per agent). Our action space is continuous, so there is no action mask in the observation, and
Tianshou 2.0.1's ``MultiAgentPolicy.forward`` then fails during collection (it reads
``batch.obs_next``, absent there: ``AttributeError: 'dict' object has no attribute 'obs_next'``).
With parameter sharing no dispatcher is needed: one ``Policy`` reads ``batch.obs.obs`` (the UAV's
observation) and ``batch.obs.agent_id``.
"""

from __future__ import annotations

import argparse
import json

import numpy as np
import torch
from tianshou.algorithm.algorithm_base import Policy
from tianshou.data import Batch, Collector, VectorReplayBuffer
from tianshou.env import DummyVectorEnv, PettingZooEnv

from uav_fleet_env import uav_fleet_v0


class MinHealthPolicy(Policy):
    """Share weight = the UAV's weakest component health (a strong heuristic, docs/baselines.md).

    A learned actor goes here the same way: ``batch.obs.obs`` is ``(batch, obs_dim)``.
    """

    def __init__(self, env: PettingZooEnv, n_components: int) -> None:
        super().__init__(action_space=env.action_space, observation_space=env.observation_space)
        self.n_components = n_components

    def forward(self, batch, state=None, **kwargs):
        obs = np.asarray(batch.obs.obs)
        weights = obs[:, : self.n_components].min(axis=1, keepdims=True)
        return Batch(act=np.maximum(weights, 1e-3).astype(np.float32))


def make_env(n_uavs: int, max_cycles: int) -> PettingZooEnv:
    return PettingZooEnv(uav_fleet_v0.env(n_uavs=n_uavs, max_cycles=max_cycles))


def main(argv: list[str] | None = None) -> dict:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    p.add_argument("--steps", type=int, default=400, help="agent steps to collect")
    p.add_argument("--n-uavs", type=int, default=4)
    p.add_argument("--max-cycles", type=int, default=30, help="missions before truncation")
    p.add_argument("--num-envs", type=int, default=2)
    p.add_argument("--seed", type=int, default=0)
    args = p.parse_args(argv)
    torch.set_num_threads(1)

    probe = make_env(args.n_uavs, args.max_cycles)
    policy = MinHealthPolicy(probe, n_components=probe.observation_space.shape[0] - 2)
    envs = DummyVectorEnv(
        [lambda: make_env(args.n_uavs, args.max_cycles) for _ in range(args.num_envs)]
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
    envs.close()
    return out


if __name__ == "__main__":
    print(json.dumps(main(), indent=2))
