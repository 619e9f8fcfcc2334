"""The non-privileged, model-based baseline: ``wear_aware`` and ``wear_aware_tuned``.

:class:`WearAwarePolicy` runs a per-component Kalman filter on the wear observed so far this
episode (healths after each mission, and the distances its own allocations made each component
fly) plus the published model's population parameters
(:class:`~uav_fleet_env.core.DegradationParams`: ranges and means, never the per-episode draws),
and allocates with the fluid model (:mod:`baselines.fluid`). :data:`WEAR_AWARE_KNOBS` holds the
registered configurations; :func:`wear_aware_shares` is the allocation a residual allocator
corrects (``allocator.features``).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from uav_fleet_env.observation import FleetObservation

from .fluid import capacity_shares, lookahead_shares, remaining_distance, uav_capacity
from .policy import Policy, normalise_shares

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
    lookahead (:func:`~baselines.fluid.lookahead_shares`) for ``obs``'s upcoming mission."""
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
