"""TorchRL: the fleet through ``PettingZooWrapper`` (with the global state), ``check_env_specs``,
a rollout and one ``Collector`` batch.

    python examples/torchrl_pettingzoo.py --steps 64
    python examples/torchrl_pettingzoo.py --steps 64 --env v1 --agent-death mask
    python examples/torchrl_pettingzoo.py --steps 64 --env v1 --agent-death remove

Recipe (docs/integrations.md): ``PettingZooWrapper(env, return_state=True,
categorical_actions=False)``. All UAVs share one group ``"uav"``; the team ends together, so the
defaults (``use_mask=False``) fit. TorchRL builds its info spec from the *reset* infos and drops
keys missing there: our env returns the same info keys at reset and step, so ``health``,
``share``, ``failed_component``... reach the tensordict. For an env whose agents leave one by one
use ``use_mask=True, done_on_any=False``.

``--env v1`` (``uav_fleet_v1``; ``--max-cycles`` is its ``max_cycles``; action ``[share weight,
maintenance request > 0.5]``): with ``--agent-death mask`` the defaults fit as for v0 (every UAV
stays; a down UAV observes it is down, its action is ignored). With ``--agent-death remove``
(UAVs leave ``env.agents`` when they go down and rejoin when back) use ``use_mask=True,
done_on_any=False``: ``("uav", "mask")`` says who is up, the group's ``done`` who left, the root
``done`` the episode end. TorchRL sends an action for every agent of the group, and v1 refuses an
action for a UAV that is not in ``env.agents``: :class:`ActingAgentsOnly` drops those first.
"""

from __future__ import annotations

import argparse
import json

import torch
from pettingzoo.utils.wrappers import BaseParallelWrapper
from torchrl.collectors import Collector
from torchrl.envs.libs.pettingzoo import PettingZooWrapper
from torchrl.envs.utils import check_env_specs

from uav_fleet_env import uav_fleet_v0, uav_fleet_v1


class ActingAgentsOnly(BaseParallelWrapper):
    """Passes on the actions of the agents in ``env.agents`` only (TorchRL's ``use_mask=True``
    sends one for every agent of the group; ``uav_fleet_v1`` refuses those of down UAVs)."""

    def step(self, actions):
        return self.env.step({a: actions[a] for a in self.env.agents})


def make_env(
    n_uavs: int, max_cycles: int, seed: int, version: str = "v0", agent_death: str = "mask"
) -> PettingZooWrapper:
    if version == "v0":
        return PettingZooWrapper(
            env=uav_fleet_v0.parallel_env(n_uavs=n_uavs, max_cycles=max_cycles),
            return_state=True,
            categorical_actions=False,
            seed=seed,
        )
    env = uav_fleet_v1.parallel_env(n_uavs=n_uavs, max_cycles=max_cycles, agent_death=agent_death)
    if agent_death == "mask":  # a fixed agent set that ends together: the defaults fit
        return PettingZooWrapper(env=env, return_state=True, categorical_actions=False, seed=seed)
    return PettingZooWrapper(
        env=ActingAgentsOnly(env),
        return_state=True,
        categorical_actions=False,
        seed=seed,
        use_mask=True,  # ("uav", "mask"): who is in env.agents (up)
        done_on_any=False,  # the episode ends when every UAV is done, not at the first one down
    )


def main(argv: list[str] | None = None) -> dict:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    p.add_argument("--steps", type=int, default=200, help="frames in the Collector batch")
    p.add_argument("--n-uavs", type=int, default=4)
    p.add_argument("--max-cycles", type=int, default=50, help="missions before truncation (v1 too)")
    p.add_argument("--env", choices=("v0", "v1"), default="v0", help="uav_fleet_v0 or _v1")
    p.add_argument("--agent-death", choices=("remove", "mask"), default="mask", help="v1 only")
    p.add_argument("--seed", type=int, default=0)
    args = p.parse_args(argv)
    torch.set_num_threads(1)
    torch.manual_seed(args.seed)

    def make() -> PettingZooWrapper:
        return make_env(args.n_uavs, args.max_cycles, args.seed, args.env, args.agent_death)

    env = make()
    check_env_specs(env, seed=args.seed)
    # stops at the root done (the episode end), not at a UAV's own done (v1 "remove")
    rollout = env.rollout(max_steps=args.max_cycles, break_when_any_done=True)
    batch_collector = Collector(
        make(),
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
    if args.env == "v1":
        up = batch["next", "uav", "info", "up"].bool()
        out["batch_down_agent_steps"] = int((~up).sum())  # mask: observed down; remove: absent
        out["batch_returns"] = int(batch["next", "uav", "info", "returned"].bool().sum())
        if args.agent_death == "remove":
            mask = batch["next", "uav", "mask"]
            out["batch_masked_agent_steps"] = int((~mask).sum())
            out["batch_agent_dones"] = int(batch["next", "uav", "done"].sum())
    env.close()
    return out


if __name__ == "__main__":
    print(json.dumps(main(), indent=2))
