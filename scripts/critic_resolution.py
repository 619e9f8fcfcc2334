"""Can the critic tell a better allocation from a worse one? Its action effects against the truth.

    python scripts/critic_resolution.py RUN/last.pt --episodes 100 --actions 8 --seed 0 \\
        --out results/critic_resolution-n4.json

For a trained residual run (``last.pt`` holds the critics), at several points of an episode flown
by the checkpoint's prior (``wear_aware_tuned`` or ``wear_aware``: the uniform residual action),
compare for M candidate actions:

- the critic's effect ``min Q(s, a_j) - min Q(s, uniform)``, and
- the true effect: the discounted scaled return of flying ``a_j`` once and then the prior to the
  end, minus the same with the uniform action, measured with common random numbers (every
  replica of an episode meets the same missions and wear noise, so the difference is exact for
  that episode, not a noisy estimate).

Candidates are samples of the run's own stochastic policy at that state: the actions SAC's actor
gradient compares. The continuation is the prior, not the stochastic policy the soft Q refers
to: a second-order difference for a one-step effect. Reported per point of the episode: the RMS
true effect, the RMS critic effect, the RMS of their difference, their correlation, the share of
pairs whose true effect is not zero (a mission's reward does not depend on the allocation, so
an action changes the return only if it changes which mission fails) and, among those, the
share the critic orders correctly against the uniform action.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np
import torch

from allocator.checkpoint import load_policy
from allocator.checkpoint_file import POLICY_FORMAT, TRAIN_FORMAT, read_checkpoint
from allocator.features import FleetFeatures
from allocator.sac import set_torch_threads
from baselines.results_io import output_problem, write_file
from uav_fleet_env.core import FleetSimulator, MissionParams, episode_seeds
from uav_fleet_env.observation import fleet_observation


def measure(
    path: Path,
    episodes: int,
    actions: int,
    seed: int,
    fractions: list[float],
    sample: bool = True,
) -> dict:
    """The comparison at each ``fractions`` point of the prior's episodes. ``sample=False``
    makes every candidate the uniform action (a check: every effect is then exactly zero)."""
    agent, features, train_cfg = load_policy(path)  # clear errors: missing, corrupt, foreign
    if read_checkpoint(path, (POLICY_FORMAT, TRAIN_FORMAT)).get("slim"):
        raise ValueError(f"{path} is a slim checkpoint without critics: pass a run's last.pt")
    if features.action != "residual":
        raise ValueError(f"{path} was trained with {features.action!r} actions, not residual")
    gamma, scale = train_cfg["sac"]["gamma"], agent.scaling.reward_scale
    n, m = features.n_uavs, actions
    gen = torch.Generator().manual_seed(seed)
    seeds = [s for s in episode_seeds(seed, episodes) for _ in range(m)]
    lengths = _prior_lengths(features, seeds[::m])
    rows = []
    for frac in fractions:
        sim = FleetSimulator(n, mission=MissionParams(max_distance=features.max_distance))
        sim.reset(seeds)
        feats = FleetFeatures(features, sim.degradation)
        feats.reset(fleet_observation(sim))
        uniform = np.full((len(seeds), n), 1.0 / n)
        snap = np.repeat(np.floor(frac * lengths).astype(int), m)  # per replica
        ret = np.zeros(len(seeds))
        live = ~sim.done
        q = np.full(len(seeds), np.nan)
        t = 0
        while live.any():
            x = agent.scaling.obs(feats.observe(fleet_observation(sim)))
            act = uniform.copy()
            now = (snap == t) & ~sim.done
            if now.any():
                with torch.no_grad():
                    xt = torch.as_tensor(x[now], dtype=torch.float32)
                    if sample:
                        sampled = agent.actor(xt).rsample(gen)
                    else:
                        sampled = torch.full((len(xt), n), 1.0 / n)
                    j = np.flatnonzero(now) % m
                    a = torch.where(torch.as_tensor(j == 0)[:, None], 1.0 / n, sampled)
                    q1, q2 = agent.critic(xt, a.float())
                q[now] = torch.minimum(q1, q2).numpy()
                act[now] = a.numpy()
            discount = gamma ** np.maximum(t - snap, 0)
            alloc = feats.allocation(act)
            hover, cruise = sim.mission_hover.copy(), sim.mission_cruise.copy()
            out = sim.step(alloc)
            feats.record(alloc, hover, cruise)
            after = t >= snap
            ret += np.where(live & after, discount * agent.scaling.reward(out.reward), 0.0)
            live &= ~sim.done
            t += 1
        ok = ~np.isnan(q).reshape(-1, m).any(axis=1)  # episodes still flying at the point
        true = (ret.reshape(-1, m) - ret.reshape(-1, m)[:, :1])[ok, 1:].ravel()
        crit = (q.reshape(-1, m) - q.reshape(-1, m)[:, :1])[ok, 1:].ravel()
        rows.append(_summary(frac, int(ok.sum()), true, crit))
    return {"checkpoint": str(path), "n_uavs": n, "gamma": gamma, "reward_scale": scale,
            "episodes": episodes, "actions": m, "seed": seed, "points": rows}  # fmt: skip


def _prior_lengths(features, seeds) -> np.ndarray:
    """Missions each episode lasts under the prior (where the snapshot points sit)."""
    sim = FleetSimulator(features.n_uavs, mission=MissionParams(max_distance=features.max_distance))
    sim.reset(seeds)
    feats = FleetFeatures(features, sim.degradation)
    feats.reset(fleet_observation(sim))
    uniform = np.full((len(seeds), features.n_uavs), 1.0 / features.n_uavs)
    while not sim.done.all():
        feats.observe(fleet_observation(sim))
        alloc = feats.allocation(uniform)
        hover, cruise = sim.mission_hover.copy(), sim.mission_cruise.copy()
        sim.step(alloc)
        feats.record(alloc, hover, cruise)
    return sim.missions_flown.astype(float)


def _summary(frac: float, states: int, true: np.ndarray, crit: np.ndarray) -> dict:
    nonzero = np.abs(true) > 1e-12
    agree = np.sign(true[nonzero]) == np.sign(crit[nonzero])
    return {
        "episode_fraction": frac,
        "states": states,
        "rms_true_effect": float(np.sqrt(np.mean(true**2))),
        "rms_critic_effect": float(np.sqrt(np.mean(crit**2))),
        "rms_critic_error": float(np.sqrt(np.mean((crit - true) ** 2))),
        "correlation": float(np.corrcoef(true, crit)[0, 1]) if true.std() > 0 else float("nan"),
        "sign_agreement": float(agree.mean()) if agree.size else float("nan"),
        "nonzero_share": float(nonzero.mean()),
        "mean_true_effect": float(true.mean()),
    }


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("checkpoint", type=Path, help="a residual run's last.pt (with critics)")
    parser.add_argument("--episodes", type=int, default=100)
    parser.add_argument("--actions", type=int, default=8, help="candidates per state (>= 2)")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--fractions", type=float, nargs="+", default=[0.0, 0.5, 0.8, 0.95])
    parser.add_argument("--out", type=Path)
    parser.add_argument("--overwrite", action="store_true")
    args = parser.parse_args(argv)
    if args.actions < 2 or args.episodes < 1:
        parser.error("--actions must be >= 2 and --episodes >= 1")
    if any(not 0.0 <= f < 1.0 for f in args.fractions):
        parser.error(f"--fractions must lie in [0, 1), got {args.fractions}")
    if args.out and (problem := output_problem(args.out, args.overwrite)):
        parser.error(problem)
    set_torch_threads(1)
    try:
        doc = measure(args.checkpoint, args.episodes, args.actions, args.seed, args.fractions)
    except (ValueError, FileNotFoundError) as err:
        parser.error(str(err))
    doc["command"] = " ".join(["python", "scripts/critic_resolution.py", *sys.argv[1:]])
    print("fraction  states  mean_true  rms_true  rms_critic  rms_error  corr   sign_ok")
    for r in doc["points"]:
        print(f"{r['episode_fraction']:8.2f}  {r['states']:6d}  {r['mean_true_effect']:+9.4f}  "
              f"{r['rms_true_effect']:8.4f}  {r['rms_critic_effect']:10.4f}  "
              f"{r['rms_critic_error']:9.4f}  {r['correlation']:+.2f}  "
              f"{r['sign_agreement']:.2f}")  # fmt: skip
    if args.out:
        write_file(args.out, json.dumps(doc, indent=2) + "\n")


if __name__ == "__main__":
    main()
