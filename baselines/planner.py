"""Rollout planners for ``uav_fleet_v1`` (Bertsekas' rollout over a base heuristic).

Before each mission, for every fleet of the batch, the planner scores a few candidate
maintenance decisions — the base policy's own, no request at all, and a request for the UAV
with the fewest missions left — by simulating each on ``copies`` copies of the fleet for
``lookahead`` missions with the base policy deciding every later mission, and takes the one with
the highest mean return. The allocation is the base policy's.

The copies start from the fleet as it is (healths, who is up, the hangar, the upcoming mission)
but draw their own future missions, wear noise and new parts (:class:`~uav_fleet_env.core.
maintenance.MaintainedFleets` of their own seed): a planner never sees the real episode's
future. What the copies assume of the hidden parameters makes the two planners:

- ``rollout+life<k>`` (non-privileged): every copy draws the hidden parameters from what the
  wear filter knows (:func:`belief_sample`: the acceleration factor from its estimate and
  variance, an onset threshold uniform between the published lower end and the current health
  for a component whose onset has not been seen, the severity from its estimate once onset is
  seen, else uniform over the published range);
- ``oracle_rollout+life<k>`` (PRIVILEGED CEILING): every copy has the true hidden parameters.

The base policy inside the copies is ``oracle+life<k>`` on the copy's own parameters (for the
non-privileged planner those are a belief sample, not the truth). The compute cost per decision
is reported by the harness (``seconds_per_decision``).
"""

from __future__ import annotations

import numpy as np

from uav_fleet_env.core.maintenance import MaintainedFleets

from .availability import (
    AvailabilityObservation,
    ComposedPolicy,
    FleetPolicy,
    RenewingWearFilter,
    missions_left,
    true_remaining,
)
from .wear_filter import ONSET_MIN_EXCESS, ONSET_SIGMAS

CANDIDATES = 3
"""Candidate decisions per fleet: the base policy's, none, the most urgent UAV's request."""


def belief_sample(
    filt: RenewingWearFilter, obs: AvailabilityObservation, index: np.ndarray,
    rng: np.random.Generator,
) -> dict[str, np.ndarray]:  # fmt: skip
    """Hidden parameters (factor, threshold, severity), each ``(len(index), N, C)``, drawn from
    what the filter knows of fleets ``index`` (module docstring)."""
    f = filt._filter._f
    assert f is not None, "belief_sample() before the filter's first estimate"
    d = obs.sim.degradation
    layout = obs.sim.layout
    h = np.clip(obs.health[index], 0.0, 1.0)
    shape = h.shape
    log_factor = f.log_factor[index] + np.sqrt(
        np.maximum(f.p_ff[index], 0.0)
    ) * rng.standard_normal(shape)
    theta_lo, theta_hi = d.onset_threshold_range
    log_pre = float(np.log(d.pre_onset_growth))
    onset = (f.slope[index] - log_pre) > ONSET_SIGMAS * np.sqrt(f.p_bb[index]) + ONSET_MIN_EXCESS
    post = onset | (h <= theta_lo)
    top = np.clip(h, theta_lo, theta_hi)
    threshold = np.where(post, np.minimum(h, top), theta_lo + (top - theta_lo) * rng.random(shape))
    sev_lo = np.where(layout.is_bearing, d.bearing_severity_range[0], d.coil_severity_range[0])
    sev_hi = np.where(layout.is_bearing, d.bearing_severity_range[1], d.coil_severity_range[1])
    drawn = sev_lo + (sev_hi - sev_lo) * rng.random(shape)
    seen = np.exp(np.clip(f.slope[index], np.log(sev_lo), np.log(sev_hi)))
    severity = np.where(onset, seen, drawn)
    return {"factor": np.exp(log_factor), "threshold": threshold, "severity": severity}


class RolloutPolicy(FleetPolicy):
    """Rollout over ``oracle+life<knob>`` in the copies (module docstring)."""

    def __init__(
        self, knob: float, privileged: bool, copies: int = 4, lookahead: int = 20, seed: int = 0
    ) -> None:
        self.knob = float(knob)
        self.privileged = bool(privileged)
        self.copies, self.lookahead, self.seed = int(copies), int(lookahead), int(seed)
        self.name = f"{'oracle_' if privileged else ''}rollout+life{self.knob:g}"
        self._real = ComposedPolicy("oracle" if privileged else "wear_aware", "life", self.knob)

    def reset(self, batch: int, n_uavs: int) -> None:
        self._real.reset(batch, n_uavs)
        self._rng = np.random.default_rng(np.random.SeedSequence(self.seed, spawn_key=(11,)))

    def _copies(self, sim: MaintainedFleets, fleets: int) -> MaintainedFleets:
        """``fleets x CANDIDATES x copies`` fresh fleets of ``sim``'s configuration. Common
        random numbers: copy r of every candidate of a fleet has the same streams, so the
        candidates' scores differ by their decision, not by their luck."""
        copies = MaintainedFleets(
            sim.n_uavs, sim.params, degradation=sim.degradation, mission=sim.mission_params,
            layout=sim.layout,
        )  # fmt: skip
        seeds = self._rng.integers(0, 2**32, size=(fleets, 1, self.copies))
        seeds = np.broadcast_to(seeds, (fleets, CANDIDATES, self.copies)).ravel()
        copies.reset([int(s) for s in seeds])
        return copies

    @property
    def wear_filter(self) -> RenewingWearFilter | None:
        return self._real.wear_filter

    def act(self, obs: AvailabilityObservation) -> tuple[np.ndarray, np.ndarray]:
        weights, base = self._real.decide(obs)
        maintain = self._plan(obs, base)
        return self._real.commit(weights, maintain, obs), maintain

    def _plan(self, obs: AvailabilityObservation, base: np.ndarray) -> np.ndarray:
        """(B, N) requests: the base rule's, or a candidate the rollouts score higher."""
        sim = obs.sim
        if not sim.params.preventive:
            return base
        remaining = true_remaining(obs) if self.privileged else self._real._filter_estimate()
        left = np.where(obs.up, missions_left(remaining, obs), np.inf)
        # Only fleets with a decision to make: a free slot, and a UAV within twice the base
        # rule's margin (elsewhere every candidate is "no request" in all but name).
        plan = (~sim.done) & (obs.free_slots > 0) & (left.min(axis=1) < 2 * self.knob)
        rows = np.flatnonzero(plan)
        if not rows.size:
            return base
        urgent = np.zeros((rows.size, base.shape[1]), dtype=bool)
        urgent[np.arange(rows.size), left[rows].argmin(axis=1)] = True
        options = np.stack([base[rows], np.zeros_like(urgent), urgent], axis=1)  # (R, K, N)
        pick = self._score(obs, rows, options).argmax(axis=1)
        maintain = base.copy()
        maintain[rows] = options[np.arange(rows.size), pick]
        return maintain

    def _score(
        self, obs: AvailabilityObservation, rows: np.ndarray, options: np.ndarray
    ) -> np.ndarray:
        """(R, K) mean return over the copies of each candidate's rollout, fleets ``rows``."""
        sim = obs.sim
        r, k, n = options.shape
        reps = self.copies
        copies = self._copies(sim, r)
        hidden = None
        if not self.privileged:
            # one belief sample per (fleet, copy), the same for every candidate
            drawn = belief_sample(self._real._filter, obs, np.repeat(rows, reps), self._rng)
            hidden = {
                name: np.broadcast_to(
                    v.reshape(r, 1, reps, n, -1), (r, k, reps, n, v.shape[-1])
                ).reshape(r * k * reps, n, -1)
                for name, v in drawn.items()
            }
        copies.assume(sim, np.repeat(rows, k * reps), hidden)
        first = np.repeat(options, reps, axis=1).reshape(r * k * reps, n)
        base = ComposedPolicy("oracle", "life", self.knob)
        base.reset(r * k * reps, n)
        total = np.zeros(r * k * reps)
        for t in range(self.lookahead):
            view = AvailabilityObservation.of(copies)
            w, m = base.decide(view)
            if t == 0:
                m = first & view.up
            out = copies.step(base.commit(w, m, view), m)
            total += np.where(out.active, out.reward, 0.0)
            if copies.done.all():
                break
        return total.reshape(r, k, reps).mean(axis=2)


__all__ = ["RolloutPolicy", "belief_sample"]
