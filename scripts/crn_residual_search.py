"""Is there more to learn on top of wear_aware_tuned? A residual searched on whole episodes.

    python scripts/crn_residual_search.py --out results/crn_residual_search.json

SAC credits single decisions through a critic, and the effect of one decision is far below
what its critic resolves (README). This searches the same kind of residual by comparing whole
episodes instead: per UAV, a small network shared by all UAVs (6 features of that UAV and the
fleet -> 8 tanh units -> one logit) gives a multiplicative correction of the prior's
allocation (``allocator.features``, residual actions on ``wear_aware_tuned``); its output
layer starts at zero, i.e. at the prior itself. Antithetic evolution strategies (Salimans et
al. 2017): each iteration flies ``pairs`` perturbations ``theta +- sigma * eps`` on the same
fresh episodes (common random numbers), so each pair's difference in mean missions is paired,
and Adam follows their average. Training episodes come from seeds 10,000 and up; the result is
evaluated against ``wear_aware_tuned`` over 1000 paired episodes of each ``--eval-seeds``
(seed 0: the README's episodes).
"""

from __future__ import annotations

import argparse
import json
import shlex
import sys
from pathlib import Path

import numpy as np

from allocator.features import FeatureConfig, FleetFeatures
from baselines.harness import evaluate
from baselines.policy import Policy
from baselines.registry import make_policy
from baselines.results_io import output_problem, write_file
from uav_fleet_env.observation import FleetObservation

N_INPUTS = 6
TRAIN_SEED_BASE = 10_000
"""Training episodes use seeds TRAIN_SEED_BASE + 1000 * seed + iteration: never an eval seed."""


class SharedResidual(Policy):
    """Per-UAV logits from per-UAV features, one small network for every UAV."""

    name = "crn_residual"

    def __init__(self, n_uavs: int, theta: np.ndarray, hidden: int):
        theta = np.asarray(theta, dtype=float)
        if theta.shape != (n_params(hidden),):
            raise ValueError(f"theta must have {n_params(hidden)} entries, got {theta.shape}")
        self.n_uavs = n_uavs
        self.features = FleetFeatures(
            FeatureConfig(n_uavs=n_uavs, action="residual", prior="wear_aware_tuned")
        )
        k = N_INPUTS * hidden
        self.w1 = theta[:k].reshape(N_INPUTS, hidden)
        self.b1, self.w2 = theta[k : k + hidden], theta[k + hidden :]
        self._fresh = True

    def reset(self, batch: int, n_uavs: int) -> None:
        self._fresh = True

    def act(self, obs: FleetObservation) -> np.ndarray:
        if self._fresh:
            self.features.reset(obs)
            self._fresh = False
        x = self.features.observe(obs).astype(np.float64)
        n = self.n_uavs
        # x = [state | hover caps | cruise caps | capacity shares | horizon]
        at = x.shape[1] - 3 * n - 1
        per_uav = [x[:, at + k * n : at + (k + 1) * n] for k in range(3)]
        per_uav.append(self.features.prior_shares)
        logs = [np.log(n * s + 1e-6) for s in per_uav]
        phi = np.stack([*logs, np.repeat(x[:, -1:], n, 1), np.log(obs.health.min(2) + 1e-3)], -1)
        logit = np.tanh(phi / 4.0 @ self.w1 + self.b1) @ self.w2
        a = np.exp(logit - logit.max(1, keepdims=True))
        alloc = self.features.allocation(a / a.sum(1, keepdims=True))
        self.features.record(alloc * obs.active[:, None], obs.hover, obs.cruise)
        return alloc


def n_params(hidden: int) -> int:
    return N_INPUTS * hidden + 2 * hidden


def search(n: int, args: argparse.Namespace) -> dict:
    rng = np.random.default_rng([args.seed, n])
    theta = np.zeros(n_params(args.hidden))
    theta[: N_INPUTS * args.hidden] = rng.normal(0.0, 0.5, N_INPUTS * args.hidden)
    m, v, log = np.zeros_like(theta), np.zeros_like(theta), []
    for it in range(args.iters):
        eps = rng.normal(size=(args.pairs, theta.size))
        policies: dict[str, Policy] = {}
        for j in range(args.pairs):
            policies[f"+{j}"] = SharedResidual(n, theta + args.sigma * eps[j], args.hidden)
            policies[f"-{j}"] = SharedResidual(n, theta - args.sigma * eps[j], args.hidden)
        seed = TRAIN_SEED_BASE + 1000 * args.seed + it
        r = evaluate(policies, n, args.max_distance, args.episodes, seed)
        diff = np.array([r.paired(f"+{j}", f"-{j}").mean for j in range(args.pairs)])
        grad = (diff[:, None] * eps).mean(0) / (2 * args.sigma)
        m = 0.9 * m + 0.1 * grad
        v = 0.999 * v + 0.001 * grad**2
        step = (m / (1 - 0.9 ** (it + 1))) / (np.sqrt(v / (1 - 0.999 ** (it + 1))) + 1e-8)
        theta = theta + args.lr * step
        log.append({"iteration": it, "mean_abs_pair_diff": float(np.abs(diff).mean())})
    evals = []
    for seed in args.eval_seeds:
        policies = {"searched": SharedResidual(n, theta, args.hidden),
                    "wear_aware_tuned": make_policy("wear_aware_tuned")}  # fmt: skip
        r = evaluate(policies, n, args.max_distance, args.eval_episodes, seed)
        d = r.paired("searched", "wear_aware_tuned")
        evals.append({"seed": seed, "diff_mean": d.mean, "diff_ci95": list(d.ci95)})
        print(f"N={n} seed {seed}: searched - wear_aware_tuned {d.mean:+.3f} "
              f"[{d.ci95[0]:+.3f}, {d.ci95[1]:+.3f}]", flush=True)  # fmt: skip
    return {"n_uavs": n, "theta": theta.tolist(), "log": log, "evaluation": evals}


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--n-uavs-list", type=int, nargs="+", default=[4, 8, 12])
    parser.add_argument("--iters", type=int, default=60)
    parser.add_argument("--pairs", type=int, default=8, help="antithetic pairs per iteration")
    parser.add_argument("--episodes", type=int, default=200, help="episodes per iteration")
    parser.add_argument("--sigma", type=float, default=0.1)
    parser.add_argument("--lr", type=float, default=0.02)
    parser.add_argument("--hidden", type=int, default=8)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--eval-seeds", type=int, nargs="+", default=[0, 2])
    parser.add_argument("--eval-episodes", type=int, default=1000)
    parser.add_argument("--max-distance", type=float, default=200.0)
    parser.add_argument("--out", type=Path, required=True)
    parser.add_argument("--overwrite", action="store_true")
    args = parser.parse_args(argv)
    for name in ("iters", "pairs", "episodes", "hidden", "eval_episodes"):
        if getattr(args, name) < 1:
            parser.error(f"--{name.replace('_', '-')} must be >= 1, got {getattr(args, name)}")
    if min(args.n_uavs_list) < 1:
        parser.error(f"--n-uavs-list must be >= 1, got {args.n_uavs_list}")
    if not (args.sigma > 0 and args.lr > 0):  # False for NaN as well
        parser.error(f"--sigma and --lr must be > 0, got {args.sigma} and {args.lr}")
    if not 0 <= args.seed < 1000 or args.iters > 1000:
        parser.error("--seed must lie in [0, 1000) and --iters be <= 1000 (disjoint seeds)")
    if any(not 0 <= s < TRAIN_SEED_BASE for s in args.eval_seeds):
        parser.error(f"--eval-seeds must lie in [0, {TRAIN_SEED_BASE}): the training episodes "
                     "use the seeds above")  # fmt: skip
    if problem := output_problem(args.out, args.overwrite):
        parser.error(problem)
    doc = {
        "command": shlex.join(["python", "scripts/crn_residual_search.py", *sys.argv[1:]]),
        "config": {k: (str(v) if isinstance(v, Path) else v) for k, v in vars(args).items()},
        "fleets": [search(n, args) for n in args.n_uavs_list],
    }
    write_file(args.out, json.dumps(doc, indent=1) + "\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
