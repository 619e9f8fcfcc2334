"""Simplex regression experiment: Dirichlet vs Gaussian-softmax vs logistic-normal (issue 5).

Tests the paper's claim (section 5.1, Figure 2) that the Dirichlet policy reaches half the MAE of
the Gaussian-softmax policy and is more robust to the learning rate. Every (policy, learning rate,
seed) is one SAC run with the same settings otherwise (gamma 0: a contextual bandit).

Usage::

    python -m allocator.experiments.simplex_regression --out results/simplex/
    python -m allocator.experiments.simplex_regression --out runs/simplex-quick --quick  # ~1 min

Writes to ``--out`` (an existing non-empty directory is refused unless ``--overwrite``):

* ``runs/<policy>_lr<lr>_seed<seed>.csv``: one row per evaluation (``update``, ``env_samples``,
  ``eval_mae`` of the deterministic action on a fixed set of evaluation questions shared by all
  runs, ``train_mae`` of the stochastic actions since the last row, ``entropy``, ``alpha``,
  ``target_entropy``, ``critic_loss``, ``wall_s``).
* ``summary.json``: the command, settings, runtime, the uniform-answer baseline, final MAE mean and
  95 % CI (Student t over seeds) per policy and learning rate, and the ratio Gaussian-softmax /
  Dirichlet per learning rate (with a seeded bootstrap interval over seeds).
* ``figure2.png``: MAE vs updates, mean and 95 % band over seeds, one panel per learning rate.

Training loop per run: a random warm-up of ``warmup`` questions; then each iteration draws
``samples_per_update`` fresh questions in one batch (``sample_questions``, no Python env loop),
answers them with the stochastic policy, stores them and does one SAC update.
"""

from __future__ import annotations

import argparse
import csv
import json
import math
import os
import shutil
import sys
import time
from collections.abc import Sequence
from concurrent.futures import ProcessPoolExecutor
from dataclasses import asdict, dataclass, field
from multiprocessing import get_context
from pathlib import Path

import numpy as np

from baselines.results_io import write_file

POLICY_NAMES = ("dirichlet", "gaussian-softmax", "logistic-normal")
DEFAULT_LRS = (1e-3, 1e-2, 3e-2)  # the paper's 0.01 and 0.03, plus a conventional 1e-3
EVAL_SEED = 12345  # the evaluation questions, identical for every run (paired comparison)
TASK_STREAM = 1  # spawn key separating a run's question stream from its agent seed
BOOTSTRAP_SAMPLES = 10_000
MAX_WORKERS = 2  # these machines have 2 cores: one process per core, one torch thread each
RUNS_DIR = "runs"
SUMMARY_FILE = "summary.json"
FIGURE_FILE = "figure2.png"
CSV_COLUMNS = (
    "update",
    "env_samples",
    "eval_mae",
    "train_mae",
    "entropy",
    "alpha",
    "target_entropy",
    "critic_loss",
    "wall_s",
)
# Two-sided 95 % Student-t quantiles t_{0.975, df} for df = 1..30 (no scipy dependency).
_T975 = (
    12.706, 4.303, 3.182, 2.776, 2.571, 2.447, 2.365, 2.306, 2.262, 2.228,
    2.201, 2.179, 2.160, 2.145, 2.131, 2.120, 2.110, 2.101, 2.093, 2.086,
    2.080, 2.074, 2.069, 2.064, 2.060, 2.056, 2.052, 2.048, 2.045, 2.042,
)  # fmt: skip
_Z975 = 1.960


@dataclass(frozen=True)
class RunSettings:
    """Settings shared by every run of the experiment."""

    k: int = 4
    """Simplex entries (the paper: 4)."""
    updates: int = 4000
    """SAC updates per run (45 runs of 4000 fit the 60-minute budget on 2 busy cores)."""
    samples_per_update: int = 1
    """Fresh questions answered and stored per update (the paper's update interval 1)."""
    warmup: int = 1000
    """Random-answer questions stored before the first update."""
    eval_every: int = 200
    """Updates between evaluations."""
    n_eval: int = 1000
    """Evaluation questions (fixed, shared by all runs)."""
    hidden_sizes: tuple[int, ...] = (256, 256)
    """Actor and critic widths (the paper's small-fleet network)."""
    batch_size: int = 256
    """SAC minibatch."""
    entropy_mode: str = "anneal"
    """Target entropy mode (``allocator.entropy``)."""
    entropy_patience: int = 500
    """Updates at the target before an annealing step (shorter than the fleet default)."""
    entropy_timeout: int = 2000
    """Forced annealing step after this many updates without one."""


@dataclass(frozen=True)
class RunSpec:
    """One run: a policy, a learning rate and a seed under shared settings."""

    policy: str
    lr: float
    seed: int
    settings: RunSettings = field(default_factory=RunSettings)

    @property
    def name(self) -> str:
        return f"{self.policy}_lr{self.lr:g}_seed{self.seed}"


def run_one(spec: RunSpec, csv_path: str | os.PathLike | None = None) -> dict:
    """Train one SAC agent on simplex regression; write its CSV; return its final metrics."""
    import torch

    from allocator.entropy import EntropyScheduleConfig
    from allocator.sac import SACAgent, SACConfig
    from uav_fleet_env.simplex_regression import mean_abs_error, sample_questions

    s = spec.settings
    config = SACConfig(
        policy=spec.policy,
        hidden_sizes=s.hidden_sizes,
        gamma=0.0,
        lr=spec.lr,
        actor_lr=None,  # the paper's one learning rate for every network (Table 1)
        batch_size=s.batch_size,
        buffer_size=s.warmup + s.updates * s.samples_per_update,
        entropy=EntropyScheduleConfig(
            mode=s.entropy_mode,
            initial_gap=0.25,  # the committed figures' gap, finer than the fleet's default
            gap_step=0.25,
            patience=s.entropy_patience,
            timeout=s.entropy_timeout,
        ),
    )
    agent = SACAgent(s.k - 1, s.k, config, seed=spec.seed)
    task_rng = np.random.default_rng(np.random.SeedSequence(spec.seed, spawn_key=(TASK_STREAM,)))
    eval_obs, eval_simplex, _ = sample_questions(np.random.default_rng(EVAL_SEED), s.n_eval, s.k)

    def store(obs: np.ndarray, simplex: np.ndarray, actions: np.ndarray) -> np.ndarray:
        mae = mean_abs_error(actions, simplex)
        n = len(obs)
        # Every question is a one-step episode: terminated, nothing to bootstrap.
        agent.buffer.add(obs, actions, -mae, obs, np.ones(n, bool), np.zeros(n, bool))
        return mae

    obs, simplex, _ = sample_questions(task_rng, s.warmup, s.k)
    store(obs, simplex, agent.random_actions(s.warmup))

    rows: list[dict] = []
    metrics: list[dict] = []
    train_mae: list[np.ndarray] = []
    start = time.perf_counter()
    for update in range(1, s.updates + 1):
        obs, simplex, _ = sample_questions(task_rng, s.samples_per_update, s.k)
        train_mae.append(store(obs, simplex, agent.act(obs, deterministic=False)))
        metrics.append(agent.update())  # tensors; converted once per evaluation below
        if update % s.eval_every == 0 or update == s.updates:
            stacked = {key: torch.stack([m[key] for m in metrics]).mean() for key in metrics[0]}
            eval_mae = mean_abs_error(agent.act(eval_obs, deterministic=True), eval_simplex)
            rows.append(
                {
                    "update": update,
                    "env_samples": s.warmup + update * s.samples_per_update,
                    "eval_mae": float(eval_mae.mean()),
                    "train_mae": float(np.concatenate(train_mae).mean()),
                    "entropy": float(stacked["entropy"]),
                    "alpha": float(stacked["alpha"]),
                    "target_entropy": float(stacked["target_entropy"]),
                    "critic_loss": float(stacked["critic_loss"]),
                    "wall_s": time.perf_counter() - start,
                }
            )
            metrics, train_mae = [], []
    if csv_path is not None:
        write_csv(csv_path, rows)
    return {
        "policy": spec.policy,
        "lr": spec.lr,
        "seed": spec.seed,
        "final_mae": rows[-1]["eval_mae"],
        "wall_s": rows[-1]["wall_s"],
    }


def write_csv(path: str | os.PathLike, rows: Sequence[dict]) -> None:
    with open(path, "w", newline="") as f:
        writer = csv.DictWriter(f, fieldnames=CSV_COLUMNS)
        writer.writeheader()
        writer.writerows(rows)


def read_csv(path: str | os.PathLike) -> dict[str, np.ndarray]:
    """A run's CSV as columns of floats."""
    with open(path, newline="") as f:
        rows = list(csv.DictReader(f))
    return {col: np.array([float(r[col]) for r in rows]) for col in CSV_COLUMNS}


def mean_ci95(values: Sequence[float]) -> tuple[float, float]:
    """Mean and 95 % CI half-width (Student t) of ``values``; half-width NaN for one value."""
    x = np.asarray(values, np.float64)
    if len(x) < 2:
        return float(x.mean()), math.nan
    df = len(x) - 1
    t = _T975[df - 1] if df <= len(_T975) else _Z975
    return float(x.mean()), float(t * x.std(ddof=1) / math.sqrt(len(x)))


def bootstrap_ratio(num: Sequence[float], den: Sequence[float], seed: int = 0) -> list[float]:
    """95 % percentile-bootstrap interval of mean(num) / mean(den), resampling seeds."""
    rng = np.random.default_rng(seed)
    n, d = np.asarray(num), np.asarray(den)
    i = rng.integers(0, len(n), (BOOTSTRAP_SAMPLES, len(n)))
    j = rng.integers(0, len(d), (BOOTSTRAP_SAMPLES, len(d)))
    ratios = n[i].mean(1) / d[j].mean(1)
    return [float(v) for v in np.percentile(ratios, [2.5, 97.5])]


def summarise(results: Sequence[dict]) -> dict:
    """Per (policy, lr) final MAE mean +- 95 % CI, and Gaussian-softmax / Dirichlet ratios."""
    groups: dict[tuple[str, float], list[float]] = {}
    for r in results:
        groups.setdefault((r["policy"], r["lr"]), []).append(r["final_mae"])
    table = []
    for (policy, lr), maes in sorted(groups.items()):
        mean, ci = mean_ci95(maes)
        table.append(
            {"policy": policy, "lr": lr, "n_seeds": len(maes), "final_mae_mean": mean,
             "final_mae_ci95": ci, "final_mae_per_seed": maes}
        )  # fmt: skip
    ratios = []
    for lr in sorted({lr for _, lr in groups}):
        gs, di = groups.get(("gaussian-softmax", lr)), groups.get(("dirichlet", lr))
        if gs and di:
            ratios.append(
                {"lr": lr, "ratio": float(np.mean(gs) / np.mean(di)),
                 "bootstrap95": bootstrap_ratio(gs, di)}
            )  # fmt: skip
    return {"table": table, "ratio_gaussian_softmax_over_dirichlet": ratios}


def format_table(summary: dict) -> str:
    """Markdown table of the summary (for the README and the notebook)."""
    lines = [
        "| policy | lr | seeds | final MAE (mean ± 95 % CI) |",
        "|---|---|---|---|",
    ]
    for row in summary["table"]:
        lines.append(
            f"| {row['policy']} | {row['lr']:g} | {row['n_seeds']} | "
            f"{row['final_mae_mean']:.4f} ± {row['final_mae_ci95']:.4f} |"
        )
    lines.append("")
    lines.append("| lr | MAE ratio gaussian-softmax / dirichlet | bootstrap 95 % |")
    lines.append("|---|---|---|")
    for r in summary["ratio_gaussian_softmax_over_dirichlet"]:
        lo, hi = r["bootstrap95"]
        lines.append(f"| {r['lr']:g} | {r['ratio']:.2f} | [{lo:.2f}, {hi:.2f}] |")
    return "\n".join(lines)


def load_summary(out: str | os.PathLike) -> dict:
    """The ``summary.json`` of an experiment directory."""
    path = Path(out) / SUMMARY_FILE
    if not path.exists():
        raise FileNotFoundError(
            f"{path} not found; run `python -m allocator.experiments.simplex_regression "
            f"--out {out}` first"
        )
    return json.loads(path.read_text())


def plot_results(out: str | os.PathLike, save: bool = False):
    """Figure 2 style: eval MAE vs updates, mean and 95 % band over seeds, a panel per lr.

    Returns the matplotlib figure (saved as ``figure2.png`` in ``out`` if ``save``).
    """
    import matplotlib

    if save:
        matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    summary = load_summary(out)
    lrs = sorted({row["lr"] for row in summary["table"]})
    fig, axes = plt.subplots(1, len(lrs), figsize=(4.2 * len(lrs), 3.4), sharey=True, squeeze=False)
    for ax, lr in zip(axes[0], lrs, strict=True):
        for policy in POLICY_NAMES:
            curves = [
                read_csv(Path(out) / RUNS_DIR / f"{RunSpec(policy, lr, r['seed']).name}.csv")
                for r in summary["runs"]
                if r["policy"] == policy and r["lr"] == lr
            ]
            if not curves:
                continue
            steps = curves[0]["update"]
            mae = np.stack([c["eval_mae"] for c in curves])
            mean = mae.mean(0)
            half = np.array([mean_ci95(col)[1] for col in mae.T]) if len(curves) > 1 else 0 * mean
            (line,) = ax.plot(steps, mean, label=policy)
            ax.fill_between(steps, mean - half, mean + half, color=line.get_color(), alpha=0.25)
        ax.axhline(summary["uniform_mae"], color="gray", ls="--", lw=1, label="uniform answer")
        ax.set_title(f"lr = {lr:g}")
        ax.set_xlabel("SAC updates")
        ax.set_yscale("log")
    axes[0][0].set_ylabel("evaluation MAE (log scale)")
    axes[0][-1].legend(fontsize=8)
    fig.tight_layout()
    if save:
        write_file(Path(out) / FIGURE_FILE, lambda f: fig.savefig(f, format="png", dpi=120))
    return fig


def _prepare_out(out: Path, overwrite: bool) -> None:
    if out.exists() and not out.is_dir():
        raise SystemExit(f"--out {out} exists and is not a directory")
    if out.exists() and any(out.iterdir()):
        if not overwrite:
            raise SystemExit(f"--out {out} exists and is not empty; pass --overwrite to replace it")
        # Remove only what this script writes; anything else in the directory is left alone.
        shutil.rmtree(out / RUNS_DIR, ignore_errors=True)
        for name in (SUMMARY_FILE, FIGURE_FILE):
            (out / name).unlink(missing_ok=True)
    (out / RUNS_DIR).mkdir(parents=True, exist_ok=True)


def _worker_init() -> None:
    from allocator.sac import set_torch_threads

    set_torch_threads(1)


def _run_to_csv(spec: RunSpec, runs_dir: str) -> dict:
    return run_one(spec, Path(runs_dir) / f"{spec.name}.csv")


def run_experiment(
    out: str | os.PathLike,
    policies: Sequence[str] = POLICY_NAMES,
    lrs: Sequence[float] = DEFAULT_LRS,
    seeds: Sequence[int] = range(5),
    settings: RunSettings | None = None,
    workers: int = MAX_WORKERS,
    overwrite: bool = False,
    command: str | None = None,
    progress: bool = True,
) -> dict:
    """Run every (policy, lr, seed); write CSVs, ``summary.json`` and the figure; return summary."""
    from uav_fleet_env.simplex_regression import uniform_answer_mae

    unknown = sorted(set(policies) - set(POLICY_NAMES))
    if unknown:
        raise ValueError(f"unknown policies {unknown}; valid: {list(POLICY_NAMES)}")
    if not 1 <= workers <= MAX_WORKERS:
        raise ValueError(f"workers must be in [1, {MAX_WORKERS}] on this machine, got {workers}")
    settings = settings or RunSettings()
    out = Path(out)
    _prepare_out(out, overwrite)
    specs = [RunSpec(p, float(lr), int(s), settings) for p in policies for lr in lrs for s in seeds]
    start = time.perf_counter()
    results = []
    with ProcessPoolExecutor(workers, get_context("spawn"), initializer=_worker_init) as pool:
        futures = [pool.submit(_run_to_csv, spec, str(out / RUNS_DIR)) for spec in specs]
        for i, future in enumerate(futures, 1):
            results.append(future.result())
            if progress:
                r = results[-1]
                print(
                    f"[{i}/{len(specs)}] {r['policy']} lr={r['lr']:g} seed={r['seed']}: "
                    f"final MAE {r['final_mae']:.4f} ({r['wall_s']:.0f} s)",
                    file=sys.stderr,
                    flush=True,
                )
    summary = {
        "command": command,
        "settings": {**asdict(settings), "hidden_sizes": list(settings.hidden_sizes)},
        "policies": list(policies),
        "lrs": [float(lr) for lr in lrs],
        "seeds": [int(s) for s in seeds],
        "workers": workers,
        "runtime_s": time.perf_counter() - start,
        "uniform_mae": uniform_answer_mae(np.random.default_rng(EVAL_SEED), settings.k),
        "runs": results,
        **summarise(results),
    }
    write_file(out / SUMMARY_FILE, json.dumps(summary, indent=2))
    plot_results(out, save=True)
    return summary


QUICK = RunSettings(
    updates=300, warmup=256, eval_every=50, n_eval=256, hidden_sizes=(32, 32), batch_size=64
)


def main(argv: Sequence[str] | None = None) -> None:
    parser = argparse.ArgumentParser(
        prog="python -m allocator.experiments.simplex_regression",
        description=__doc__.split("\n\n")[0],
    )
    parser.add_argument("--out", required=True, type=Path, help="output directory")
    parser.add_argument("--overwrite", action="store_true", help="replace an existing --out")
    parser.add_argument("--quick", action="store_true", help="tiny CI-sized run (2 seeds)")
    parser.add_argument("--policies", nargs="+", default=list(POLICY_NAMES), choices=POLICY_NAMES)
    parser.add_argument("--lrs", nargs="+", type=float, default=list(DEFAULT_LRS))
    parser.add_argument("--seeds", type=int, default=None, help="seeds 0..N-1 (default 5)")
    parser.add_argument("--updates", type=int, default=None, help="SAC updates per run")
    parser.add_argument("--k", type=int, default=None, help="simplex entries (default 4)")
    parser.add_argument("--workers", type=int, default=min(MAX_WORKERS, os.cpu_count() or 1))
    args = parser.parse_args(argv)

    settings = QUICK if args.quick else RunSettings()
    overrides = {"updates": args.updates, "k": args.k}
    settings = RunSettings(
        **{**asdict(settings), **{k: v for k, v in overrides.items() if v is not None}}
    )
    n_seeds = args.seeds if args.seeds is not None else (2 if args.quick else 5)
    command = "python -m allocator.experiments.simplex_regression " + " ".join(
        sys.argv[1:] if argv is None else argv
    )
    summary = run_experiment(
        args.out, args.policies, args.lrs, range(n_seeds), settings, args.workers,
        args.overwrite, command,
    )  # fmt: skip
    print(format_table(summary))
    print(f"runtime {summary['runtime_s']:.0f} s; results in {args.out}")


if __name__ == "__main__":
    main()
