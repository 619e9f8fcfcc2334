"""Sweeps of the allocator's training over seeds, fleet sizes, policies and hyperparameters on Ray
Tune: each trial is one ``allocator.train`` run.

    python -m allocator.sweep --seeds 0 1 2 --fleet-sizes 2 4 \\
        --policies dirichlet gaussian-softmax logistic-normal --total-steps 30000 --out sweeps/main
    python -m allocator.sweep --spec sweeps/gap.yaml --out sweeps/gap
    python -m allocator.sweep --out sweeps/main                 # continue a stopped sweep
    python -m allocator.sweep --out sweeps/main --address auto  # on a running Ray cluster

The search space is a grid (every combination of the listed values is a trial), values fixed for
every trial, and optionally sampled values (``num_samples`` draws per grid point); any
``TrainConfig`` field can appear in it, and an unknown name is an error. A spec file (YAML or
JSON) holds the same, and the command-line options override it::

    grid:                       # lists of values; the trials are their cartesian product
      seed: [0, 1, 2]
      fleet_size: [2, 4]
      policy: [dirichlet, gaussian-softmax]
      initial_gap: [0.25, 0.5]
    fixed:                      # the same in every trial
      total_steps: 30000
      hidden_sizes: [256, 256]
    sample:                     # optional: uniform, loguniform, randint, choice
      lr: {loguniform: [3.0e-5, 3.0e-4]}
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

Ray is an optional extra (``pip install "uav-fleet-rl[ray]"``) imported only inside this module's
functions; nothing else in the project imports it. ``docs/ray.md`` has the cluster route.
"""

from __future__ import annotations

import argparse
import dataclasses
import difflib
import itertools
import json
import os
import shlex
import shutil
import signal
import sys
import tempfile
import time
import typing
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

if __package__ in (None, ""):
    sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import uav_fleet_env
from allocator.aggregate import EVAL_KEYS
from allocator.cli import add_dataclass_arguments
from allocator.train import TrainConfig

SWEEP_FORMAT = "uav-fleet-rl/sweep/1"
"""Layout of a sweep directory; a directory with another format is refused, not guessed at."""
MARKER = "uav_sweep.json"
"""The version marker (format, versions, search space, command) in every sweep directory."""
RAY_EXTRA = 'pip install "uav-fleet-rl[ray]"'
RUN_DIR = "run"
"""The run directory's name inside each checkpoint (``<trial>/checkpoint_NNNNNN/run``)."""
METRIC = "allocator_missions_mean"
"""Tune's metric (mode max): the deterministic allocator's mean missions at an evaluation."""
FAIL_ONCE_ENV = "UAV_SWEEP_FAIL_ONCE"
"""Fault-tolerance drill: ``DIR`` or ``kill:DIR``. Each trial fails once, at the end of the
period after its first checkpoint, before reporting it: it raises, or (``kill:``) its worker
process kills itself with SIGKILL. A marker file per trial in DIR (holding the step of the
checkpoint it must resume from) makes it once."""
CHECKPOINTS_KEPT = 2
"""Checkpoints kept per trial (the newest); each holds a copy of the run directory."""
SAMPLERS = ("uniform", "loguniform", "randint", "choice")
NOT_SWEEPABLE = {"torch_threads": "it sets the CPUs per trial; give it as a fixed value"}
SPEC_KEYS = ("grid", "fixed", "sample", "num_samples", "max_failures")

FIELD_TYPES = typing.get_type_hints(TrainConfig)
FIELD_NAMES = tuple(f.name for f in dataclasses.fields(TrainConfig))


class SweepError(ValueError):
    """A search space, spec file or sweep directory that cannot be used (the message says why)."""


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


# -- the search space -----------------------------------------------------------------------------
def _unknown(name: str) -> SweepError:
    close = difflib.get_close_matches(name, FIELD_NAMES, n=1)
    hint = f"; did you mean {close[0]!r}?" if close else ""
    return SweepError(
        f"unknown parameter {name!r} in the search space{hint} (TrainConfig fields: "
        f"{', '.join(FIELD_NAMES)})"
    )


def coerce(name: str, value: Any) -> Any:
    """``value`` as TrainConfig field ``name`` takes it (tuples as lists, JSON-friendly)."""
    if name not in FIELD_TYPES:
        raise _unknown(name)
    hint = FIELD_TYPES[name]
    args = typing.get_args(hint)
    if type(None) in args:
        if value is None:
            return None
        hint = next(a for a in args if a is not type(None))
    bad = SweepError(f"{name}={value!r}: expected {getattr(hint, '__name__', hint)}")
    if typing.get_origin(hint) is tuple:
        if not isinstance(value, list | tuple) or not all(
            isinstance(v, int) and not isinstance(v, bool) for v in value
        ):
            raise bad
        return [int(v) for v in value]
    if hint is bool:
        if not isinstance(value, bool):
            raise bad
        return value
    if hint is int:
        if isinstance(value, bool) or not isinstance(value, int):
            if isinstance(value, float) and value.is_integer():  # 3e4 in YAML or JSON
                return int(value)
            raise bad
        return value
    if hint is float:
        if isinstance(value, bool) or not isinstance(value, int | float):
            raise bad
        return float(value)
    if hint is str:
        if not isinstance(value, str):
            raise bad
        return value
    raise bad  # pragma: no cover - every TrainConfig field type is handled above


def train_config(values: dict[str, Any]) -> TrainConfig:
    """A validated, resolved TrainConfig from a trial's parameters (names checked)."""
    for name in values:
        if name not in FIELD_TYPES:
            raise _unknown(name)
    kwargs: dict[str, Any] = {k: tuple(v) if isinstance(v, list) else v for k, v in values.items()}
    config = TrainConfig(**kwargs).resolved()
    config.validate()
    return config


@dataclass
class SweepSpec:
    """What a sweep trains: a grid, fixed values and sampled values of ``TrainConfig`` fields."""

    grid: dict[str, list[Any]] = field(default_factory=dict)
    """Field -> values; every combination is a trial."""
    fixed: dict[str, Any] = field(default_factory=dict)
    """Field -> the value in every trial."""
    sample: dict[str, dict[str, list[Any]]] = field(default_factory=dict)
    """Field -> {sampler: arguments}; samplers: uniform/loguniform [low, high], randint
    [low, high), choice [values]."""
    num_samples: int = 1
    """Draws of ``sample`` per grid point (Tune's ``num_samples``)."""
    max_failures: int = 3
    """Retries of a failed trial, each from its last checkpoint (``FailureConfig``)."""

    @classmethod
    def from_dict(cls, doc: Any, source: str = "spec") -> SweepSpec:
        if not isinstance(doc, dict):
            raise SweepError(f"{source}: expected a mapping with keys {SPEC_KEYS}")
        unknown = sorted(set(doc) - set(SPEC_KEYS))
        if unknown:
            raise SweepError(f"{source}: unknown key(s) {unknown}; a spec has {SPEC_KEYS}")
        for key in ("grid", "fixed", "sample"):
            if not isinstance(doc.get(key, {}), dict):
                raise SweepError(f"{source}: {key!r} must be a mapping of TrainConfig fields")
        spec = cls(
            grid={k: v for k, v in doc.get("grid", {}).items()},
            fixed=dict(doc.get("fixed", {})),
            sample=dict(doc.get("sample", {})),
            num_samples=doc.get("num_samples", 1),
            max_failures=doc.get("max_failures", 3),
        )
        spec.normalize()
        return spec

    def normalize(self) -> None:
        """Check every name and value; coerce values to the field types (in place)."""
        for name, values in self.grid.items():
            if name not in FIELD_TYPES:
                raise _unknown(name)
            if name in NOT_SWEEPABLE:
                raise SweepError(f"{name} cannot be swept: {NOT_SWEEPABLE[name]}")
            if not isinstance(values, list) or not values:
                raise SweepError(
                    f"grid {name}: expected a non-empty list of values, got {values!r}"
                )
            coerced = [coerce(name, v) for v in values]
            if len({json.dumps(v) for v in coerced}) != len(coerced):
                raise SweepError(f"grid {name}: repeated values in {values!r}")
            self.grid[name] = coerced
        self.fixed = {name: coerce(name, v) for name, v in self.fixed.items()}
        for name, dist in self.sample.items():
            if name not in FIELD_TYPES:
                raise _unknown(name)
            if name in NOT_SWEEPABLE:
                raise SweepError(f"{name} cannot be swept: {NOT_SWEEPABLE[name]}")
            if not (isinstance(dist, dict) and len(dist) == 1 and next(iter(dist)) in SAMPLERS):
                raise SweepError(
                    f"sample {name}: expected {{sampler: args}} with one of {SAMPLERS}"
                )
            ((kind, spec_args),) = dist.items()
            if not isinstance(spec_args, list) or not spec_args:
                raise SweepError(f"sample {name}: {kind} takes a list of arguments")
            if kind == "choice":
                self.sample[name] = {kind: [coerce(name, v) for v in spec_args]}
            else:
                if len(spec_args) != 2:
                    raise SweepError(f"sample {name}: {kind} takes [low, high]")
                lo, hi = (coerce(name, v) for v in spec_args)
                if isinstance(lo, bool) or not isinstance(lo, int | float) or not lo < hi:
                    raise SweepError(
                        f"sample {name}: {kind} needs numbers low < high, got {spec_args}"
                    )
                if kind == "loguniform" and lo <= 0:
                    raise SweepError(f"sample {name}: loguniform needs low > 0")
                if kind == "randint" and FIELD_TYPES[name] is not int:
                    raise SweepError(f"sample {name}: randint is for integer fields")
                if kind != "randint" and FIELD_TYPES[name] is int:
                    raise SweepError(f"sample {name}: an integer field takes randint or choice")
                self.sample[name] = {kind: [lo, hi]}
        twice = sorted(
            (set(self.grid) & set(self.fixed))
            | (set(self.grid) & set(self.sample))
            | (set(self.fixed) & set(self.sample))
        )
        if twice:
            raise SweepError(f"parameter(s) {twice} given more than once (grid, fixed, sample)")
        for name in ("num_samples", "max_failures"):
            value = getattr(self, name)
            if (
                isinstance(value, bool)
                or not isinstance(value, int)
                or value < (name == "num_samples")
            ):
                raise SweepError(
                    f"{name} must be an integer >= {int(name == 'num_samples')}, got {value!r}"
                )
        if self.sample and self.num_samples == 1:
            pass  # one draw per grid point is a valid (if small) random search
        if not self.sample and self.num_samples != 1:
            raise SweepError(
                "num_samples > 1 repeats identical trials without a `sample` section;"
                " add seeds to the grid instead"
            )

    def grid_points(self) -> Iterator[dict[str, Any]]:
        """Each grid combination with the fixed values (without the sampled ones)."""
        names = list(self.grid)
        for values in itertools.product(*(self.grid[n] for n in names)):
            yield {**self.fixed, **dict(zip(names, values, strict=True))}

    def check_trials(self) -> int:
        """Validate every grid point as a TrainConfig (sampled fields at their low end/first
        choice); returns the number of trials. Catches a bad value before Ray starts."""
        count = 0
        for point in self.grid_points():
            probe = {n: next(iter(d.values()))[0] for n, d in self.sample.items()}
            try:
                train_config({**point, **probe})
            except (TypeError, ValueError) as err:
                raise SweepError(f"invalid trial {point}: {err}") from err
            count += 1
        return count * self.num_samples

    def param_space(self, tune: Any) -> dict[str, Any]:
        """Tune's ``param_space``: grid axes as ``grid_search``, samplers as Tune domains."""
        space: dict[str, Any] = dict(self.fixed)
        for name, values in self.grid.items():
            space[name] = tune.grid_search(values)
        for name, dist in self.sample.items():
            ((kind, args),) = dist.items()
            space[name] = (
                getattr(tune, kind)(args) if kind == "choice" else getattr(tune, kind)(*args)
            )
        return space

    @property
    def cpus_per_trial(self) -> int:
        return int(self.fixed.get("torch_threads", 1))

    def to_dict(self) -> dict[str, Any]:
        return {
            "grid": self.grid,
            "fixed": self.fixed,
            "sample": self.sample,
            "num_samples": self.num_samples,
            "max_failures": self.max_failures,
        }


def load_spec_file(path: str | os.PathLike) -> SweepSpec:
    """A spec from a ``.json``, ``.yaml`` or ``.yml`` file."""
    path = Path(path)
    if not path.is_file():
        raise SweepError(f"spec file not found: {path}")
    text = path.read_text()
    if path.suffix in (".yaml", ".yml"):
        try:
            import yaml
        except ImportError as err:
            raise SweepError(
                f"reading {path} needs PyYAML (part of the ray extra: {RAY_EXTRA}); "
                "or write the spec as JSON"
            ) from err
        try:
            doc = yaml.safe_load(text)
        except yaml.YAMLError as err:
            raise SweepError(f"{path}: not valid YAML: {err}") from err
    elif path.suffix == ".json":
        try:
            doc = json.loads(text)
        except json.JSONDecodeError as err:
            raise SweepError(f"{path}: not valid JSON: {err}") from err
    else:
        raise SweepError(f"{path}: a spec file ends in .yaml, .yml or .json")
    return SweepSpec.from_dict(doc, source=str(path))


# -- the sweep directory --------------------------------------------------------------------------
def _ray_minor(version: str) -> str:
    return ".".join(version.split(".")[:2])


def prepare_directory(
    out: Path, spec: SweepSpec | None, ray_version: str, command: str
) -> SweepSpec:
    """Create ``out`` with its marker, or check an existing one; returns the spec to run.

    An existing sweep continues only with the same format, the same Ray minor version (Tune's
    saved state does not carry across) and the same search space (``spec=None`` takes the saved
    one).
    """
    marker = out / MARKER
    if marker.is_file():
        try:
            meta = json.loads(marker.read_text())
        except json.JSONDecodeError as err:
            raise SweepError(f"{marker} is corrupt ({err}); start a new sweep elsewhere") from err
        found = meta.get("format")
        if found != SWEEP_FORMAT:
            raise SweepError(
                f"{out} is a sweep directory of format {found!r} (uav-fleet-rl "
                f"{meta.get('version', '?')}); this version reads {SWEEP_FORMAT!r}. Continue it "
                "with the version that wrote it, or start a new sweep with another --out"
            )
        saved_ray = str(meta.get("ray_version", "?"))
        if _ray_minor(saved_ray) != _ray_minor(ray_version):
            raise SweepError(
                f"{out} was written by Ray {saved_ray}, this is Ray {ray_version}: Tune's saved "
                f"state does not carry across Ray versions. Install ray=={saved_ray} to continue "
                "it, or start a new sweep with another --out"
            )
        saved = SweepSpec.from_dict(meta["spec"], source=str(marker))
        if spec is not None and spec.to_dict() != saved.to_dict():
            changed = sorted(k for k, v in spec.to_dict().items() if saved.to_dict()[k] != v)
            raise SweepError(
                f"{out} holds a sweep with a different search space ({', '.join(changed)} "
                f"differ): run `python -m allocator.sweep --out {out}` to continue it as it was, "
                "or choose another --out for the new one"
            )
        return saved
    if out.exists() and any(out.iterdir()):
        raise SweepError(
            f"{out} exists and is not a sweep directory (no {MARKER}); choose another --out"
        )
    if spec is None:
        raise SweepError(
            f"{out} holds no sweep to continue; give a search space "
            "(--spec, --seeds, --fleet-sizes, --policies, --grid)"
        )
    out.mkdir(parents=True, exist_ok=True)
    meta = {
        "format": SWEEP_FORMAT,
        "version": uav_fleet_env.__version__,
        "ray_version": ray_version,
        "spec": spec.to_dict(),
        "command": command,
        "created": time.strftime("%Y-%m-%dT%H:%M:%S%z"),
    }
    tmp = marker.with_name(marker.name + ".tmp")
    tmp.write_text(json.dumps(meta, indent=2) + "\n")
    os.replace(tmp, marker)
    return spec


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
                trainer.run.plot_training_curve()
            on_period(last_eval(trainer.run.path))
    finally:
        cfg.total_steps = total


def _copy_run(src: Path, dst: Path) -> None:
    shutil.copytree(src, dst, ignore=shutil.ignore_patterns(".lock", "*.tmp"))


def train_trial(config: dict[str, Any], fail_once_dir: str | None = None) -> None:
    """Tune function trainable: one training run, reported and checkpointed every evaluation."""
    from ray import tune

    from allocator.checkpoint import RunDirectory, load_training_state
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
        load_training_state(trainer)  # refuses a checkpoint of another config

    total = cfg.total_steps  # train_in_periods moves cfg.total_steps to each period's end

    # The step of the newest checkpoint Tune has of this trial (None: none yet).
    last_checkpoint = [trainer.progress.step if checkpoint is not None else None]

    def report(evaluation: dict[str, float]) -> None:
        prog = trainer.progress
        if fail_once_dir and last_checkpoint[0] is not None:
            _fail_once(fail_once_dir, trial_id, last_checkpoint[0])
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


def _fail_once(spec: str, trial_id: str, checkpoint_step: int) -> None:
    """The ``UAV_SWEEP_FAIL_ONCE`` drill: fail unless this trial has failed before."""
    kill = spec.startswith("kill:")
    marker = Path(spec.removeprefix("kill:")) / f"{trial_id}.failed"
    if marker.exists():
        return
    marker.parent.mkdir(parents=True, exist_ok=True)
    marker.write_text(f"{checkpoint_step}\n")
    if kill:
        os.kill(os.getpid(), signal.SIGKILL)
    raise RuntimeError(
        f"{FAIL_ONCE_ENV}: injected failure of trial {trial_id}, to resume from the checkpoint "
        f"of step {checkpoint_step}"
    )


def trial_dirname(trial: Any) -> str:
    """``n<N>-<policy>-s<seed>-<trial id>``: readable, unique."""
    c = trial.config
    defaults = TrainConfig()
    n, policy = c.get("fleet_size", defaults.fleet_size), c.get("policy", defaults.policy)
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
) -> SweepOutcome:
    """Run (or continue) the sweep in ``out``; ``spec=None`` continues the saved one.

    Local by default (a new ``ray.init(address="local")``, all cores unless ``num_cpus``);
    ``address`` (or ``RAY_ADDRESS``) connects to a running cluster instead. A Ray instance
    that is already initialised (e.g. by a test or a notebook) is used as it is.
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

    fail_once = os.environ.get(FAIL_ONCE_ENV)
    trainable = tune.with_resources(
        tune.with_parameters(this.train_trial, fail_once_dir=fail_once),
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


def _parse_grid(text: str) -> tuple[str, list[Any]]:
    """``FIELD=V1,V2`` or ``FIELD=[JSON list]`` (e.g. ``hidden_sizes=[[64,64],[256,256]]``)."""
    name, sep, values = text.partition("=")
    name = name.strip().replace("-", "_")
    if not sep or not values:
        raise SweepError(f"--grid {text!r}: expected FIELD=V1,V2,... or FIELD=[JSON list]")
    if values.lstrip().startswith("["):
        try:
            parsed = json.loads(values)
        except json.JSONDecodeError as err:
            raise SweepError(f"--grid {text!r}: not a JSON list: {err}") from err
    else:
        parsed = []
        for item in values.split(","):
            try:
                parsed.append(json.loads(item))
            except json.JSONDecodeError:
                parsed.append(item.strip())
    return name, parsed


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
    parser.add_argument("--fleet-sizes", type=int, nargs="+", help="grid axis: fleet_size")
    parser.add_argument("--policies", nargs="+", help="grid axis: policy")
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
    fixed = parser.add_argument_group("fixed TrainConfig values (the same in every trial)")
    add_dataclass_arguments(fixed, TrainConfig)  # type: ignore[arg-type]
    return parser


def spec_from_args(args: argparse.Namespace) -> SweepSpec | None:
    """The spec file (if any) overridden by the command line; None when nothing was given."""
    given_fixed = {n: getattr(args, n) for n in FIELD_NAMES if hasattr(args, n)}
    axes: dict[str, list[Any]] = {}
    for flag, name in (("seeds", "seed"), ("fleet_sizes", "fleet_size"), ("policies", "policy")):
        if getattr(args, flag):
            axes[name] = list(getattr(args, flag))
    for text in args.grid:
        name, values = _parse_grid(text)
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
    args = parser.parse_args(argv)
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
