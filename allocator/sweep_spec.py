"""The sweep's search-space language (needs no Ray): which ``TrainConfig`` runs a sweep trains.

A spec has a ``grid`` (field -> list of values; every combination is a trial), ``fixed`` values
(the same in every trial), optionally ``sample``-d values (field -> ``{sampler: arguments}``, with
``num_samples`` draws per grid point) and ``max_failures`` (retries of a failed trial). Any
``TrainConfig`` setting can appear, by its dotted name as on ``train.py``'s command line
(``seed``, ``sac.lr``, ``sac.entropy.initial_gap``, ``features.action``; ``allocator.cli``); an
unknown name is an error that suggests the closest one, and every value is checked and coerced
to its setting's type (the same ``allocator.cli.coerce`` as the command line) before Ray starts. The
same spec comes from a YAML or JSON file (:func:`load_spec_file`), from ``--grid FIELD=VALUES``
options (:func:`parse_grid`) or from a dict (:meth:`SweepSpec.from_dict`); ``allocator.sweep``
runs it on Ray Tune (its docstring has an example file).

>>> spec = SweepSpec.from_dict({"grid": {"seed": [0, 1], "n_uavs": [2, 4]},
...                             "fixed": {"total_steps": 3e4}})
>>> spec.check_trials(), next(spec.grid_points())
(4, {'total_steps': 30000, 'seed': 0, 'n_uavs': 2})
"""

from __future__ import annotations

import itertools
import json
import os
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from allocator.cli import coerce as cli_coerce
from allocator.cli import from_flat, settings, unknown_setting
from allocator.train import TrainConfig

RAY_EXTRA = 'pip install -e ".[ray]"'
"""The optional extra that brings Ray Tune (and PyYAML, for YAML spec files)."""
SAMPLERS = ("uniform", "loguniform", "randint", "choice")
NOT_SWEEPABLE = {"torch_threads": "it sets the CPUs per trial; give it as a fixed value"}
SPEC_KEYS = ("grid", "fixed", "sample", "num_samples", "max_failures")

SETTINGS = settings(TrainConfig)
"""Every setting a spec may name, by dotted name (``seed``, ``sac.lr``, ``features.action``)."""
FIELD_NAMES = tuple(SETTINGS)


class SweepError(ValueError):
    """A search space, spec file or sweep directory that cannot be used (the message says why)."""


def _unknown(name: str) -> SweepError:
    return SweepError(f"search space: {unknown_setting(name, SETTINGS)}")


def coerce(name: str, value: Any) -> Any:
    """``value`` as setting ``name`` takes it (``allocator.cli.coerce``; tuples as lists, which
    JSON and Tune keep)."""
    if name not in SETTINGS:
        raise _unknown(name)
    try:
        value = cli_coerce(SETTINGS[name], value)
    except ValueError as err:
        raise SweepError(str(err)) from None
    return list(value) if isinstance(value, tuple) else value


def is_int(name: str) -> bool:
    return SETTINGS[name].hint is int


def train_config(values: dict[str, Any]) -> TrainConfig:
    """A validated, resolved TrainConfig from a trial's parameters (names checked)."""
    for name in values:
        if name not in SETTINGS:
            raise _unknown(name)
    config = from_flat(TrainConfig, values).resolved()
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
            if name not in SETTINGS:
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
            if name not in SETTINGS:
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
                if kind == "randint" and not is_int(name):
                    raise SweepError(f"sample {name}: randint is for integer fields")
                if kind != "randint" and is_int(name):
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


def parse_grid(text: str) -> tuple[str, list[Any]]:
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
