"""What the allocator observes: the fleet's state plus observed degradation history.

The PettingZoo ``state()`` (healths and the upcoming mission) says where each component is, not
how fast it is going: two components at health 0.5, one past its hidden onset and one not, look
the same. A maintenance engineer would also look at the recent degradation rate, which is
observable (health indicators are monitored over time). Three feature sets (``kind``):

- ``state``: exactly the env's ``state()`` (the paper's input), ``N C + 2`` values;
- ``wear_rate``: the state plus, per component, an exponentially weighted estimate of its wear
  per distance unit over the nominal rate (an estimate of the hidden acceleration factor),
  ``log`` / ``LOG_SCALE``: ``2 N C + 2`` values;
- ``prognostic`` (default): the state plus, per UAV, its estimated hover and cruise remaining
  distance (each as a share of the fleet's total) and the capacity share for the upcoming
  mission, from the same non-privileged Kalman wear filter the ``wear_aware`` baseline uses
  (``baselines.wear_filter``), and one scalar: log(fleet capacity / upcoming distance) /
  ``LOG_SCALE``. ``N C + 2 + 3 N + 1`` values.

All are built only from observed healths and the distances the allocator itself assigned.
Layout: ``[state | extra]`` with the state first (healths UAV by UAV, then the upcoming hover and
cruise distance over ``max_distance``).

How the policy's simplex action ``a`` becomes the allocation (``action``):

- ``direct`` (the paper): the allocation is ``a``;
- ``residual``: the allocation is ``s * a / sum(s * a)`` with ``s`` the allocation of the
  ``prior`` baseline, ``wear_aware`` or ``wear_aware_tuned`` (capacity shares blended with the
  lookahead and sharpened, from the same filter; ``prognostic`` features only). The uniform
  action flies the prior, by default the best non-privileged baseline, so SAC learns a
  multiplicative correction to it instead of the whole allocation from scratch (residual
  policy learning, Silver et al. 2018; Johannink et al. 2019), and what SAC adds is measured
  directly against its prior.
  Any interior allocation stays reachable (``a`` proportional to ``allocation / s``). The
  mapping depends only on the observation, so it is part of the environment the agent sees:
  the critic's ``Q(obs, a)`` and the entropy of ``a`` are unchanged in meaning.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np

from allocator.cli import DERIVED, from_dict, to_dict
from baselines.fluid import capacity_shares, uav_capacity
from baselines.policy import normalise_shares
from baselines.wear_filter import WEAR_AWARE_KNOBS, WearAwarePolicy, wear_aware_shares
from uav_fleet_env.core import ComponentLayout, DegradationParams
from uav_fleet_env.core.maintenance import scenario_params
from uav_fleet_env.observation import FleetObservation, state_dim

FEATURE_KINDS = ("state", "wear_rate", "prognostic")
ACTION_KINDS = ("direct", "residual")
PRIORS = WEAR_AWARE_KNOBS
V1_PRIORS = ("rule", "planner")
"""Residual priors: baseline name -> (lookahead weight, sharpness) of its allocation."""

LOG_SCALE = 2.0
"""log(rate ratio) is divided by this: a factor of e^2 ~ 7.4 (near failure) maps to 1."""


@dataclass(frozen=True)
class FeatureConfig:
    """How observations are built and actions read (saved, every field, with each checkpoint).

    ``n_uavs`` and ``max_distance`` describe the fleet the features are for; in a training run
    they are the run's ``n_uavs`` and ``max_distance`` (``TrainConfig`` fills them)."""

    n_uavs: int | None = field(default=None, metadata=DERIVED)
    """Fleet size N (required before features are built)."""
    max_distance: float | None = field(default=None, metadata=DERIVED)
    """Largest mission distance of the env (required before features are built)."""
    n_hover_motors: int = 4
    """Hover motors per UAV of the env."""
    kind: str = "prognostic"
    """What the allocator observes besides the state: state, wear_rate or prognostic
    (allocator.features)."""
    memory: float = 50.0
    """Distance units over which the wear-rate estimate forgets (exponential weighting)."""
    prior_distance: float = 10.0
    """Pseudo-distance of the prior estimate (the nominal rate, factor 1) at episode start."""
    action: str = "residual"
    """Action to allocation: 'residual', a multiplicative correction of the prior's allocation
    that starts exactly at it, or 'direct', the allocation itself (the paper)
    (allocator.features)."""
    prior: str = "wear_aware_tuned"
    """The baseline residual actions correct: wear_aware_tuned (the best non-privileged one) or
    wear_aware (allocator.features.PRIORS); unused with direct actions."""
    v1_prior: str = "rule"
    """What residual actions on uav_fleet_v1 correct: 'rule', the scenario's best tuned rule
    (allocator.maintained.reference_policy), or 'planner', its non-privileged forecast planner
    (allocator.maintained.PLANNERS: prescriptive's lookahead+margin2); unused on uav_fleet_v0
    and with direct actions."""

    @property
    def size(self) -> int:
        """``n_uavs``, or ``ValueError`` if it is unset."""
        if self.n_uavs is None:
            raise ValueError("FeatureConfig needs n_uavs (the fleet size), got None")
        return self.n_uavs

    @property
    def fleet(self) -> tuple[int, float]:
        """``(n_uavs, max_distance)``, or ``ValueError`` if either is unset."""
        if self.n_uavs is None or self.max_distance is None:
            raise ValueError(
                f"FeatureConfig needs n_uavs and max_distance, got {self.n_uavs}, "
                f"{self.max_distance}"
            )
        return self.n_uavs, self.max_distance

    def __post_init__(self) -> None:
        if self.kind not in FEATURE_KINDS:
            raise ValueError(f"feature kind {self.kind!r} is not one of {FEATURE_KINDS}")
        if self.action not in ACTION_KINDS:
            raise ValueError(f"action {self.action!r} is not one of {ACTION_KINDS}")
        if self.action == "residual" and self.kind != "prognostic":
            raise ValueError(
                f"action 'residual' needs the prognostic filter: features must be 'prognostic', "
                f"not {self.kind!r} (or pass --features.action direct)"
            )
        if self.prior not in PRIORS:
            raise ValueError(f"prior {self.prior!r} is not one of {tuple(PRIORS)}")
        if self.v1_prior not in V1_PRIORS:
            raise ValueError(f"v1_prior {self.v1_prior!r} is not one of {V1_PRIORS}")
        if self.n_uavs is not None and (isinstance(self.n_uavs, bool) or self.n_uavs < 1):
            raise ValueError(f"n_uavs must be an integer >= 1, got {self.n_uavs!r}")
        if not (self.memory > 0 and self.prior_distance > 0):
            raise ValueError(
                f"memory={self.memory} and prior_distance={self.prior_distance} must be > 0"
            )

    def to_dict(self) -> dict:
        return to_dict(self)

    @classmethod
    def from_dict(cls, values: Any, where: str = "features") -> FeatureConfig:
        """Inverse of ``to_dict``, strict (every field, the fleet's too)."""
        config = from_dict(cls, values, where)
        config.fleet  # noqa: B018 - raises if the fleet is unset
        return config

    @property
    def shares_slice(self) -> slice:
        """Where the prognostic capacity shares for the upcoming mission sit (``prognostic``)."""
        if self.kind != "prognostic":
            raise ValueError(f"feature kind {self.kind!r} has no prognostic shares")
        n = self.size
        return slice(self.obs_dim - 1 - n, self.obs_dim - 1)

    @property
    def uav_dim(self) -> int:
        """Features per UAV of :func:`uav_features` (the set allocator's rows), the last the
        up flag; independent of the fleet size."""
        if self.kind != "prognostic":
            raise ValueError(
                f"the per-UAV view needs the prognostic features, not kind {self.kind!r}"
            )
        c = ComponentLayout(self.n_hover_motors).n_components
        return c + 3 + (self.action == "residual") + 3 + 1

    def for_fleet(self, n_uavs: int) -> FeatureConfig:
        """The same features for a fleet of ``n_uavs`` (a set allocator flies any size)."""
        return replace(self, n_uavs=n_uavs)

    @property
    def obs_dim(self) -> int:
        n = self.size
        c = ComponentLayout(self.n_hover_motors).n_components
        extra = {"state": 0, "wear_rate": n * c, "prognostic": 3 * n + 1}
        return state_dim(n, c) + extra[self.kind]


class FleetFeatures:
    """Builds allocator observations for a batch of fleets and keeps the per-episode memory.

    Call :meth:`reset` at episode start (all slots, or some), :meth:`observe` before every
    decision and :meth:`record` with the allocation that was then flown.
    """

    def __init__(self, config: FeatureConfig, degradation: DegradationParams | None = None):
        self.config = config
        self.n_uavs = config.size
        d = degradation or DegradationParams()
        layout = ComponentLayout(config.n_hover_motors)
        self._nominal = d.wear_scale * np.where(
            layout.is_bearing, d.bearing_wear_moments[0], d.coil_wear_moments[0]
        )
        self._is_hover = layout.is_hover
        self._decay = 1.0 / config.memory
        self._filter = WearAwarePolicy(lookahead_weight=0.0)
        self._shares: np.ndarray | None = None  # the residual prior of the last observe()

    # -- episode memory ------------------------------------------------------------------------
    def reset(self, obs: FleetObservation, slots: np.ndarray | None = None) -> None:
        """Start episodes in every slot of ``obs`` (``slots=None``), or only in ``slots``."""
        health = obs.health
        prior = self.config.prior_distance * self._nominal
        if slots is None:
            self._num = np.broadcast_to(prior, health.shape).copy()
            self._den = self._num.copy()
            self._last = health.copy()
            self._flown = np.zeros(health.shape)
            self._filter.reset(*health.shape[:2])
            if self.config.kind == "prognostic":
                self._filter.estimated_remaining(obs)  # starts the filter on these healths
            return
        self._num[slots] = prior
        self._den[slots] = prior
        self._last[slots] = health[slots]
        self._flown[slots] = 0.0
        if self.config.kind == "prognostic":
            self._filter.restart(obs, slots)

    def record(self, allocation: np.ndarray, hover: np.ndarray, cruise: np.ndarray) -> None:
        """The allocation (B, N) flown on a mission of ``hover``, ``cruise`` (B,) distance."""
        h = allocation * hover[:, None]
        c = allocation * cruise[:, None]
        self._flown = np.where(self._is_hover, h[..., None], c[..., None])
        if self.config.kind == "prognostic":
            self._filter.record_flown(self._flown)

    # -- features --------------------------------------------------------------------------------
    def observe(self, obs: FleetObservation) -> np.ndarray:
        """(B, obs_dim) float32 observation; folds the last recorded mission into the memory."""
        state = obs.state()
        kind = self.config.kind
        if kind == "state":
            return state
        extra = self._wear_rate(obs.health) if kind == "wear_rate" else self._prognostic(obs)
        return np.concatenate([state, extra.astype(np.float32)], axis=1)

    def allocation(self, action: np.ndarray) -> np.ndarray:
        """(B, N) float64 allocation for the policy's simplex ``action`` on the last observation."""
        a = np.asarray(action, dtype=np.float64)
        if a.ndim != 2 or a.shape[1] != self.n_uavs:
            raise ValueError(f"actions must have shape (B, {self.n_uavs}), got {a.shape}")
        if not np.isfinite(a).all() or (a < 0).any():
            raise ValueError("actions must be finite and non-negative (a diverged policy?)")
        if self.config.action == "residual":
            if self._shares is None or self._shares.shape != a.shape:
                raise RuntimeError(
                    f"residual actions of shape {a.shape} need observe() on a batch of "
                    f"{a.shape[0]} fleets first"
                )
            a = a * self._shares
        total = a.sum(axis=1, keepdims=True)
        # float32 rounding off the simplex; a residual action can only vanish where s does
        return np.where(total > 0, a / np.where(total > 0, total, 1.0), 1.0 / a.shape[1])

    @property
    def prior_shares(self) -> np.ndarray:
        """(B, N) the residual prior's allocation on the last observation (residual only)."""
        if self._shares is None:
            raise RuntimeError("prior_shares needs residual actions and an observe() first")
        return self._shares

    def _wear_rate(self, health: np.ndarray) -> np.ndarray:
        flown = self._flown
        keep = np.exp(-self._decay * flown)
        self._num = keep * self._num + np.maximum(self._last - health, 0.0)
        self._den = keep * self._den + self._nominal * flown
        self._last = health.copy()
        self._flown = np.zeros_like(flown)
        ratio = np.log(np.maximum(self._num / self._den, 1e-3)) / LOG_SCALE
        return ratio.reshape(health.shape[0], -1)

    def _prognostic(self, obs: FleetObservation) -> np.ndarray:
        remaining = self._filter.estimated_remaining(obs)
        self._filter.record_flown(np.zeros_like(remaining))  # consumed: record() sets the next
        extra, prior = prognostic_features(remaining, obs, self.config)
        if prior is not None:  # the prior: exactly what its baseline would fly
            self._shares = prior
        return extra

    def state_dict(self) -> dict:
        state = {k: getattr(self, k).copy() for k in ("_num", "_den", "_last", "_flown")}
        state["filter"] = self._filter.filter_state()
        return state

    def load_state_dict(self, state: dict) -> None:
        for k in ("_num", "_den", "_last", "_flown"):
            setattr(self, k, np.array(state[k]))
        self._filter.load_filter_state(state.get("filter"))


def prognostic_features(
    remaining: np.ndarray, obs: FleetObservation, config: FeatureConfig,
    up: np.ndarray | None = None,
) -> tuple[np.ndarray, np.ndarray | None]:  # fmt: skip
    """(the prognostic features after the state (B, 3 N + 1), the residual prior's (B, N)
    allocation or None) from estimated ``remaining`` distances (B, N, C). ``up`` (B, N): the
    UAVs that fly the upcoming mission (v1); the others have no capacity and no share."""
    hover_cap, cruise_cap = uav_capacity(remaining, obs.layout)
    if up is not None:
        hover_cap, cruise_cap = np.where(up, hover_cap, 0.0), np.where(up, cruise_cap, 0.0)
    shares = capacity_shares(hover_cap, cruise_cap, obs.hover, obs.cruise)
    prior = None
    if config.action == "residual":
        knobs = PRIORS[config.prior]
        prior = wear_aware_shares(shares, hover_cap, cruise_cap, obs, *knobs)
    parts = [normalise_shares(hover_cap), normalise_shares(cruise_cap), shares]
    if up is not None:  # an equal split of nothing would give the down UAVs a share
        parts = [normalise_shares(x * up) for x in parts]
        prior = None if prior is None else normalise_shares(prior * up)
    total = np.minimum(
        hover_cap.sum(1) / np.maximum(obs.hover, 1e-9),
        cruise_cap.sum(1) / np.maximum(obs.cruise, 1e-9),
    )
    horizon = np.log(np.clip(total, 1e-3, 1e6))[:, None] / LOG_SCALE
    return np.concatenate([*parts, horizon], axis=1), prior


def uav_features(
    flat: np.ndarray, config: FeatureConfig, prior: np.ndarray | None = None,
    up: np.ndarray | None = None,
) -> np.ndarray:  # fmt: skip
    """(B, N, ``uav_dim``) float32: the flat prognostic features as one row per UAV.

    Each row holds what is that UAV's own (its component healths; its estimated hover and
    cruise remaining distance and its capacity share for the upcoming mission, each as a share
    of the fleet's, times the number of UAVs up so that they are about 1 at any fleet size; the
    residual prior's share the same way), the fleet's context that every UAV sees (the upcoming
    hover and cruise distance over ``max_distance`` and log(fleet capacity / distance / K) over
    ``LOG_SCALE``: the missions left per UAV up), and
    last its up flag (1 = can be allocated). ``prior``: ``FleetFeatures.prior_shares`` (residual
    actions only); ``up``: (B, N) bool, default every UAV up.
    """
    n, c = config.size, ComponentLayout(config.n_hover_motors).n_components
    b = flat.shape[0]
    if flat.shape != (b, config.obs_dim):
        raise ValueError(f"features must have shape (B, {config.obs_dim}), got {flat.shape}")
    up = np.ones((b, n), bool) if up is None else np.asarray(up, bool)
    k = up.sum(axis=1, keepdims=True).astype(np.float32)
    health = flat[:, : n * c].reshape(b, n, c)
    mission = flat[:, n * c : n * c + 2]
    extra = flat[:, n * c + 2 :]
    shares = [extra[:, i * n : (i + 1) * n] * k for i in range(3)]
    if config.action == "residual":
        if prior is None or prior.shape != (b, n):
            raise ValueError("residual actions need the prior's (B, N) shares")
        shares.append(prior.astype(np.float32) * k)
    # log(fleet capacity / distance) grows with log K; per UAV up it is about the same at any
    # fleet size, as every other entry of a row is (a set policy flies sizes it never saw)
    horizon = extra[:, -1:] - np.log(np.maximum(k, 1.0)) / LOG_SCALE  # v1: a fleet all down
    context = np.concatenate([mission, horizon], axis=1)
    rows = np.concatenate(
        [health, np.stack(shares, axis=-1), np.broadcast_to(context[:, None], (b, n, 3)),
         up[..., None]], axis=-1,
    )  # fmt: skip
    return rows.astype(np.float32)


MAINTENANCE_COLUMNS = 3
"""Entries a ``uav_fleet_v1`` row has besides :func:`uav_features`' (:func:`maintenance_rows`)."""


FORECAST_WINDOWS = 6
"""Windows the demand forecast is averaged over in a row (:func:`forecast_columns`): 30
missions ahead in six of five, the regimes' lengths (tens of missions) still resolved."""
FORECAST_COLUMNS = 1 + FORECAST_WINDOWS
"""Entries a row of a scenario with a demand forecast has besides :data:`MAINTENANCE_COLUMNS`."""


def v1_columns(forecast: bool, residual: bool = False) -> int:
    """Entries a ``uav_fleet_v1`` row has besides :func:`uav_features`' (``forecast``: the
    scenario has a demand forecast; ``residual``: the rule's request is in the row)."""
    return MAINTENANCE_COLUMNS + FORECAST_COLUMNS * forecast + residual


def rule_request_column(forecast: bool) -> int:
    """Where a residual v1 row holds the rule's request, counted from the end of its features
    (the row without its up flag; :func:`maintenance_rows`)."""
    return -(3 + FORECAST_COLUMNS * forecast)


def scenario_columns(scenario: str, residual: bool = False) -> int:
    """:func:`v1_columns` of the ``uav_fleet_v1`` scenario ``scenario`` (a ``ValueError`` for
    one this version does not have)."""
    return v1_columns(scenario_params(scenario).demand is not None, residual)


def forecast_columns(deadlines: np.ndarray, forecast: np.ndarray, fleet_range: float) -> np.ndarray:
    """(B, N, ``FORECAST_COLUMNS``) what the demand forecast tells a maintenance decision: the
    UAV's own missions left along the forecast (``deadlines`` (B, N), as
    ``baselines.forecast.forecast_deadlines`` counts them under the range cap; log-scaled as
    the missions left), then the fleet's demand ahead, ``forecast`` (B, H) averaged over
    ``FORECAST_WINDOWS`` consecutive windows, over ``fleet_range`` (about 1 in a surge; 0
    after the episode's end or where a window is empty)."""
    b, n = deadlines.shape
    dead = np.log1p(np.clip(deadlines, 0.0, 1e6)) / LOG_SCALE
    windows = np.zeros((b, FORECAST_WINDOWS))
    for w, part in enumerate(np.array_split(np.asarray(forecast, float), FORECAST_WINDOWS, 1)):
        if part.shape[1]:
            windows[:, w] = part.mean(axis=1) / fleet_range
    fleet = np.broadcast_to(windows[:, None], (b, n, FORECAST_WINDOWS))
    return np.concatenate([dead[..., None], fleet], axis=-1)


def maintenance_rows(
    rows: np.ndarray, missions_left: np.ndarray, time_left: np.ndarray, free_slots: np.ndarray,
    forecast: np.ndarray | None = None, rule_requests: np.ndarray | None = None,
) -> np.ndarray:  # fmt: skip
    """(B, N, ``uav_dim + v1_columns(forecast is not None)``) float32: set ``rows`` (B, N,
    uav_dim) of a ``uav_fleet_v1`` fleet with, before the up flag, what a maintenance decision
    needs and no v0 row has: the UAV's own missions left at an equal share (``missions_left``
    (B, N), the quantity ``wear_aware+life<k>`` thresholds; as log(1 + m) / ``LOG_SCALE``),
    on residual actions the request of the rule they correct (``rule_requests`` (B, N), 0/1),
    the :func:`forecast_columns` where the scenario has a forecast, the fraction of the episode
    left (``time_left`` (B,): a visit late in the episode cannot pay for itself) and, last, the
    hangar's free slots (``free_slots`` (B,): a request finds no slot otherwise; the actor
    masks its requests by it, ``allocator.set_policy.request_mask``)."""
    b, n, _ = rows.shape
    left = np.log1p(np.clip(missions_left, 0.0, 1e6)) / LOG_SCALE
    fleet = np.broadcast_to(np.stack([time_left, free_slots], axis=-1)[:, None], (b, n, 2))
    ahead = [] if forecast is None else [forecast]
    rule = [] if rule_requests is None else [np.asarray(rule_requests, float)[..., None]]
    return np.concatenate(
        [rows[..., :-1], left[..., None], *rule, *ahead, fleet, rows[..., -1:]], axis=-1
    ).astype(np.float32)
