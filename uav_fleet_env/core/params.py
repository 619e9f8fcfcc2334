"""Parameters of the UAV degradation model and the mission generator.

All distances are in *distance units* (1 unit = 1 minute of flight at the paper's unit speed);
health is dimensionless (1 = new, < 0 = failed). Every field is validated on construction so a
typo'd or inverted range fails loudly instead of silently running a different model: a number
must be a real number (a bool, a string or None is a ``TypeError`` naming the field), a range a
``(low, high)`` tuple, list or array of two. Where the model stops making sense the bounds are
``MAX_DISTANCE``, ``MIN_WEAR_RATE`` and ``MAX_WEAR_RATE``.
"""

from __future__ import annotations

import math
import numbers
from dataclasses import dataclass, fields
from typing import Any

import numpy as np

Range = tuple[float, float]

INITIAL_HEALTH_SCHEMES = ("normalised", "sparse", "uniform")
SEGMENT_ORDERS = ("hover_first", "interleaved")

MAX_DISTANCE = 1e6
"""Upper bound of ``MissionParams.max_distance``, distance units (about two years of flight).

The default is 200, and a whole fleet of 4-12 UAVs flies some 1e4 units in its life, so a single
mission 5000 times the default is no mission the model describes: a larger value is a unit or
typo error. (Up to the bound the wear integration is exact and finite; see ``dynamics``.)"""

MAX_WEAR_RATE = 1.0
"""Upper bound of a new component's highest wear per distance unit, ``wear_scale *
initial_factor * (upper end of its wear range)``: at 1 a component can lose its whole health in
one distance unit (one minute), and beyond it no mission survives; the floats of the closed-form
wear integral stay finite below it."""

MIN_WEAR_RATE = 1e-12
"""Lower bound of a new component's mean wear per distance unit, ``wear_scale * initial_factor *
(mean of its wear range)``: below it a component outlasts 1e12 distance units (millions of
years) and never fails; the bound keeps the acceleration factors of surviving components, which
grow until their wear catches up, and the integral of a capped regime finite."""


def _is_real(value: Any) -> bool:
    # numbers.Real covers int, float, Fraction and numpy's numbers; a bool is an int to Python.
    return isinstance(value, numbers.Real) and not isinstance(value, bool | np.bool_)


def shown(value: Any) -> str:
    """``repr(value)`` for an error message, at most 80 characters; an int too long to print
    (Python refuses more than 4300 digits) is shown by its magnitude, ``2**k`` (``-2**k``)."""
    if isinstance(value, numbers.Integral) and not isinstance(value, bool | np.bool_):
        n = int(value)
        if n.bit_length() >= 1000:
            return f"{'-' if n < 0 else ''}2**{n.bit_length() - 1}"
    try:
        text = repr(value)
    except ValueError:  # a Fraction of such ints
        return f"a {type(value).__name__} too long to print"
    return text if len(text) <= 80 else text[:77] + "..."


def check_real(name: str, value: Any) -> float:
    """``value`` as a float if it is a finite real number, else a ``TypeError``/``ValueError``
    naming ``name`` (a bool, a string or None is not a number here)."""
    if not _is_real(value):
        raise TypeError(
            f"{name} must be a real number, got {shown(value)} ({type(value).__name__})"
        )
    try:
        v = float(value)
    except OverflowError:  # a Python int beyond float64
        raise ValueError(f"{name}={shown(value)} is beyond the float64 range") from None
    if not math.isfinite(v):
        raise ValueError(f"{name}={value!r} must be finite")
    return v


def check_int(name: str, value: Any, minimum: int = 1) -> int:
    """``value`` as an int if it is an integer >= ``minimum`` (an integral float such as 4.0
    counts; a bool, a string or None does not), else a ``TypeError``/``ValueError`` naming
    ``name``."""
    if not _is_real(value):
        raise TypeError(f"{name} must be an integer, got {shown(value)} ({type(value).__name__})")
    if not isinstance(value, numbers.Integral):
        try:
            v = float(value)
        except OverflowError:  # a Fraction beyond float64
            raise ValueError(f"{name}={shown(value)} is beyond the float64 range") from None
        if not (math.isfinite(v) and v.is_integer()):
            raise ValueError(f"{name}={shown(value)} must be an integer >= {minimum}")
    n = int(value)
    if n < minimum:
        raise ValueError(f"{name}={shown(value)} must be an integer >= {minimum}")
    return n


def check_choice(name: str, value: Any, choices: tuple[str, ...]) -> str:
    if not isinstance(value, str):
        raise TypeError(
            f"{name} must be one of {choices}, got {shown(value)} ({type(value).__name__})"
        )
    if value not in choices:
        raise ValueError(f"{name}={value!r} is unknown; choose one of {choices}")
    return value


def _check_range(name: str, value: Range, lo: float, hi: float, *, strict_lo: bool = False) -> None:
    a, b = value  # a pair of finite floats by now (see _normalise)
    if a > b:
        raise ValueError(f"{name} is inverted: low {a} > high {b}")
    if a < lo or (strict_lo and a == lo) or b > hi:
        bound = f"({lo}, {hi}]" if strict_lo else f"[{lo}, {hi}]"
        raise ValueError(f"{name} = {value!r} lies outside {bound}")


def _normalise(params: Any, numbers_: tuple[str, ...], ranges: tuple[str, ...]) -> None:
    """Store numbers as floats and ranges as tuples of floats (the dataclasses are frozen), so a
    Fraction, a numpy scalar or a list computes and compares like the plain float it means."""
    for name in numbers_:
        object.__setattr__(params, name, check_real(name, getattr(params, name)))
    for name in ranges:
        value = getattr(params, name)
        if not isinstance(value, tuple | list | np.ndarray) or np.ndim(value) == 0:
            raise TypeError(
                f"{name} must be a (low, high) pair of numbers, got {value!r} "
                f"({type(value).__name__})"
            )
        if len(value) != 2:
            raise ValueError(f"{name} must be a (low, high) pair, got {value!r}")
        pair = tuple(check_real(f"{name}[{k}]", v) for k, v in enumerate(value))
        object.__setattr__(params, name, pair)


def _uniform_moments(r: Range) -> tuple[float, float]:
    """Mean and variance of U(r[0], r[1])."""
    return (r[0] + r[1]) / 2.0, (r[1] - r[0]) ** 2 / 12.0


@dataclass(frozen=True)
class DegradationParams:
    """Hidden degradation dynamics of one component (drawn per UAV, per component, per episode).

    A component wears ``f(x) * u * wear_scale`` health per distance unit, where ``u`` is fresh
    noise each unit (bearings ``U(bearing_wear_range)``, coils ``U(coil_wear_range)``) and the
    acceleration factor grows continuously with distance flown: ``f(x) = f0 * g**x`` with
    ``g = pre_onset_growth`` while health is above the component's onset threshold and
    ``g = severity`` once it is at or below it. Coils start slower and fail harder.
    """

    initial_health_scheme: str = "normalised"
    """``normalised``: U(initial_health_range), rescaled so each UAV's mean is
    ``initial_health_mean`` (the paper), then capped at 1; ``sparse``: ``1 - sparse_depth *
    Dirichlet(sparse_concentration)`` (later public code: one or two weak components);
    ``uniform``: plain U(initial_health_range)."""
    initial_health_range: Range = (0.8, 1.0)
    initial_health_mean: float = 0.9
    sparse_depth: float = 0.2
    sparse_concentration: float = 0.1
    onset_threshold_range: Range = (0.45, 0.60)
    """Health level (not a time) at which accelerated degradation begins."""
    bearing_severity_range: Range = (1.004, 1.008)
    """Post-onset growth of the acceleration factor per distance unit, bearings."""
    coil_severity_range: Range = (1.008, 1.012)
    """Post-onset growth of the acceleration factor per distance unit, coils."""
    bearing_wear_range: Range = (1.0, 5.0)
    """Per-unit wear noise ``u`` of bearings, multiplied by ``wear_scale``."""
    coil_wear_range: Range = (1.0, 4.0)
    """Per-unit wear noise ``u`` of coils, multiplied by ``wear_scale``."""
    wear_scale: float = 2e-4
    """Health lost per distance unit per unit of ``u`` at factor 1."""
    pre_onset_growth: float = 1.001
    """Growth of the acceleration factor per distance unit before onset."""
    initial_factor: float = 1.0

    def __post_init__(self) -> None:
        check_choice("initial_health_scheme", self.initial_health_scheme, INITIAL_HEALTH_SCHEMES)
        _normalise(
            self,
            ("initial_health_mean", "sparse_depth", "sparse_concentration", "wear_scale",
             "pre_onset_growth", "initial_factor"),
            ("initial_health_range", "onset_threshold_range", "bearing_severity_range",
             "coil_severity_range", "bearing_wear_range", "coil_wear_range"),
        )  # fmt: skip
        _check_range("initial_health_range", self.initial_health_range, 0.0, 1.0, strict_lo=True)
        lo, hi = self.initial_health_range
        if not lo <= self.initial_health_mean <= hi:
            raise ValueError(
                f"initial_health_mean={self.initial_health_mean} lies outside "
                f"initial_health_range={self.initial_health_range}"
            )
        if not 0.0 < self.sparse_depth < 1.0:
            raise ValueError(f"sparse_depth={self.sparse_depth} must lie in (0, 1)")
        if not self.sparse_concentration > 0.0:
            raise ValueError(f"sparse_concentration={self.sparse_concentration} must be > 0")
        _check_range("onset_threshold_range", self.onset_threshold_range, 0.0, 1.0, strict_lo=True)
        _check_range("bearing_severity_range", self.bearing_severity_range, 1.0, 2.0)
        _check_range("coil_severity_range", self.coil_severity_range, 1.0, 2.0)
        _check_range("bearing_wear_range", self.bearing_wear_range, 0.0, math.inf)
        _check_range("coil_wear_range", self.coil_wear_range, 0.0, math.inf)
        if self.bearing_wear_range[1] <= 0 or self.coil_wear_range[1] <= 0:
            raise ValueError("bearing_wear_range and coil_wear_range need a positive upper end")
        if not (self.wear_scale > 0 and math.isfinite(self.wear_scale)):
            raise ValueError(f"wear_scale={self.wear_scale} must be a positive finite number")
        if not 1.0 <= self.pre_onset_growth < 2.0:
            raise ValueError(f"pre_onset_growth={self.pre_onset_growth} must lie in [1, 2)")
        if not self.initial_factor > 0:
            raise ValueError(f"initial_factor={self.initial_factor} must be > 0")
        base = self.wear_scale * self.initial_factor
        top = base * max(self.bearing_wear_range[1], self.coil_wear_range[1])
        if not top <= MAX_WEAR_RATE:
            raise ValueError(
                f"wear_scale * initial_factor * (upper end of bearing_wear_range / "
                f"coil_wear_range) = {top:.3g} exceeds MAX_WEAR_RATE={MAX_WEAR_RATE}: a new "
                "component would lose more than its whole health in one distance unit"
            )
        slow = base * min(self.bearing_wear_moments[0], self.coil_wear_moments[0])
        if not slow >= MIN_WEAR_RATE:
            raise ValueError(
                f"wear_scale * initial_factor * (mean of bearing_wear_range / coil_wear_range) = "
                f"{slow:.3g} is below MIN_WEAR_RATE={MIN_WEAR_RATE}: a component would take more "
                f"than {1 / MIN_WEAR_RATE:.0e} distance units to wear out"
            )

    @property
    def bearing_wear_moments(self) -> tuple[float, float]:
        """Mean and variance of the per-unit wear noise ``u`` of a bearing."""
        return _uniform_moments(self.bearing_wear_range)

    @property
    def coil_wear_moments(self) -> tuple[float, float]:
        """Mean and variance of the per-unit wear noise ``u`` of a coil."""
        return _uniform_moments(self.coil_wear_range)


@dataclass(frozen=True)
class MissionParams:
    """Missions: total distance ``D ~ U(min_distance, max_distance)`` and cruise fraction
    ``p ~ U(cruise_fraction_range)``; the fleet hovers ``D (1 - p)`` and cruises ``D p``."""

    max_distance: float = 200.0
    """In ``(0, MAX_DISTANCE]`` (1e6 distance units)."""
    min_distance: float = 0.0
    cruise_fraction_range: Range = (0.3, 0.7)
    segment_order: str = "hover_first"
    """Timeline of a mission, which only decides which component is reported as failing first
    when several cross 0 in the same mission (health at the mission's end does not depend on it):
    ``hover_first`` (take-off/search hover, then cruise), or ``interleaved`` (both at once)."""

    def __post_init__(self) -> None:
        _normalise(self, ("max_distance", "min_distance"), ("cruise_fraction_range",))
        for name in ("max_distance", "min_distance"):
            v = getattr(self, name)
            if v < 0:
                raise ValueError(f"{name}={v} must be a non-negative finite distance")
        if self.max_distance <= 0:
            raise ValueError(f"max_distance={self.max_distance} must be > 0")
        if self.max_distance > MAX_DISTANCE:
            raise ValueError(
                f"max_distance={self.max_distance} exceeds MAX_DISTANCE={MAX_DISTANCE:.0e} "
                "distance units (1 unit = 1 minute of flight): no single mission is that long"
            )
        if self.min_distance > self.max_distance:
            raise ValueError(
                f"distance range is inverted: min_distance={self.min_distance} > "
                f"max_distance={self.max_distance}"
            )
        _check_range("cruise_fraction_range", self.cruise_fraction_range, 0.0, 1.0)
        check_choice("segment_order", self.segment_order, SEGMENT_ORDERS)


@dataclass(frozen=True)
class ComponentLayout:
    """Which component index is what: hover bearings, hover coils, pusher bearing, pusher coil."""

    n_hover_motors: int = 4

    def __post_init__(self) -> None:
        object.__setattr__(self, "n_hover_motors", check_int("n_hover_motors", self.n_hover_motors))

    @property
    def n_components(self) -> int:
        return 2 * self.n_hover_motors + 2

    @property
    def names(self) -> tuple[str, ...]:
        h = self.n_hover_motors
        return (
            tuple(f"hover_bearing_{i + 1}" for i in range(h))
            + tuple(f"hover_coil_{i + 1}" for i in range(h))
            + ("pusher_bearing", "pusher_coil")
        )

    @property
    def is_hover(self) -> np.ndarray:
        """Boolean mask (n_components,): worn by hover distance (else by cruise distance)."""
        mask = np.zeros(self.n_components, dtype=bool)
        mask[: 2 * self.n_hover_motors] = True
        return mask

    @property
    def is_bearing(self) -> np.ndarray:
        """Boolean mask (n_components,): a bearing (else a coil)."""
        mask = np.zeros(self.n_components, dtype=bool)
        mask[: self.n_hover_motors] = True
        mask[2 * self.n_hover_motors] = True
        return mask


def coerce(cls: type, value: Any, name: str) -> Any:
    """Accept an instance, a dict of fields, or None (defaults); reject unknown field names."""
    if value is None:
        return cls()
    if isinstance(value, cls):
        return value
    if isinstance(value, dict):
        known = {f.name for f in fields(cls)}
        unknown = sorted(set(value) - known, key=repr)  # keys need not be strings
        if unknown:
            raise TypeError(f"{name}: unknown field(s) {unknown}; valid fields: {sorted(known)}")
        return cls(**value)
    raise TypeError(f"{name} must be a {cls.__name__}, a dict or None, got {type(value).__name__}")
