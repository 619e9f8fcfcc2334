"""Demand that varies and is forecast: the mission distances of the ``prescriptive`` scenario.

Missions come in two regimes that alternate, *lulls* and *surges*. A regime's length is
memoryless (geometric: each mission is its regime's last with probability ``1 / mean``), and
every mission's distance is uniform over its regime's range. The first regime is a lull with
the stationary probability ``mean_lull / (mean_lull + mean_surge)``. The fleet sees the
upcoming mission's distance (as in every scenario) and a *forecast* of the ``forecast``
missions after it: exact, or with ``forecast_noise`` > 0 each entry multiplied by
``max(0, 1 + forecast_noise * z)``, ``z`` standard normal, drawn anew at every mission for
every entry (a forecast that is revised, not one error carried along).

Why this is where learning can matter: a UAV flies at most ``fleet_range / n_uavs`` per
mission, so a surge (distances near ``fleet_range``) needs every UAV up, while in a lull a UAV
in the hangar costs nothing. A maintenance visit is cheap when it falls in a lull and dear in a
surge, and only a policy that reads the forecast can choose.

**Random stream.** An episode's demand (regime lengths, distances, the forecast's noise) comes
from a stream of its own, the fifth child of the episode's seed, drawn whole at the episode's
start: it never depends on the actions (common random numbers), and it leaves the fleet, the
missions' cruise fractions, the wear noise and the new parts of the episode as every other
scenario draws them.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from .params import Range, _check_range, _normalise, check_int

MAX_FORECAST = 10_000
"""Upper bound of ``forecast`` (missions): the observation carries one entry per mission."""


@dataclass(frozen=True)
class DemandParams:
    """The demand process (module docstring); the defaults are the ``prescriptive`` scenario's."""

    lull_distance: Range = (30.0, 70.0)
    """Distance range of a lull's missions, ``0 <= low <= high``."""
    surge_distance: Range = (190.0, 200.0)
    """Distance range of a surge's missions; its low end above the lull's high end (the regimes
    are told apart by the distance)."""
    mean_lull: float = 37.5
    """Mean length of a lull, missions (>= 1)."""
    mean_surge: float = 20.0
    """Mean length of a surge, missions (>= 1)."""
    forecast: int = 30
    """Missions after the upcoming one the fleet sees (0: none), at most ``max_cycles``."""
    forecast_noise: float = 0.0
    """Relative standard deviation of each forecast entry (>= 0; 0: exact)."""
    fleet_range: float = 200.0
    """A UAV flies at most ``fleet_range / n_uavs`` per mission (> 0): every UAV up just covers
    the longest surge mission."""

    def __post_init__(self) -> None:
        _normalise(
            self,
            ("mean_lull", "mean_surge", "forecast_noise", "fleet_range"),
            ("lull_distance", "surge_distance"),
        )
        for name in ("lull_distance", "surge_distance"):
            _check_range(name, getattr(self, name), 0.0, math.inf)
        if self.surge_distance[0] <= self.lull_distance[1]:
            raise ValueError(
                f"surge_distance={self.surge_distance} must lie above lull_distance="
                f"{self.lull_distance} (its low end above the lull's high end): a surge is the "
                "regime of long missions"
            )
        for name in ("mean_lull", "mean_surge"):
            if getattr(self, name) < 1:
                raise ValueError(f"{name}={getattr(self, name)} must be >= 1 (missions)")
        object.__setattr__(self, "forecast", check_int("forecast", self.forecast, minimum=0))
        if self.forecast > MAX_FORECAST:
            raise ValueError(f"forecast={self.forecast} exceeds MAX_FORECAST={MAX_FORECAST}")
        if self.forecast_noise < 0:
            raise ValueError(f"forecast_noise={self.forecast_noise} must be >= 0 (0: exact)")
        if not self.fleet_range > 0:
            raise ValueError(f"fleet_range={self.fleet_range} must be > 0")

    @property
    def mean_distance(self) -> float:
        """The long-run mean mission distance."""
        lull, surge = (0.5 * (lo + hi) for lo, hi in (self.lull_distance, self.surge_distance))
        return (self.mean_lull * lull + self.mean_surge * surge) / (
            self.mean_lull + self.mean_surge
        )

    @property
    def surge_threshold(self) -> float:
        """A distance between the regimes' ranges: missions above it are a surge's."""
        return 0.5 * (self.lull_distance[1] + self.surge_distance[0])

    @property
    def max_distance(self) -> float:
        """The longest mission distance (the surges' upper end)."""
        return self.surge_distance[1]

    def episode_bytes(self, max_cycles: int) -> int:
        """Memory one episode's demand takes (its distances and the forecast noise), bytes."""
        length = int(max_cycles) + self.forecast + 1
        noisy = self.forecast_noise > 0 and self.forecast > 0
        return 8 * length + (4 * length * self.forecast if noisy else 0)


def coerce_demand(value: Any) -> DemandParams | None:
    """``value`` as a :class:`DemandParams`: an instance, a dict of fields, or None (no demand
    process: the missions' distances are the mission generator's)."""
    if value is None or isinstance(value, DemandParams):
        return value
    if isinstance(value, dict):
        known = set(DemandParams.__dataclass_fields__)
        unknown = sorted(set(value) - known, key=repr)
        if unknown:
            raise TypeError(f"demand: unknown field(s) {unknown}; valid fields: {sorted(known)}")
        return DemandParams(**value)
    raise TypeError(f"demand must be a DemandParams, a dict or None, got {type(value).__name__}")


def _geometric(v: np.ndarray, mean: float, cap: int) -> np.ndarray:
    """Geometric lengths on ``{1, 2, ...}`` with mean ``mean`` from uniforms ``v`` in [0, 1), by
    inversion (one uniform each: ``P(X > k) = (1 - 1/mean)**k``), capped at ``cap`` (a regime
    longer than the episode is cut anyway; the cap keeps the lengths' sum, and the memory of
    :func:`draw_demand`, bounded whatever ``mean``)."""
    # (mean 1: log1p(-1) = -inf, every length 1; a mean near float64's largest: lengths beyond
    # it, inf, cut to the cap; -v > -1: finite logs, -0.0 or 0 where v is 0, lengths 1)
    with np.errstate(divide="ignore", over="ignore"):
        x = np.ceil(np.log1p(-v) / np.log1p(-1.0 / mean))
    return np.clip(x, 1, cap).astype(np.int64)


def draw_demand(
    rng: np.random.Generator, params: DemandParams, n_missions: int
) -> tuple[np.ndarray, np.ndarray | None]:
    """One episode's demand: ``(distances (n_missions,), forecast noise (n_missions,
    forecast) float32 or None)``, with a fixed number of draws from ``rng`` whatever the
    regimes' lengths (so the draws after them do not depend on them): ``1 + 3 n`` uniforms (the
    first regime, n lengths of each regime by inversion, the n distances' positions in their
    ranges), then the noise. (``rng.geometric`` would not do: numpy draws its values by two
    methods, by the mean, with different numbers of draws.)"""
    n = int(n_missions)
    start_lull = rng.random() < params.mean_lull / (params.mean_lull + params.mean_surge)
    # n lengths of each regime always cover n missions (every length is >= 1)
    lull_len = _geometric(rng.random(n), params.mean_lull, n)
    surge_len = _geometric(rng.random(n), params.mean_surge, n)
    u = rng.random(n)
    first, second = (lull_len, surge_len) if start_lull else (surge_len, lull_len)
    lengths = np.empty(2 * n, dtype=np.int64)
    lengths[0::2], lengths[1::2] = first, second
    # mission t is in the regime whose end is the first beyond t (O(n), whatever the lengths)
    ends = np.cumsum(lengths)
    lull = (np.searchsorted(ends, np.arange(n), side="right") % 2 == 0) == start_lull
    lo = np.where(lull, params.lull_distance[0], params.surge_distance[0])
    hi = np.where(lull, params.lull_distance[1], params.surge_distance[1])
    distance = lo + (hi - lo) * u
    noise = None
    if params.forecast_noise > 0 and params.forecast > 0:
        noise = rng.standard_normal((n, params.forecast), dtype=np.float32)
    return distance, noise
