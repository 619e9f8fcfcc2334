"""TorchRL: the fleet through ``PettingZooWrapper`` (with the global state), ``check_env_specs``,
a rollout and one ``Collector`` batch.

    python examples/torchrl_pettingzoo.py --steps 64

Recipe (docs/integrations.md): ``PettingZooWrapper(env, return_state=True,
categorical_actions=False)``. All UAVs share one group ``"uav"``; the team ends together, so the
defaults (``use_mask=False``) fit. TorchRL builds its info spec from the *reset* infos and drops
keys missing there: our env returns the same info keys at reset and step, so ``health``,
``share``, ``failed_component``... reach the tensordict. For an env whose agents leave one by one
use ``use_mask=True, done_on_any=False``.
"""

from __future__ import annotations

import argparse
import json

import torch
from torchrl.collectors import Collector
from torchrl.envs.libs.pettingzoo import PettingZooWrapper
from torchrl.envs.utils import check_env_specs

from uav_fleet_env import uav_fleet_v0


def make_env(n_uavs: int, max_cycles: int, seed: int) -> PettingZooWrapper:
    return PettingZooWrapper(
        env=uav_fleet_v0.parallel_env(n_uavs=n_uavs, max_cycles=max_cycles),
        return_state=True,
        categorical_actions=False,
        seed=seed,
    )


def main(argv: list[str] | None = None) -> dict:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    p.add_argument("--steps", type=int, default=200, help="frames in the Collector batch")
    p.add_argument("--n-uavs", type=int, default=4)
    p.add_argument("--max-cycles", type=int, default=50, help="missions before truncation")
    p.add_argument("--seed", type=int, default=0)
    args = p.parse_args(argv)
    torch.set_num_threads(1)
    torch.manual_seed(args.seed)

    env = make_env(args.n_uavs, args.max_cycles, args.seed)
    check_env_specs(env, seed=args.seed)
    rollout = env.rollout(max_steps=args.max_cycles, break_when_any_done=True)
    batch_collector = Collector(
        make_env(args.n_uavs, args.max_cycles, args.seed),
        policy=None,  # random actions from the action spec
        frames_per_batch=args.steps,
        total_frames=args.steps,
    )
    batch = next(iter(batch_collector))
    batch_collector.shutdown()
    share = rollout["next", "uav", "info", "share"]
    out = {
        "groups": {k: list(v) for k, v in env.group_map.items()},
        "state_shape": list(rollout["state"].shape),
        "rollout_steps": int(rollout.batch_size[0]),
        "rollout_share_sums": float(share.sum(-1).mean()),
        "batch_frames": int(batch.numel()),
        "batch_reward_mean": float(batch["next", "uav", "reward"].mean()),
        "batch_episodes_done": int(batch["next", "done"].sum()),
    }
    env.close()
    return out


if __name__ == "__main__":
    print(json.dumps(main(), indent=2))
