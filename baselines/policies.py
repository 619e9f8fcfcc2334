"""Allocation policies: one interface for the baselines, the privileged oracle and trained agents.

A policy sees a batch of ``B`` fleets of ``N`` UAVs with ``C`` components each and returns one
allocation per fleet, ``(B, N)`` on the simplex (non-negative, each row summing to 1): UAV ``i``
of fleet ``b`` flies ``a[b, i]`` of the upcoming mission's hover and cruise distance.

============================  ==========  ===============================================
Name                          Privileged  Share of UAV ``i``
============================  ==========  ===============================================
``equal``                     no          ``1 / N``
``proportional``              no          ``∝ min_c health[i, c]`` (the paper's text)
``softmax_min``               no          ``softmax(min_c health[i, c])`` (the paper's code)
``wear_aware``                no          ``∝`` estimated remaining distance, from the wear
                                          observed so far this episode (+ a lookahead)
``wear_aware_tuned``          no          ``wear_aware`` with more lookahead, sharpened
                                          (``∝ share**1.2``); tuned on held-out episodes
``oracle``                    **yes**     expected remaining distance from the hidden state,
                                          with a one-step lookahead (a *ceiling*)
``oracle_proportional``       **yes**     ``∝`` expected remaining distance (no lookahead)
============================  ==========  ===============================================

The oracles read the hidden per-episode parameters (onset thresholds, severities, acceleration
factors) that no deployable policy can observe: they bound what any allocator could achieve,
they are not baselines to beat. ``wear_aware`` uses only what the observation shows (healths
after each mission, the missions, its own allocations) plus the published model's population
parameters (:class:`~uav_fleet_env.core.DegradationParams`: ranges and means, never the
per-episode draws).

A trained allocator plugs in through :class:`StatePolicy`, which builds the centralized state
(:func:`uav_fleet_env.observation.fleet_state`) and calls a function ``(B, obs_dim) -> (B, N)``.

>>> import numpy as np
>>> from baselines.policies import make_policy
>>> from uav_fleet_env.observation import fleet_observation
>>> from uav_fleet_env.core import FleetSimulator, episode_seeds
>>> sim = FleetSimulator(3)
>>> sim.reset(episode_seeds(0, 2))
>>> policy = make_policy("proportional")
>>> policy.reset(batch=2, n_uavs=3)
>>> a = policy.act(fleet_observation(sim))
>>> a.shape, np.allclose(a.sum(axis=1), 1.0)
((2, 3), True)
"""

from __future__ import annotations

import difflib
from abc import ABC, abstractmethod
from collections.abc import Callable, Iterable
from dataclasses import dataclass
from functools import partial
from typing import Any

import numpy as np

from uav_fleet_env.allocation import weights_to_allocation
from uav_fleet_env.core import (
    ComponentLayout,
    inverse_growth_integral,
)
from uav_fleet_env.observation import FleetObservation

# ------------------------------------------------------------------------------------------------
# The interface
# ------------------------------------------------------------------------------------------------


class Policy(ABC):
    """An allocation policy acting on a batch of fleets.

    The harness calls ``reset(batch, n_uavs)`` once before a batch of episodes, then ``act``
    before every mission; ``act`` must return ``(B, N)`` rows on the simplex. Policies that
    remember the episode (``wear_aware``) keep that memory per row, between the two calls.
    Set ``privileged = True`` only for ceilings that read the simulator's hidden state.
    """

    name: str = "policy"
    privileged: bool = False

    def reset(self, batch: int, n_uavs: int) -> None:  # noqa: B027 - optional hook
        """Forget everything about previous episodes (``batch`` fleets of ``n_uavs``)."""

    @abstractmethod
    def act(self, obs: FleetObservation) -> np.ndarray:
        """(B, N) allocation on the simplex for the upcoming mission of every fleet."""

    def __repr__(self) -> str:
        return f"{type(self).__name__}(name={self.name!r})"


StateFunction = Callable[[np.ndarray], Any]


class StatePolicy(Policy):
    """Adapter for a trained allocator: ``fn(state (B, N*C + 2) float32) -> (B, N)``.

    ``state`` is the centralized observation of the env (``fleet_state``: healths UAV by UAV,
    then the upcoming hover and cruise distance divided by ``max_distance``). With
    ``output="allocation"`` (default) ``fn`` returns points on the simplex (e.g. a Dirichlet
    policy's mean); with ``output="weights"`` it returns non-negative share weights, which are
    normalised like the env does. ``fn`` may return a numpy array or a CPU torch tensor without
    gradient (anything ``np.asarray`` accepts). ``reset_fn(batch, n_uavs)``, if given, is called
    before each batch of episodes (for recurrent agents).

    >>> import numpy as np
    >>> p = StatePolicy(lambda s: np.full((s.shape[0], 2), 0.5), name="half")
    """

    OUTPUTS = ("allocation", "weights")

    def __init__(
        self,
        fn: StateFunction,
        name: str = "allocator",
        *,
        output: str = "allocation",
        reset_fn: Callable[[int, int], None] | None = None,
    ) -> None:
        if not callable(fn):
            raise TypeError(f"StatePolicy needs a callable state -> allocation, got {fn!r}")
        if output not in self.OUTPUTS:
            raise ValueError(f"output={output!r} is not one of {self.OUTPUTS}")
        self.fn = fn
        self.name = name
        self.output = output
        self.reset_fn = reset_fn

    def reset(self, batch: int, n_uavs: int) -> None:
        if self.reset_fn is not None:
            self.reset_fn(batch, n_uavs)

    def act(self, obs: FleetObservation) -> np.ndarray:
        out = np.asarray(self.fn(obs.state()), dtype=float)
        if self.output == "weights":
            out = weights_to_allocation(out)
        return out


# ------------------------------------------------------------------------------------------------
# Health-only baselines
# ------------------------------------------------------------------------------------------------


def weakest_health(health: np.ndarray) -> np.ndarray:
    """(B, N) health of each UAV's weakest component: the UAV fails when it reaches 0."""
    return health.min(axis=2)


def equal_shares(batch: int, n_uavs: int) -> np.ndarray:
    """(B, N) exactly 1/N each."""
    return np.full((batch, n_uavs), 1.0 / n_uavs)


class EqualPolicy(Policy):
    """Every UAV flies 1/N of every mission (the paper's Baseline 1)."""

    name = "equal"

    def act(self, obs: FleetObservation) -> np.ndarray:
        return equal_shares(obs.batch_size, obs.n_uavs)


class ProportionalPolicy(Policy):
    """Share ∝ the weakest component's health; an equal split when the fleet's total is ~0.

    What the paper's text calls Baseline 2 (its code ran ``softmax_min`` instead).
    """

    name = "proportional"

    def act(self, obs: FleetObservation) -> np.ndarray:
        return normalise_shares(np.maximum(weakest_health(obs.health), 0.0))


class SoftmaxMinPolicy(Policy):
    """``softmax(min health / temperature)``: what the paper's public code actually ran.

    With healths in [0, 1] and temperature 1 it is nearly an equal split (REFERENCE.md §2.14).
    """

    name = "softmax_min"

    def __init__(self, temperature: float = 1.0) -> None:
        if not (np.isfinite(temperature) and temperature > 0):
            raise ValueError(f"temperature={temperature!r} must be a positive finite number")
        self.temperature = float(temperature)

    def act(self, obs: FleetObservation) -> np.ndarray:
        z = weakest_health(obs.health) / self.temperature
        e = np.exp(z - z.max(axis=1, keepdims=True))  # shifted: no overflow at small temperatures
        return e / e.sum(axis=1, keepdims=True)


MIN_TOTAL_WEIGHT = 1e-12
"""Below this fleet total, share weights carry no information: split equally instead."""


def normalise_shares(weights: np.ndarray) -> np.ndarray:
    """(B, N) non-negative finite weights -> simplex rows; an equal split where the total ~0."""
    total = weights.sum(axis=1, keepdims=True)
    ok = total > MIN_TOTAL_WEIGHT
    out = np.divide(weights, np.where(ok, total, 1.0))
    return np.where(ok, out, 1.0 / weights.shape[1])


# ------------------------------------------------------------------------------------------------
# Remaining distance and capacity-based allocation (shared by wear_aware and the oracle)
# ------------------------------------------------------------------------------------------------


def remaining_distance(
    health: np.ndarray,
    factor: np.ndarray,
    threshold: np.ndarray,
    log_severity: np.ndarray,
    wear_mean: np.ndarray,
    log_pre_growth: float,
) -> np.ndarray:
    """Distance each component can still be driven before its health reaches 0, (..., N, C).

    Follows the simulator's mean wear path in closed form (:mod:`uav_fleet_env.core.dynamics`):
    wear ``wear_mean * factor * g**x`` per distance unit, ``g`` = pre-onset growth down to the
    onset ``threshold``, then ``severity`` down to 0. Inputs are broadcastable ``(..., N, C)``;
    ``wear_mean`` is health per distance unit at factor 1. Distance units.
    """
    pre = health > threshold
    rate = wear_mean * factor
    to_onset = inverse_growth_integral(np.maximum(health - threshold, 0.0) / rate, log_pre_growth)
    x1 = np.where(pre, to_onset, 0.0)
    rate_at_onset = rate * np.exp(log_pre_growth * x1)
    left = np.maximum(np.where(pre, threshold, health), 0.0)
    return x1 + inverse_growth_integral(left / rate_at_onset, log_severity)


def uav_capacity(remaining: np.ndarray, layout: ComponentLayout) -> tuple[np.ndarray, np.ndarray]:
    """(hover, cruise) distance each UAV can still fly, both (B, N), distance units.

    Hover distance drives all hover-motor components, cruise distance the pusher's: a UAV's
    hover (cruise) capacity is that of its weakest hover (pusher) component.
    """
    hover = layout.is_hover
    return remaining[..., hover].min(axis=-1), remaining[..., ~hover].min(axis=-1)


def _ratio(num: np.ndarray, den: np.ndarray) -> np.ndarray:
    """num / den, +inf where den == 0 (a resource the mission does not use never binds)."""
    out = np.full(np.broadcast(num, den).shape, np.inf)
    with np.errstate(over="ignore"):  # a near-zero distance overflows to inf: never binds
        return np.divide(num, den, out=out, where=den > 0)


def capacity_shares(
    hover_cap: np.ndarray, cruise_cap: np.ndarray, hover: np.ndarray, cruise: np.ndarray
) -> np.ndarray:
    """Share ∝ how many copies of the upcoming mission each UAV could fly alone.

    ``min(hover_cap / hover, cruise_cap / cruise)``: at a fixed hover/cruise mix this equalises
    the UAVs' predicted failure times, the fluid optimum. (B, N) caps, (B,) mission distances.
    """
    x = np.minimum(_ratio(hover_cap, hover[:, None]), _ratio(cruise_cap, cruise[:, None]))
    x = np.where(np.isfinite(x), np.maximum(x, 0.0), 0.0)  # a zero-distance mission: equal
    return normalise_shares(x)


MIN_MIX_GAP = 1e-9
"""Below this difference between a mission's two (mix-normalised) distances the mission is
balanced and the lookahead has nothing to exploit."""


def lookahead_shares(
    hover_cap: np.ndarray,
    cruise_cap: np.ndarray,
    hover: np.ndarray,
    cruise: np.ndarray,
    mean_cruise_fraction: float,
) -> np.ndarray:
    """One-step policy improvement over failure-time equalisation, in the fluid model.

    After this mission, allocating the future at its mean mix in proportion to capacity flies
    ``V = sum_i min(hover_cap_i' / (1 - p), cruise_cap_i' / p)`` more distance (``p`` = mean
    cruise fraction, ``'`` = after this mission). ``V`` is concave and piecewise linear in the
    allocation: giving share to a UAV costs ``V`` the mission's use of the resource that binds
    that UAV. So a hover-heavy mission goes first to UAVs with spare hover capacity (their
    cruise binds; each unit of share costs only the mission's smaller, cruise, part) until they
    are balanced; the rest is split in proportion to the balanced capacity left. This routes
    the missions' varying mix to the UAVs that can absorb it. (B, N) caps, (B,) distances.
    """
    ph, pc = 1.0 - mean_cruise_fraction, mean_cruise_fraction
    rh, rc = np.maximum(hover_cap, 0.0) / ph, np.maximum(cruise_cap, 0.0) / pc
    eta, gam = (hover / ph)[:, None], (cruise / pc)[:, None]
    hover_heavy = eta >= gam
    spare, short = np.where(hover_heavy, rh, rc), np.where(hover_heavy, rc, rh)
    use_heavy, use_light = np.where(hover_heavy, eta, gam), np.where(hover_heavy, gam, eta)
    gap = use_heavy - use_light
    # Cheap share: up to where both resources are equal, and never past the light resource.
    to_balance = _ratio(spare - short, np.where(gap > MIN_MIX_GAP, gap, 0.0))
    cheap = np.clip(np.minimum(to_balance, _ratio(short, use_light)), 0.0, None)
    cheap = np.where((gap > MIN_MIX_GAP) & np.isfinite(cheap), cheap, 0.0)
    total_cheap = cheap.sum(axis=1, keepdims=True)
    left = np.maximum(np.minimum(rh - cheap * eta, rc - cheap * gam), 0.0)
    fill = cheap + (1.0 - total_cheap) * normalise_shares(left)
    spread = np.divide(cheap, np.where(total_cheap > 0, total_cheap, 1.0))
    return normalise_shares(np.where(total_cheap >= 1.0, spread, fill))


# ------------------------------------------------------------------------------------------------
# Privileged ceiling
# ------------------------------------------------------------------------------------------------


class OraclePolicy(Policy):
    """PRIVILEGED CEILING, not a deployable policy: reads the simulator's hidden state.

    Computes every component's expected remaining distance in closed form from the true
    health, acceleration factor, onset threshold and severity (:func:`remaining_distance`), then
    allocates with :func:`lookahead_shares` (default; measured best) or, with
    ``lookahead=False``, in proportion to each UAV's remaining distance at the mission's mix
    (:func:`capacity_shares`).
    """

    name = "oracle"
    privileged = True

    def __init__(self, lookahead: bool = True) -> None:
        self.lookahead = bool(lookahead)

    def act(self, obs: FleetObservation) -> np.ndarray:
        sim = obs.sim
        if sim is None:
            raise ValueError(f"{self.name} is privileged: it needs obs.sim (the simulator)")
        hidden = sim.hidden_state()
        remaining = remaining_distance(
            sim.health,
            hidden["factor"],
            hidden["threshold"],
            np.log(hidden["severity"]),
            hidden["wear_mean"],
            float(np.log(sim.degradation.pre_onset_growth)),
        )
        hover_cap, cruise_cap = uav_capacity(remaining, sim.layout)
        if self.lookahead:
            p_mean = obs.mean_cruise_fraction
            return lookahead_shares(hover_cap, cruise_cap, obs.hover, obs.cruise, p_mean)
        return capacity_shares(hover_cap, cruise_cap, obs.hover, obs.cruise)


# ------------------------------------------------------------------------------------------------
# Non-privileged, model-based heuristic
# ------------------------------------------------------------------------------------------------

SLOPE_PROCESS_NOISE = 1e-6
"""Variance added per distance unit to the log-wear-rate slope once onset is possible (health at
or below the top of the threshold range): lets the filter follow the jump from the pre-onset
growth to the severity within a few missions. Results are insensitive within 1e-7..1e-5."""
INITIAL_LOG_FACTOR_VAR = 1e-10
"""Prior variance of log(factor) at the start: it starts at the published initial factor."""
INITIAL_SLOPE_VAR = 1e-12
"""Prior variance of the slope at the start: the published pre-onset growth."""
MIN_UPDATE_DISTANCE = 0.5
"""Missions a component flew less than this (distance units) carry too little signal: skipped."""
ONSET_SIGMAS = 2.0
ONSET_MIN_EXCESS = 5e-4
"""Onset is believed once the slope exceeds log(pre-onset growth) by ONSET_SIGMAS standard
deviations plus ONSET_MIN_EXCESS (per distance unit)."""
LOOKAHEAD_WEIGHT = 0.3
"""wear_aware blends capacity shares with this much of the lookahead: the lookahead alone trusts
the estimated capacities too much (measured: 0.3 beats 0 and 0.6 at N = 12)."""
TUNED_LOOKAHEAD_WEIGHT = 0.4
TUNED_SHARPNESS = 1.2
"""``wear_aware_tuned``'s two knobs: the pair of a paired grid search (lookahead weight x
sharpness, 2000 episodes of seed 1 per fleet size, disjoint from the seed-0 episodes every table
reports) with the largest smallest gain over ``wear_aware`` across 4, 8 and 12 UAVs:
``python scripts/tune_wear_aware.py --out results/wear_aware_tuning.json``."""


def sharpen(shares: np.ndarray, sharpness: float) -> np.ndarray:
    """``shares ** sharpness``, renormalised; 1 returns ``shares`` itself.

    Above 1 it moves share from the UAVs with the least estimated remaining distance to those
    with the most: the episode ends at the *first* failure, and the weakest UAVs' estimates are
    the least certain (fast, accelerating wear past onset), so a margin on them pays.
    """
    if sharpness == 1.0:
        return shares
    return normalise_shares(np.maximum(shares, 0.0) ** sharpness)


WEAR_AWARE_KNOBS: dict[str, tuple[float, float]] = {
    "wear_aware": (LOOKAHEAD_WEIGHT, 1.0),
    "wear_aware_tuned": (TUNED_LOOKAHEAD_WEIGHT, TUNED_SHARPNESS),
}
"""The registered configurations of :class:`WearAwarePolicy`: name -> (lookahead weight,
sharpness). The residual allocator's priors are these too (``allocator.features.PRIORS``)."""


def wear_aware_shares(
    shares: np.ndarray,
    hover_cap: np.ndarray,
    cruise_cap: np.ndarray,
    obs: FleetObservation,
    lookahead_weight: float,
    sharpness: float,
) -> np.ndarray:
    """``wear_aware``'s allocation from its capacity ``shares``: blended with the lookahead,
    then sharpened (what the policy flies, and what a residual allocator corrects)."""
    blended = blend_lookahead(shares, hover_cap, cruise_cap, obs, lookahead_weight)
    return sharpen(blended, sharpness)


def blend_lookahead(
    shares: np.ndarray,
    hover_cap: np.ndarray,
    cruise_cap: np.ndarray,
    obs: FleetObservation,
    weight: float = LOOKAHEAD_WEIGHT,
) -> np.ndarray:
    """``wear_aware``'s allocation: its capacity ``shares`` blended with ``weight`` of the
    lookahead (:func:`lookahead_shares`) for ``obs``'s upcoming mission."""
    if weight <= 0:
        return shares
    look = lookahead_shares(hover_cap, cruise_cap, obs.hover, obs.cruise, obs.mean_cruise_fraction)
    return (1 - weight) * shares + weight * look


@dataclass
class _WearFilter:
    """Per-component Kalman filter on ``(log factor, slope)``, arrays (B, N, C)."""

    health: np.ndarray
    log_factor: np.ndarray
    slope: np.ndarray
    p_ff: np.ndarray
    p_fb: np.ndarray
    p_bb: np.ndarray
    flown: np.ndarray


class WearAwarePolicy(Policy):
    """Estimate each component's wear rate from this episode's observations; share ∝ the
    estimated remaining distance (non-privileged; with ``wear_aware_tuned``'s two knobs, the
    bar a learned allocator must beat).

    Per component it tracks ``log f`` (the acceleration factor) and its growth per distance
    unit with a Kalman filter: each mission's observed wear ``w`` over the distance ``L`` it
    flew (the policy knows it: its own share times the mission) measures
    ``log(w / (wear_mean * L)) ≈ log f`` at mid-mission with variance
    ``log(1 + cv² / L)`` (cv: the published wear noise). Before onset the growth is the
    published pre-onset growth; once health can be past onset the slope may drift, and a slope
    clearly above it means onset happened. The remaining distance then follows the simulator's
    growth model with the estimates: onset at the expected threshold given that it has not been
    crossed yet (or now, if detected), post-onset growth as estimated (clipped to the published
    severity range) or the published mean. Allocation: capacity shares blended with the
    lookahead (:data:`LOOKAHEAD_WEIGHT`), then :func:`sharpen`-ed by ``sharpness`` (1: not at
    all; ``wear_aware_tuned``: :data:`TUNED_SHARPNESS`).
    """

    name = "wear_aware"

    def __init__(self, lookahead_weight: float = LOOKAHEAD_WEIGHT, sharpness: float = 1.0) -> None:
        if not 0.0 <= lookahead_weight <= 1.0:
            raise ValueError(f"lookahead_weight={lookahead_weight!r} must lie in [0, 1]")
        if not (np.isfinite(sharpness) and sharpness > 0):
            raise ValueError(f"sharpness={sharpness!r} must be a finite number > 0")
        self.lookahead_weight = float(lookahead_weight)
        self.sharpness = float(sharpness)
        self._f: _WearFilter | None = None

    def reset(self, batch: int, n_uavs: int) -> None:
        self._f = None

    def _model(self, obs: FleetObservation) -> dict[str, Any]:
        d, bearing = obs.degradation, obs.layout.is_bearing
        b_mu, b_var = d.bearing_wear_moments
        c_mu, c_var = d.coil_wear_moments
        mu = np.where(bearing, b_mu, c_mu)
        sev = np.where(bearing[:, None], d.bearing_severity_range, d.coil_severity_range)
        return {
            "wear_mean": d.wear_scale * mu,
            "cv2": np.where(bearing, b_var, c_var) / mu**2,
            "log_pre": float(np.log(d.pre_onset_growth)),
            "log_sev_lo": np.log(sev[:, 0]),
            "log_sev_hi": np.log(sev[:, 1]),
            "log_sev_mean": np.log(sev.mean(axis=1)),
            "theta": d.onset_threshold_range,
        }

    def _start(self, obs: FleetObservation, log_pre: float) -> _WearFilter:
        h = obs.health
        init = np.log(obs.degradation.initial_factor)
        return _WearFilter(
            health=h.copy(),
            log_factor=np.full(h.shape, init),
            slope=np.full(h.shape, log_pre),
            p_ff=np.full(h.shape, INITIAL_LOG_FACTOR_VAR),
            p_fb=np.zeros(h.shape),
            p_bb=np.full(h.shape, INITIAL_SLOPE_VAR),
            flown=np.zeros(h.shape),
        )

    def _update(self, f: _WearFilter, health: np.ndarray, m: dict[str, Any]) -> None:
        """Predict over the last mission's distance, then correct with its observed wear."""
        length = f.flown
        f.log_factor += f.slope * length  # predict: log f grows by slope * L
        # Above the threshold range a component is surely pre-onset: its factor follows the
        # published growth exactly (prior variance ~1e-10 against a measurement variance
        # ~1e-2: an update would move it by ~1e-8), so only components that may be past onset
        # are filtered, on flat indices (the hot path of this policy).
        idx = np.flatnonzero(f.health <= m["theta"][1])
        if idx.size:
            comp = idx % health.shape[-1]
            length_i = length.ravel()[idx]
            wear = f.health.ravel()[idx] - health.ravel()[idx]
            use = (length_i > MIN_UPDATE_DISTANCE) & (wear > 0)
            p_ff0, p_fb0, p_bb0 = (a.ravel()[idx] for a in (f.p_ff, f.p_fb, f.p_bb))
            p_ff = p_ff0 + 2 * length_i * p_fb0 + length_i**2 * p_bb0
            p_fb = p_fb0 + length_i * p_bb0
            p_bb = p_bb0 + SLOPE_PROCESS_NOISE * length_i
            # Measure log f at mid-mission (H = [1, -L/2]); + r/2 undoes the lognormal's bias.
            safe_len = np.where(use, length_i, 1.0)
            r = np.log1p(m["cv2"][comp] / safe_len)
            y = np.log(np.where(use, wear, 1.0) / (m["wear_mean"][comp] * safe_len)) + r / 2
            hb = -length_i / 2
            ph_f, ph_b = p_ff + hb * p_fb, p_fb + hb * p_bb  # P H^T
            s = ph_f + hb * ph_b + r
            k_f, k_b = np.where(use, ph_f / s, 0.0), np.where(use, ph_b / s, 0.0)
            slope = f.slope.ravel()[idx]
            innovation = np.where(use, y - (f.log_factor.ravel()[idx] + hb * slope), 0.0)
            f.log_factor.ravel()[idx] += k_f * innovation
            f.slope.ravel()[idx] = slope + k_b * innovation
            f.p_ff.ravel()[idx] = p_ff - k_f * ph_f
            f.p_fb.ravel()[idx] = p_fb - k_f * ph_b
            f.p_bb.ravel()[idx] = np.maximum(p_bb - k_b * ph_b, INITIAL_SLOPE_VAR)
        f.health = health.copy()

    def estimated_remaining(self, obs: FleetObservation) -> np.ndarray:
        """(B, N, C) estimated remaining distance per component (updates the filter)."""
        m = self._model(obs)
        if self._f is None or self._f.health.shape != obs.health.shape:
            self._f = self._start(obs, m["log_pre"])
        else:
            self._update(self._f, obs.health, m)
        f, h = self._f, obs.health
        theta_lo, theta_hi = m["theta"]
        onset = (f.slope - m["log_pre"]) > ONSET_SIGMAS * np.sqrt(f.p_bb) + ONSET_MIN_EXCESS
        post = onset | (h <= theta_lo)
        # Not crossed yet: the threshold is uniform on [theta_lo, min(h, theta_hi)].
        theta = np.where(post, h, 0.5 * (theta_lo + np.clip(h, theta_lo, theta_hi)))
        log_sev = np.where(
            onset, np.clip(f.slope, m["log_sev_lo"], m["log_sev_hi"]), m["log_sev_mean"]
        )
        return remaining_distance(
            h, np.exp(f.log_factor), theta, log_sev, m["wear_mean"], m["log_pre"]
        )

    def restart(self, obs: FleetObservation, slots: np.ndarray) -> None:
        """Start new episodes in some rows of the batch only (trainers that auto-reset)."""
        if self._f is None:
            self._f = self._start(obs, float(np.log(obs.degradation.pre_onset_growth)))
            return
        fresh = self._start(obs, float(np.log(obs.degradation.pre_onset_growth)))
        for name, value in vars(fresh).items():
            getattr(self._f, name)[slots] = value[slots]

    def record_flown(self, flown: np.ndarray) -> None:
        """(B, N, C) distance each component flew on the mission just decided, whoever decided
        it: the next observation's wear is read against it."""
        assert self._f is not None, "record_flown() before the first estimate"
        self._f.flown = np.asarray(flown, dtype=float).copy()

    def filter_state(self) -> dict[str, np.ndarray] | None:
        """The filter's arrays (for checkpoints), or None before the first observation."""
        return None if self._f is None else {k: v.copy() for k, v in vars(self._f).items()}

    def load_filter_state(self, state: dict[str, np.ndarray] | None) -> None:
        self._f = (
            None if state is None else _WearFilter(**{k: np.array(v) for k, v in state.items()})
        )

    def act(self, obs: FleetObservation) -> np.ndarray:
        hover_cap, cruise_cap = uav_capacity(self.estimated_remaining(obs), obs.layout)
        shares = capacity_shares(hover_cap, cruise_cap, obs.hover, obs.cruise)
        shares = wear_aware_shares(
            shares, hover_cap, cruise_cap, obs, self.lookahead_weight, self.sharpness
        )
        # Remember what each component will fly, to read its wear off the next observation.
        flown_share = shares * obs.active[:, None]
        hover_d, cruise_d = flown_share * obs.hover[:, None], flown_share * obs.cruise[:, None]
        self.record_flown(np.where(obs.layout.is_hover, hover_d[..., None], cruise_d[..., None]))
        return shares


# ------------------------------------------------------------------------------------------------
# Registry
# ------------------------------------------------------------------------------------------------

POLICIES: dict[str, Callable[..., Policy]] = {
    "equal": EqualPolicy,
    "proportional": ProportionalPolicy,
    "softmax_min": SoftmaxMinPolicy,
    **{
        name: partial(WearAwarePolicy, lookahead_weight=weight, sharpness=sharpness)
        for name, (weight, sharpness) in WEAR_AWARE_KNOBS.items()
    },
    "oracle": OraclePolicy,
    "oracle_proportional": partial(OraclePolicy, lookahead=False),
}
"""Every named policy: name -> factory taking the policy's keyword arguments."""

DEFAULT_POLICIES = (
    "equal",
    "proportional",
    "softmax_min",
    "wear_aware",
    "wear_aware_tuned",
    "oracle",
)
"""The policies the CLI and the README table compare."""


def make_policy(name: str, **kwargs: Any) -> Policy:
    """A fresh policy by registry name; unknown names raise ``ValueError`` with suggestions."""
    if name not in POLICIES:
        close = difflib.get_close_matches(str(name), POLICIES, n=1)
        hint = f" (did you mean {close[0]!r}?)" if close else ""
        raise ValueError(f"unknown policy {name!r}{hint}; known policies: {sorted(POLICIES)}")
    policy = POLICIES[name](**kwargs)
    policy.name = name
    return policy


def make_policies(names: Iterable[str] = DEFAULT_POLICIES) -> dict[str, Policy]:
    """``{name: make_policy(name)}`` for several names (duplicates are an error)."""
    names = list(names)
    dupes = sorted({n for n in names if names.count(n) > 1})
    if dupes:
        raise ValueError(f"policy name(s) given more than once: {dupes}")
    return {n: make_policy(n) for n in names}
