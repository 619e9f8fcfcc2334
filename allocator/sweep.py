"""Sweeps of the allocator's training over seeds, fleet sizes, policies and hyperparameters on Ray
Tune: each trial is one ``allocator.train`` run.

    python -m allocator.sweep --seeds 0 1 2 --n-uavs-list 2 4 \\
        --policies dirichlet gaussian-softmax logistic-normal --total-steps 30000 --out sweeps/main
    python -m allocator.sweep --spec sweeps/gap.yaml --out sweeps/gap
    python -m allocator.sweep --out sweeps/main                 # continue a stopped sweep
    python -m allocator.sweep --out sweeps/main --address auto  # on a running Ray cluster

The search space is a grid (every combination of the listed values is a trial), values fixed for
every trial, and optionally sampled values (``num_samples`` draws per grid point); any
``TrainConfig`` setting can appear in it by its dotted name, as ``train.py`` takes it
(``sac.lr`` for ``--sac.lr``), and an unknown name is an error. A spec file (YAML or JSON) holds
the same, and the command-line options override it::

    grid:                       # lists of values; the trials are their cartesian product
      seed: [0, 1, 2]
      n_uavs: [2, 4]
      sac.policy: [dirichlet, gaussian-softmax]
      sac.entropy.initial_gap: [0.25, 0.5]
    fixed:                      # the same in every trial
      total_steps: 30000
      sac.hidden_sizes: [256, 256]
    sample:                     # optional: uniform, loguniform, randint, choice
      sac.lr: {loguniform: [3.0e-5, 3.0e-4]}
    num_samples: 1              # draws of `sample` per grid point
    max_failures: 3             # retries of a failed trial, each from its last checkpoint

Each trial runs the trainer (``allocator.train.Trainer``) one evaluation period at a time with
one torch thread and 1 CPU, then reports the period's deterministic evaluation (the columns of
``eval.csv``: allocator and proportional missions, their paired difference and its 95 % CI) with
``tune.report``, together with a ``tune.Checkpoint`` holding the whole run directory
(``config.json``, the CSV logs, ``last.pt``, ``best.pt``). A retried trial restores that directory
and resumes exactly (``allocator.train.resume`` semantics); the sweep directory holds everything,
so a sweep started again with the same ``--out`` continues where it stopped (``Tuner.restore``)
and reruns no finished trial. ``python -m allocator.aggregate`` (also run at the end of a sweep,
into ``<out>/results``) turns the trials' final run directories into the results table and the
learning curves.

The search-space language is :mod:`allocator.sweep_spec` and the sweep directory's version marker
:mod:`allocator.sweep_directory` (neither needs Ray); this module is the Ray Tune driver and the
command line. Ray is an optional extra (``pip install -e ".[ray]"``) imported only inside
this module's functions; nothing else in the project imports it. ``docs/ray.md`` has the cluster
route.
"""

from __future__ import annotations

import argparse
import json
import os
import shlex
import shutil
import sys
import tempfile
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

if __package__ in (None, ""):
    sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from allocator.aggregate import EVAL_KEYS
from allocator.cli import add_config_arguments, parse_config_args
from allocator.plots import plot_run
from allocator.sweep_directory import prepare_directory
from allocator.sweep_spec import (
    FIELD_NAMES,
    RAY_EXTRA,
    SweepError,
    SweepSpec,
    load_spec_file,
    parse_grid,
    train_config,
)
from allocator.train import TrainConfig

RUN_DIR = "run"
"""The run directory's name inside each checkpoint (``<trial>/checkpoint_NNNNNN/run``)."""
METRIC = "allocator_missions_mean"
"""Tune's metric (mode max): the deterministic allocator's mean missions at an evaluation."""
CHECKPOINTS_KEPT = 2
"""Checkpoints kept per trial (the newest); each holds a copy of the run directory."""

ReportHook = Callable[[str, int], None]
"""``before_report(trial_id, checkpoint_step)``: see :func:`train_trial`."""


class RayNotInstalled(ImportError):
    """Ray Tune is missing: it is the optional ``ray`` extra."""


def import_ray() -> tuple[Any, Any]:
    """``(ray, ray.tune)``, or a ``RayNotInstalled`` that names the extra to install."""
    try:
        import ray
        from ray import tune
    except ImportError as err:
        raise RayNotInstalled(
            f"Ray Tune is not installed ({err}); sweeps need the optional extra: {RAY_EXTRA}"
        ) from err
    return ray, tune


# -- one trial ------------------------------------------------------------------------------------
def last_eval(run_path: Path) -> dict[str, float]:
    """The last row of a run's ``eval.csv`` as floats (``step`` as an int)."""
    import csv

    with (run_path / "eval.csv").open(newline="") as f:
        rows = list(csv.DictReader(f))
    if not rows:
        raise RuntimeError(f"{run_path}/eval.csv has no evaluation row")
    row = rows[-1]
    return {"step": int(row["step"]), **{k: float(row[k]) for k in EVAL_KEYS}}


def train_in_periods(trainer: Any, on_period: Callable[[dict[str, float]], None]) -> None:
    """Run ``trainer`` (started or restored) to its ``total_steps`` one evaluation period at a
    time, calling ``on_period`` with each period's evaluation after its ``last.pt`` is written.

    Drives ``Trainer.run_loop`` by raising ``cfg.total_steps`` to the next multiple of
    ``eval_every``: the loop evaluates and checkpoints whenever it reaches ``total_steps``, so it
    evaluates at exactly the steps of an uninterrupted run, and the result is identical to
    ``allocator.train.train`` (tested). ``elapsed_s`` in ``metrics.csv`` restarts each period.
    """
    cfg = trainer.cfg
    total = cfg.total_steps
    try:
        while trainer.progress.step < total:
            cfg.total_steps = min(
                total, (trainer.progress.step // cfg.eval_every + 1) * cfg.eval_every
            )
            trainer.run_loop()
            if trainer.progress.step >= total:
                plot_run(trainer.run)
            on_period(last_eval(trainer.run.path))
    finally:
        cfg.total_steps = total


def _copy_run(src: Path, dst: Path) -> None:
    shutil.copytree(src, dst, ignore=shutil.ignore_patterns(".lock", "*.tmp"))


def train_trial(config: dict[str, Any], before_report: ReportHook | None = None) -> None:
    """Tune function trainable: one training run, reported and checkpointed every evaluation.

    ``before_report`` (a fault-injection hook for tests) is called in the trial's worker before
    each report that follows one of the trial's checkpoints, with the trial id and the step of
    that checkpoint: whatever it raises (or a worker it kills) is a trial failure, retried from
    that checkpoint.
    """
    from ray import tune

    from allocator.run_directory import RunDirectory
    from allocator.train import Trainer

    cfg = train_config(config)
    context = tune.get_context()
    trial_id = context.get_trial_id()
    # Local scratch (the trial's working directory); the checkpoints are the durable copy.
    run_path = Path.cwd() / f"{RUN_DIR}-{trial_id}"
    if run_path.exists():
        shutil.rmtree(run_path)  # an earlier attempt's files: the checkpoint is the truth
    checkpoint = tune.get_checkpoint()
    if checkpoint is None:
        command = f"python -m allocator.sweep (trial {context.get_trial_name()})"
        run = RunDirectory.create(run_path, cfg.to_dict(), command=command)
    else:
        with checkpoint.as_directory() as saved:
            _copy_run(Path(saved) / RUN_DIR, run_path)
        run = RunDirectory.open(run_path)
    trainer = Trainer(cfg, run)
    if checkpoint is None:
        trainer.start()
    else:
        trainer.load_checkpoint()  # refuses a checkpoint of another config

    total = cfg.total_steps  # train_in_periods moves cfg.total_steps to each period's end

    # The step of the newest checkpoint Tune has of this trial (None: none yet).
    last_checkpoint = [trainer.progress.step if checkpoint is not None else None]

    def report(evaluation: dict[str, float]) -> None:
        prog = trainer.progress
        if before_report is not None and last_checkpoint[0] is not None:
            before_report(trial_id, last_checkpoint[0])
        recent = prog.lengths[-10:]
        metrics = {
            **evaluation,
            "episodes": prog.episodes,
            "missions_recent10": float(recent.mean()) if recent.size else float("nan"),
            "complete": prog.step >= total,
        }
        with tempfile.TemporaryDirectory(prefix="uav-ckpt-") as tmp:
            _copy_run(run_path, Path(tmp) / RUN_DIR)
            tune.report(metrics, checkpoint=tune.Checkpoint.from_directory(tmp))
        last_checkpoint[0] = prog.step

    with run.lock():
        train_in_periods(trainer, report)
    shutil.rmtree(run_path, ignore_errors=True)


def trial_dirname(trial: Any) -> str:
    """``n<N>-<policy>-s<seed>-<trial id>``: readable, unique."""
    c = trial.config
    defaults = TrainConfig()
    n, policy = c.get("n_uavs", defaults.n_uavs), c.get("sac.policy", defaults.sac.policy)
    return f"n{n}-{policy}-s{c.get('seed', defaults.seed)}-{trial.trial_id}"


# -- the driver -----------------------------------------------------------------------------------
@dataclass
class SweepOutcome:
    path: Path
    finished: int
    errored: list[str]
    results: Path | None


def run_sweep(
    out: str | os.PathLike,
    spec: SweepSpec | None,
    *,
    address: str | None = None,
    num_cpus: int | None = None,
    max_concurrent: int | None = None,
    aggregate: bool = True,
    command: str = "",
    verbose: int = 1,
    before_report: ReportHook | None = None,
) -> SweepOutcome:
    """Run (or continue) the sweep in ``out``; ``spec=None`` continues the saved one.

    Local by default (a new ``ray.init(address="local")``, all cores unless ``num_cpus``);
    ``address`` (or ``RAY_ADDRESS``) connects to a running cluster instead. A Ray instance
    that is already initialised (e.g. by a test or a notebook) is used as it is.
    ``before_report`` is every trial's fault-injection hook (:func:`train_trial`; tests only):
    Ray pickles it to the workers, so it must be a closure or an importable function.
    """
    ray, tune = import_ray()
    out = Path(out).resolve()
    spec = prepare_directory(out, spec, ray.__version__, command)
    trials = spec.check_trials()
    if not ray.is_initialized():
        if address or os.environ.get("RAY_ADDRESS"):
            if num_cpus is not None:
                raise SweepError("--num-cpus is for a local Ray instance; a cluster has its own")
            ray.init(address=address)
        else:
            # address="local": a new instance of our own, never a cluster that `ray start`
            # left running on this machine (plain ray.init() would join that one).
            ray.init(address="local", num_cpus=num_cpus, include_dashboard=False)
    # The importable module's functions, also under `python -m allocator.sweep` (where this
    # module is __main__): Ray then pickles them by reference, and workers import them.
    from allocator import sweep as this

    trainable = tune.with_resources(
        tune.with_parameters(this.train_trial, before_report=before_report),
        {"cpu": spec.cpus_per_trial},
    )
    if tune.Tuner.can_restore(str(out)):
        print(f"continuing the sweep in {out} ({trials} trials)", flush=True)
        tuner = tune.Tuner.restore(
            str(out),
            trainable,
            resume_unfinished=True,
            resume_errored=True,
            param_space=spec.param_space(tune),
        )
    else:
        print(f"starting a sweep of {trials} trials in {out}", flush=True)
        tuner = tune.Tuner(
            trainable,
            param_space=spec.param_space(tune),
            tune_config=tune.TuneConfig(
                metric=METRIC,
                mode="max",
                num_samples=spec.num_samples,
                max_concurrent_trials=max_concurrent,
                trial_dirname_creator=this.trial_dirname,
                trial_name_creator=this.trial_dirname,
            ),
            run_config=tune.RunConfig(
                name=out.name,
                storage_path=str(out.parent),
                failure_config=tune.FailureConfig(max_failures=spec.max_failures),
                checkpoint_config=tune.CheckpointConfig(num_to_keep=CHECKPOINTS_KEPT),
                verbose=verbose,
            ),
        )
    grid = tuner.fit()
    errored = [str(r.path) for r in grid if r.error is not None]
    finished = sum(1 for r in grid if r.error is None and r.metrics.get("complete"))
    results = None
    if aggregate and finished:
        from allocator import aggregate as agg

        results = out / "results"
        agg.write_results(
            [out],
            results,
            overwrite=True,
            command=f"python -m allocator.aggregate {out} --out {results}",
        )
    return SweepOutcome(out, finished, errored, results)


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="python -m allocator.sweep",
        description="Sweep allocator trainings over seeds, fleet sizes, policies and "
        "hyperparameters on Ray Tune (local, or a cluster with --address).",
        allow_abbrev=False,
    )
    parser.add_argument(
        "--out",
        type=Path,
        required=True,
        help="sweep directory (new, or an existing sweep to continue)",
    )
    parser.add_argument("--spec", type=Path, help="YAML or JSON search space (see the docstring)")
    parser.add_argument("--seeds", type=int, nargs="+", help="grid axis: seed")
    parser.add_argument(
        "--n-uavs-list", dest="n_uavs_axis", type=int, nargs="+",
        help="grid axis: n_uavs (the set arch's n_uavs_list setting: --grid or the spec)",
    )  # fmt: skip
    parser.add_argument("--policies", nargs="+", help="grid axis: sac.policy")
    parser.add_argument(
        "--grid",
        action="append",
        default=[],
        metavar="FIELD=VALUES",
        help="another grid axis: FIELD=V1,V2 or FIELD=[JSON list]; repeatable",
    )
    parser.add_argument("--num-samples", type=int, help="draws of the spec's `sample` section")
    parser.add_argument(
        "--max-failures",
        type=int,
        help="retries of a failed trial from its last checkpoint (default 3)",
    )
    parser.add_argument(
        "--address",
        help="Ray cluster to join ('auto', or host:port; default: "
        "RAY_ADDRESS if set, else a local instance)",
    )
    parser.add_argument("--num-cpus", type=int, help="CPUs of the local Ray instance (all cores)")
    parser.add_argument(
        "--max-concurrent", type=int, help="trials at once (default: as many as the CPUs allow)"
    )
    parser.add_argument(
        "--no-aggregate", action="store_true", help="skip writing <out>/results at the end"
    )
    parser.add_argument(
        "--dry-run", action="store_true", help="print the trials and exit (needs no Ray)"
    )
    # fixed TrainConfig settings (the same in every trial), as train.py takes them
    add_config_arguments(parser, TrainConfig, exclude=("n_uavs_list",))
    return parser


def spec_from_args(args: argparse.Namespace) -> SweepSpec | None:
    """The spec file (if any) overridden by the command line; None when nothing was given."""
    given_fixed = {n: getattr(args, n) for n in FIELD_NAMES if hasattr(args, n)}
    axes: dict[str, list[Any]] = {}
    axes_flags = (("seeds", "seed"), ("n_uavs_axis", "n_uavs"), ("policies", "sac.policy"))
    for flag, name in axes_flags:
        if getattr(args, flag):
            axes[name] = list(getattr(args, flag))
    for text in args.grid:
        name, values = parse_grid(text)
        if name in axes:
            raise SweepError(f"grid axis {name!r} given twice")
        axes[name] = values
    nothing = not (args.spec or axes or given_fixed or args.num_samples or args.max_failures)
    if nothing:
        return None
    doc: dict[str, Any] = {"grid": {}, "fixed": {}, "sample": {}}
    if args.spec:
        doc = load_spec_file(args.spec).to_dict()
    for name, values in axes.items():
        doc["fixed"].pop(name, None)
        doc["sample"].pop(name, None)
        doc["grid"][name] = values
    for name, value in given_fixed.items():
        doc["grid"].pop(name, None)
        doc["sample"].pop(name, None)
        doc["fixed"][name] = list(value) if isinstance(value, list | tuple) else value
    if args.num_samples is not None:
        doc["num_samples"] = args.num_samples
    if args.max_failures is not None:
        doc["max_failures"] = args.max_failures
    return SweepSpec.from_dict(doc, source="command line")


def main(argv: list[str] | None = None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    parser = build_parser()
    args = parse_config_args(parser, TrainConfig, argv)
    command = shlex.join(["python", "-m", "allocator.sweep", *argv])
    try:
        spec = spec_from_args(args)
        if args.dry_run:
            if spec is None:
                parser.error("--dry-run needs a search space")
            trials = spec.check_trials()
            for point in spec.grid_points():
                print(json.dumps(point))
            print(f"{trials} trials ({spec.num_samples} per grid point)")
            return 0
        outcome = run_sweep(
            args.out,
            spec,
            address=args.address,
            num_cpus=args.num_cpus,
            max_concurrent=args.max_concurrent,
            aggregate=not args.no_aggregate,
            command=command,
        )
    except (SweepError, RayNotInstalled) as err:
        parser.error(str(err))
    print(f"sweep directory: {outcome.path} ({outcome.finished} trials finished)")
    if outcome.results:
        print(f"results: {outcome.results / 'results.md'}")
    if outcome.errored:
        print(
            f"{len(outcome.errored)} trial(s) failed after their retries: "
            f"{', '.join(outcome.errored)}; run `python -m allocator.sweep --out {outcome.path}` "
            "to continue them from their last checkpoints",
            file=sys.stderr,
        )
        return 1
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
