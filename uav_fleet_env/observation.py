"""Observation and state layouts, built in one place so no API computes an index by hand.

Healths are clipped to [0, 1] (a failed component reads 0; the raw, possibly negative, value is in
the info); mission distances are divided by ``max_distance`` so every entry lies in [0, 1] (a
forecast distance, which noise can push beyond ``max_distance``, is clipped to it).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import NamedTuple

import numpy as np

from .core import ComponentLayout, DegradationParams, FleetSimulator, MissionParams
from .core.maintenance import (
    LOST,
    MAINTENANCE,
    QUEUED,
    REPAIR,
    STATUS_NAMES,
    UP,
    MaintainedFleets,
)

MISSION_FEATURES = ("upcoming_hover_distance", "upcoming_cruise_distance")


def state_dim(n_uavs: int, n_components: int) -> int:
    return n_uavs * n_components + len(MISSION_FEATURES)


def agent_obs_dim(n_uavs: int, n_components: int, observe_fleet: bool) -> int:
    own = n_components + len(MISSION_FEATURES)
    return own + n_uavs * n_components if observe_fleet else own


def fleet_state(
    health: np.ndarray, hover: np.ndarray, cruise: np.ndarray, max_distance: float
) -> np.ndarray:
    """(B, N*C + 2) float32: all healths UAV by UAV, then the upcoming hover and cruise."""
    b = health.shape[0]
    out = np.empty((b, health.shape[1] * health.shape[2] + 2), dtype=np.float32)
    out[:, :-2] = health.reshape(b, -1).clip(0.0, 1.0)  # (clipped in float64, as with out=)
    out[:, -2] = np.divide(hover, max_distance)
    out[:, -1] = np.divide(cruise, max_distance)
    return out


def agent_observations(
    health: np.ndarray,
    hover: np.ndarray,
    cruise: np.ndarray,
    max_distance: float,
    observe_fleet: bool,
) -> np.ndarray:
    """(B, N, obs_dim) float32: each UAV's own healths, the upcoming mission, [all healths]."""
    b, n, c = health.shape
    out = np.empty((b, n, agent_obs_dim(n, c, observe_fleet)), dtype=np.float32)
    out[:, :, :c] = health.clip(0.0, 1.0)  # (clipped in float64, as with out=)
    out[:, :, c] = np.divide(hover, max_distance)[:, None]
    out[:, :, c + 1] = np.divide(cruise, max_distance)[:, None]
    if observe_fleet:
        out[:, :, c + 2 :] = out[:, :, :c].reshape(b, 1, n * c)
    return out


@dataclass(frozen=True)
class FleetObservation:
    """What a policy sees before one mission, for a batch of ``B`` fleets.

    Fleets that are done (``active == False``) are frozen: a policy must still return a valid
    row for them (it is validated, then ignored by the simulator).
    """

    health: np.ndarray
    """(B, N, C) observed component healths, clipped to [0, 1] (1 = new, 0 = failed)."""
    hover: np.ndarray
    """(B,) hover distance of the upcoming mission, distance units."""
    cruise: np.ndarray
    """(B,) cruise distance of the upcoming mission, distance units."""
    active: np.ndarray
    """(B,) bool: the fleet is still flying."""
    mission: MissionParams
    """The published mission generator (distance range, cruise-fraction range)."""
    layout: ComponentLayout
    """Which component index is a hover/pusher bearing/coil."""
    degradation: DegradationParams
    """The published degradation model (population ranges), not the per-episode draws."""
    sim: FleetSimulator | None = None
    """The simulator itself: only handed to policies with ``privileged = True``."""

    @property
    def max_distance(self) -> float:
        """Upper end of the mission distance, distance units (scales the centralized state)."""
        return self.mission.max_distance

    @property
    def mean_cruise_fraction(self) -> float:
        """Mean cruise fraction of future missions (the range's midpoint: it is uniform)."""
        return float(np.mean(self.mission.cruise_fraction_range))

    @property
    def batch_size(self) -> int:
        return self.health.shape[0]

    @property
    def n_uavs(self) -> int:
        return self.health.shape[1]

    def state(self) -> np.ndarray:
        """(B, N*C + 2) float32 centralized state, exactly the env's ``state()``."""
        return fleet_state(self.health, self.hover, self.cruise, self.max_distance)


def fleet_observation(sim: FleetSimulator, privileged: bool = False) -> FleetObservation:
    """What a policy sees of ``sim`` before its next mission; the simulator only if privileged."""
    return FleetObservation(
        health=np.clip(sim.health, 0.0, 1.0),
        hover=sim.mission_hover,
        cruise=sim.mission_cruise,
        active=~sim.done,
        mission=sim.mission_params,
        layout=sim.layout,
        degradation=sim.degradation,
        sim=sim if privileged else None,
    )


# -- uav_fleet_v1: fleets with failures, repairs and maintenance (MaintainedFleets) ---------------
AVAILABILITY_FEATURES = (
    "up",
    "missions_until_back",
    "hangar_occupancy",
    "queued_repairs",
    "missions_elapsed",
)
"""The entries after v0's ``C + 2`` in a ``uav_fleet_v1`` agent's observation."""


def maintained_obs_dim(
    n_uavs: int, n_components: int, observe_fleet: bool = False, forecast: int = 0
) -> int:
    """Entries of a ``uav_fleet_v1`` agent's observation: its own ``C + 7`` (v0's ``C + 2``,
    then :data:`AVAILABILITY_FEATURES`), then with ``observe_fleet`` every UAV's healths,
    availability and missions until back (``N (C + 2)``), then the ``forecast`` distances of
    the missions after the upcoming one (``MaintainedFleets.forecast_length``; 0 without a
    demand process)."""
    own = n_components + len(MISSION_FEATURES) + len(AVAILABILITY_FEATURES)
    return own + (n_uavs * (n_components + 2) if observe_fleet else 0) + forecast


def maintained_state_dim(n_uavs: int, n_components: int, forecast: int = 0) -> int:
    """Entries of a ``uav_fleet_v1`` ``state()``: ``N (C + 2) + 5``, then the ``forecast``
    distances (as in :func:`maintained_obs_dim`)."""
    return n_uavs * (n_components + 2) + 5 + forecast


class AvailabilityFeatures(NamedTuple):
    """What the ``uav_fleet_v1`` observations read of a batch's availability, once per step (the
    envs' infos use it too). Every array is new (the caller's)."""

    up: np.ndarray
    """(B, N) bool: the UAV is up."""
    lost: np.ndarray
    """(B, N) bool: the UAV is lost for good."""
    down_for: np.ndarray
    """(B, N) int64: upcoming missions it will miss (0 if up, -1 if lost), as
    :meth:`MaintainedFleets.down_for` gives them."""
    back: np.ndarray
    """(B, N) float64: missions until back ``/ back_scale``, at most 1 (lost: 1)."""
    hangar_occupancy: np.ndarray
    """(B,) int64: UAVs in the hangar (repair or maintenance)."""
    queued_repairs: np.ndarray
    """(B,) int64: failed UAVs waiting for a hangar slot."""
    team: np.ndarray
    """(B, 5) float64: the upcoming hover and cruise distances ``/ max_distance``, the hangar
    occupancy ``/ hangar_capacity``, the queued repairs ``/ N`` and the missions elapsed
    ``/ max_cycles``."""
    forecast: np.ndarray
    """(B, H) float64, ``H = forecast_length`` (0 without a demand process): the forecast
    distances of the missions after the upcoming one (:meth:`MaintainedFleets.forecast`)
    ``/ max_distance``, clipped to [0, 1] (only a noisy forecast can pass ``max_distance``)."""


_STATUSES = np.arange(len(STATUS_NAMES), dtype=np.int8)


def availability_features(sim: MaintainedFleets) -> AvailabilityFeatures:
    """:class:`AvailabilityFeatures` of every fleet of ``sim`` before its next mission, in the
    float64 operations ``FleetParallelEnv`` uses for its batch of one (so the float32
    observations below are its very bits)."""
    status = sim.status
    b, n = status.shape
    params = sim.params
    d = sim.down_for()
    team = np.empty((b, 5))
    team[:, 0], team[:, 1] = sim.upcoming_legs()
    team[:, :2] /= sim.mission_params.max_distance  # (hover / max_distance, cruise / ...)
    team[:, 4] = sim.missions_elapsed
    team[:, 4] /= params.max_cycles  # (the int64 count as float64, divided: as int / int)
    if sim.forecast_length:
        forecast = sim.forecast()
        forecast /= sim.mission_params.max_distance
        np.clip(forecast, 0.0, 1.0, out=forecast)
    else:  # (no call: the hot path of the scenarios without demand stays as it was)
        forecast = np.empty((b, 0))
    if not np.count_nonzero(status):  # everyone up: the general branch's numbers, quicker
        zeros = np.zeros(b, dtype=np.int64)
        team[:, 2:4] = 0.0
        return AvailabilityFeatures(
            up=status == UP,
            lost=np.zeros((b, n), dtype=bool),
            down_for=d,  # (the clocks: 0 outside the hangar)
            back=np.minimum(d / params.back_scale, 1.0)
            if np.count_nonzero(d)
            else np.zeros((b, n)),
            hangar_occupancy=zeros,
            queued_repairs=zeros.copy(),
            team=team,
            forecast=forecast,
        )
    # the counts of each status per fleet in one pass (the same integers as the core's scans)
    if b == 1:  # the single envs' batch of one: one bincount, no (B, N, statuses) temporary
        counts = np.bincount(status[0], minlength=len(STATUS_NAMES))[None, :]
    else:
        counts = np.count_nonzero(status[:, :, None] == _STATUSES, axis=1)
    occupancy = counts[:, REPAIR] + counts[:, MAINTENANCE]
    queued = counts[:, QUEUED]
    team[:, 2] = occupancy / sim.hangar_capacity
    team[:, 3] = queued / n
    back = np.minimum(d / params.back_scale, 1.0)
    if counts[:, LOST].any():
        lost = status == LOST
        back[lost] = 1.0  # lost: d = -1, shown as "never back"
    else:
        lost = np.zeros((b, n), dtype=bool)
    return AvailabilityFeatures(
        up=status == UP,
        lost=lost,
        down_for=d,
        back=back,
        hangar_occupancy=occupancy,
        queued_repairs=queued,
        team=team,
        forecast=forecast,
    )


def maintained_agent_observations(
    sim: MaintainedFleets,
    observe_fleet: bool = False,
    features: AvailabilityFeatures | None = None,
) -> np.ndarray:
    """(B, N, :func:`maintained_obs_dim`) float32: every UAV's ``uav_fleet_v1`` observation,
    bit for bit what ``FleetParallelEnv`` gives each agent (its batch of one): its
    healths clipped to [0, 1], the upcoming hover and cruise ``/ max_distance``, then
    :data:`AVAILABILITY_FEATURES`; with ``observe_fleet`` every UAV's clipped healths (UAV by
    UAV), availability and missions until back; last the ``H`` forecast distances
    (:attr:`AvailabilityFeatures.forecast`; none without a demand process), the same for every
    UAV. ``features``: :func:`availability_features` of ``sim`` if already at hand."""
    f = availability_features(sim) if features is None else features
    b, n = f.up.shape
    c = sim.n_components
    h = f.forecast.shape[1]
    out = np.empty((b, n, maintained_obs_dim(n, c, observe_fleet, h)), np.float32)
    own = out[:, :, :c]
    np.clip(sim.health, 0.0, 1.0, out=own)  # float64 clipped, then stored
    out[:, :, c : c + 2] = f.team[:, None, :2]
    out[:, :, c + 2] = f.up
    out[:, :, c + 3] = f.back
    out[:, :, c + 4 : c + 7] = f.team[:, None, 2:]
    if observe_fleet:
        k = c + 7 + n * c
        out[:, :, c + 7 : k] = own.reshape(b, 1, n * c)
        out[:, :, k : k + n] = out[:, None, :, c + 2]
        out[:, :, k + n : k + 2 * n] = out[:, None, :, c + 3]
    if h:
        out[:, :, out.shape[2] - h :] = f.forecast[:, None, :]
    return out


_STATE_TEAM = np.array([2, 3, 0, 1, 4])
"""The state's order of :attr:`AvailabilityFeatures.team`: occupancy, queued, hover, cruise,
elapsed."""


def maintained_state(
    sim: MaintainedFleets, features: AvailabilityFeatures | None = None
) -> np.ndarray:
    """(B, :func:`maintained_state_dim`) float32: every fleet's ``uav_fleet_v1`` ``state()``
    (the observation of ``uav_fleet/MaintainedFleetAllocation-v0``), bit for bit: all healths
    clipped to [0, 1] UAV by UAV, every UAV's availability, its missions until back, then the
    hangar occupancy, the queued repairs, the upcoming hover and cruise and the missions
    elapsed (normalised as in :class:`AvailabilityFeatures`), last the ``H`` forecast
    distances (none without a demand process)."""
    f = availability_features(sim) if features is None else features
    b, n = f.up.shape
    c = sim.n_components
    h = f.forecast.shape[1]
    out = np.empty((b, maintained_state_dim(n, c, h)), dtype=np.float32)
    out[:, : n * c] = np.clip(sim.health, 0.0, 1.0).reshape(b, n * c)  # clipped in float64
    out[:, n * c : n * (c + 1)] = f.up
    out[:, n * (c + 1) : n * (c + 2)] = f.back
    k = n * (c + 2) + 5
    out[:, n * (c + 2) : k] = f.team[:, _STATE_TEAM]
    if h:
        out[:, k:] = f.forecast
    return out
