"""A batch of UAV fleets stepped in lockstep, one mission per call: the engine under every API.

The PettingZoo env, the centralized Gymnasium view, the baselines harness and the trainers all
drive :class:`FleetSimulator`; a single env is a batch of one. Arrays are shaped
``(batch, n_uavs, n_components)``.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from .dynamics import integrate_mission
from .params import ComponentLayout, DegradationParams, MissionParams, check_int, coerce
from .streams import (
    MissionNoiseStreams,
    SeedLike,
    _legs,
    _readonly,
    draw_fleet,
    draw_fleets,
    spawn_streams,
)

MAX_FLEET_BYTES = 2 * 1024**3
"""Memory one fleet (one episode slot) may need: larger fleets are refused with a ``ValueError``
naming ``n_uavs`` instead of allocating until the process is killed (``n_uavs=10**9``)."""

MAX_BATCH_BYTES = 8 * 1024**3
"""Memory a whole batch of fleets may need (a third of these machines): ``reset`` with more
episodes than fit is refused naming the batch size, before any is drawn."""

BYTES_PER_COMPONENT = 400
"""Peak memory of a reset or a mission per component of a fleet, measured: its state and hidden
parameters (6 float64), its wear moments (2 float64), the noise buffer (16 missions of 2
float32) and one mission's temporaries (the failing mission's, which hold the most)."""


def fleet_bytes(n_uavs: int, n_components: int) -> int:
    """Estimated peak memory of one fleet of a :class:`FleetSimulator` (exact Python ints)."""
    return int(n_uavs) * int(n_components) * BYTES_PER_COMPONENT


def _show(n: int, scale: int = 1) -> str:
    # The counts are Python ints of any size: beyond float64, or too long for str().
    if n.bit_length() >= 1000:
        return f"2**{n.bit_length() - 1 - (scale.bit_length() - 1)}"
    return str(n) if scale == 1 else f"{n / scale:.4g}"


def check_batch_memory(n_fleets: int, n_uavs: int, n_components: int) -> None:
    """Refuse a batch of ``n_fleets`` fleets beyond ``MAX_BATCH_BYTES`` (a ``ValueError`` saying
    how much it would need), before anything of that size is allocated."""
    need = n_fleets * fleet_bytes(n_uavs, n_components)
    if need > MAX_BATCH_BYTES:
        raise ValueError(
            f"a batch of {n_fleets} fleets of {n_uavs} UAVs needs about "
            f"{need / 1024**3:.4g} GiB, above MAX_BATCH_BYTES = "
            f"{MAX_BATCH_BYTES / 1024**3:.4g} GiB; step fewer fleets at once"
        )


def check_fleet_memory(n_uavs: int, n_components: int, extra: int = 0, why: str = "") -> None:
    """Refuse a fleet whose estimated memory (plus ``extra`` bytes) exceeds ``MAX_FLEET_BYTES``."""
    need = fleet_bytes(n_uavs, n_components) + extra
    if need > MAX_FLEET_BYTES:
        raise ValueError(
            f"n_uavs={_show(n_uavs)} with {_show(n_components)} components per UAV "
            f"(2 n_hover_motors + 2) needs about {_show(need, 2**30)} GiB per fleet{why}, above "
            f"the limit MAX_FLEET_BYTES = {MAX_FLEET_BYTES / 2**30:.4g} GiB"
        )


def _no_failure(shape: tuple[int, int]) -> np.ndarray:
    """``np.full(shape, -1)``, faster."""
    a = np.empty(shape, dtype=int)
    a.fill(-1)
    return a


@dataclass
class MissionOutcome:
    """What one mission did to each fleet of the batch."""

    reward: np.ndarray
    """(B,) mission distance if the mission completed, else 0 (also 0 for fleets already done)."""
    failed: np.ndarray
    """(B,) bool: some component ended the mission below 0 (the episode terminates)."""
    distance: np.ndarray
    """(B,) the mission's total distance D."""
    cruise_fraction: np.ndarray
    """(B,) the mission's cruise fraction p."""
    hover: np.ndarray
    """(B, N) hover distance each UAV flew."""
    cruise: np.ndarray
    """(B, N) cruise distance each UAV flew."""
    failed_component: np.ndarray
    """(B, N) int: index of the component of that UAV that crossed 0 first this mission, or -1."""
    first_failure: np.ndarray
    """(B, 2) int: (uav, component) that crossed 0 first in the fleet this mission, or (-1, -1)."""


class FleetSimulator:
    """B independent fleets of ``n_uavs`` UAVs.

    Each fleet ``b`` is an episode with its own seed; its initial state, hidden parameters,
    missions and wear noise never depend on the allocations (see :mod:`.streams`). Fleets that
    have failed stay frozen: further missions wear nothing and pay nothing.
    """

    def __init__(
        self,
        n_uavs: int,
        degradation: DegradationParams | dict | None = None,
        mission: MissionParams | dict | None = None,
        layout: ComponentLayout | dict | None = None,
    ) -> None:
        self.n_uavs = check_int("n_uavs", n_uavs)
        self.degradation: DegradationParams = coerce(DegradationParams, degradation, "degradation")
        self.mission_params: MissionParams = coerce(MissionParams, mission, "mission")
        self.layout: ComponentLayout = coerce(ComponentLayout, layout, "layout")
        self.max_cycles: int = 1000
        """The horizon the views truncate episodes at (v0's default 1000;
        ``uav_fleet_env.checks.build_simulator`` sets it); the simulator itself runs an episode
        until its first failure."""
        check_fleet_memory(self.n_uavs, self.layout.n_components)
        d = self.degradation
        bearing = self.layout.is_bearing
        b_mu, b_var = d.bearing_wear_moments
        c_mu, c_var = d.coil_wear_moments
        self._wear_mean = d.wear_scale * np.where(bearing, b_mu, c_mu)
        self._wear_var = d.wear_scale**2 * np.where(bearing, b_var, c_var)
        self._log_pre_growth = float(np.log(d.pre_onset_growth))
        self._is_hover = self.layout.is_hover
        self._wear_full: tuple[np.ndarray, np.ndarray] = (self._wear_mean, self._wear_var)
        self._streams: MissionNoiseStreams | None = None

    @property
    def n_components(self) -> int:
        return self.layout.n_components

    @property
    def batch_size(self) -> int:
        return 0 if self._streams is None else self.health.shape[0]

    def reset(self, seeds: Sequence[SeedLike]) -> None:
        """Start one episode per seed (``None`` draws fresh OS entropy)."""
        if len(seeds) < 1:
            raise ValueError("reset needs at least one episode seed")
        check_batch_memory(len(seeds), self.n_uavs, self.n_components)
        fleet, gens = self._draw_episodes(seeds)
        self.health = fleet["health"]
        self.factor = fleet["factor"]
        self.threshold = fleet["threshold"]
        self.severity = fleet["severity"]
        self._log_severity = np.log(self.severity)
        self.initial_health = self.health.copy()
        if self._wear_full[0].shape != self.health.shape:
            # The wear moments spelt out for every component of the batch (read-only): the same
            # numbers, and numpy multiplies arrays of one shape faster than it broadcasts.
            mean, var = (
                _readonly(np.broadcast_to(x, self.health.shape).copy())
                for x in (self._wear_mean, self._wear_var)
            )
            self._wear_full = mean, var
        self.done = np.zeros(len(seeds), dtype=bool)
        self.missions_flown = np.zeros(len(seeds), dtype=np.int64)
        """(B,) missions flown, the failing one included (the paper's count)."""
        self.missions_completed = np.zeros(len(seeds), dtype=np.int64)
        """(B,) missions completed successfully."""
        self._streams = MissionNoiseStreams(
            gens, (self.n_uavs, self.n_components, 2), self.mission_params
        )
        self._draw_mission()

    def _draw_episodes(
        self, seeds: Sequence[SeedLike]
    ) -> tuple[dict[str, np.ndarray], list[tuple[np.random.Generator, np.random.Generator]]]:
        """The initial fleets (stacked) and the (mission, noise) generators of new episodes."""
        fleet_rngs, gens = [], []
        for seed in seeds:
            fleet_rng, mission_rng, noise_rng = spawn_streams(seed)
            fleet_rngs.append(fleet_rng)
            gens.append((mission_rng, noise_rng))
        return draw_fleets(fleet_rngs, self.n_uavs, self.layout, self.degradation), gens

    def reset_fleets(self, indices: Sequence[int], seeds: Sequence[SeedLike]) -> None:
        """Start new episodes in some slots of the batch only (auto-reset for trainers).

        Slot ``indices[k]`` then runs exactly the episode that ``reset([seeds[k]])`` would.
        """
        if self._streams is None:
            raise RuntimeError("reset_fleets() called before reset()")
        if len(indices) != len(seeds):
            raise ValueError(f"{len(indices)} indices but {len(seeds)} seeds")
        idx = np.asarray(indices)
        if (
            idx.ndim == 1
            and idx.dtype.kind in "iu"
            and np.count_nonzero((idx >= 0) & (idx < len(self.done))) == idx.size
            and len(set(idx.tolist())) == idx.size
        ):
            if idx.size:
                self._reset_slots(idx, seeds)
            return
        # Repeated, negative or invalid indices: slot by slot, in the order given.
        for i, seed in zip(indices, seeds, strict=True):
            fleet_rng, mission_rng, noise_rng = spawn_streams(seed)
            fleet = draw_fleet(fleet_rng, self.n_uavs, self.layout, self.degradation)
            for name in ("health", "factor", "threshold", "severity"):
                getattr(self, name)[i] = fleet[name]
            self._log_severity[i] = np.log(fleet["severity"])
            self.initial_health[i] = fleet["health"]
            self.done[i] = False
            self.missions_flown[i] = 0
            self.missions_completed[i] = 0
            # The slot's upcoming mission must come from its new stream as well.
            d, p, z = self._streams.replace(i, mission_rng, noise_rng)
            self.mission_distance[i], self.cruise_fraction[i], self._noise[i] = d, p, z
            self._set_legs()

    def _reset_slots(self, idx: np.ndarray, seeds: Sequence[SeedLike]) -> None:
        """New episodes in the distinct slots ``idx``: each drawn from its own streams, then
        written into the batch with one indexed assignment per array."""
        assert self._streams is not None
        fleet, gens = self._draw_episodes(seeds)
        for name in ("health", "factor", "threshold", "severity"):
            getattr(self, name)[idx] = fleet[name]
        self._log_severity[idx] = np.log(fleet["severity"])
        self.initial_health[idx] = fleet["health"]
        self.done[idx] = False
        self.missions_flown[idx] = 0
        self.missions_completed[idx] = 0
        # The slots' upcoming missions must come from their new streams as well.
        d, p, z = self._streams.replace_many(idx, gens)
        self.mission_distance[idx], self.cruise_fraction[idx], self._noise[idx] = d, p, z
        self._set_legs()

    _STATE_ARRAYS = (
        "health", "factor", "threshold", "severity", "initial_health", "done", "missions_flown",
        "missions_completed", "mission_distance", "cruise_fraction", "_noise",
    )  # fmt: skip

    def state_dict(self) -> dict:
        """The whole batch state (numpy arrays and generator states) for exact resumption."""
        if self._streams is None:
            raise RuntimeError("state_dict() called before reset()")
        state: dict = {k.lstrip("_"): np.array(getattr(self, k)) for k in self._STATE_ARRAYS}
        state["streams"] = self._streams.state_dict()
        return state

    def load_state_dict(self, state: dict) -> None:
        """Restore :meth:`state_dict` output into a simulator of the same configuration."""
        b = len(state["done"])
        shape = np.shape(state["health"])
        if shape[1:] != (self.n_uavs, self.n_components):
            raise ValueError(
                f"state is for fleets of shape {shape[1:]}, this simulator has "
                f"({self.n_uavs}, {self.n_components})"
            )
        self.reset([0] * b)  # allocates buffers and generators of the right shape
        for k in self._STATE_ARRAYS:
            setattr(self, k, np.array(state[k.lstrip("_")]))
        self._log_severity = np.log(self.severity)
        assert self._streams is not None
        self._streams.load_state_dict(state["streams"])
        self._set_legs()

    def _draw_mission(self) -> None:
        assert self._streams is not None
        self.mission_distance, self.cruise_fraction, self._noise = self._streams.next()
        self._hover, self._cruise = self._streams.legs()

    def _set_legs(self) -> None:
        # After mission_distance or cruise_fraction were written (the streams' formula).
        self._hover, self._cruise = (
            _readonly(x) for x in _legs(self.mission_distance, self.cruise_fraction)
        )

    def upcoming_legs(self) -> tuple[np.ndarray, np.ndarray]:
        """``(mission_hover, mission_cruise)`` as read-only arrays, computed with the missions
        (the properties compute new, writable arrays at every call)."""
        return self._hover, self._cruise

    @property
    def mission_hover(self) -> np.ndarray:
        """(B,) hover distance of the upcoming mission (a new array)."""
        return _legs(self.mission_distance, self.cruise_fraction)[0]

    @property
    def mission_cruise(self) -> np.ndarray:
        """(B,) cruise distance of the upcoming mission (a new array)."""
        return _legs(self.mission_distance, self.cruise_fraction)[1]

    def step(self, allocation: np.ndarray) -> MissionOutcome:
        """Fly the upcoming mission of every fleet with ``allocation`` (B, N) on the simplex.

        The allocation is trusted here (the public APIs validate it); fleets already done are
        not flown.
        """
        if self._streams is None:
            raise RuntimeError("step() called before reset()")
        done = self.done
        b = len(done)
        any_done = np.count_nonzero(done)
        share = allocation * ~done[:, None] if any_done else allocation
        hover = share * self._hover[:, None]
        cruise = share * self._cruise[:, None]
        flown = np.where(self._is_hover, hover[..., None], cruise[..., None])
        start = self.health
        health, factor, progress = integrate_mission(
            start,
            self.factor,
            self.threshold,
            self._log_severity,
            flown,
            self._noise,
            self._wear_full[0],
            self._wear_full[1],
            self._log_pre_growth,
        )
        self.health, self.factor = health, factor
        below = health < 0
        if any_done or np.count_nonzero(below):
            active = ~done
            failed = active & below.any(axis=(1, 2))
            first, fleet_first = self._attribute_failures(progress)
            completed = active & ~failed
            reward = np.where(completed, self.mission_distance, 0.0)
            self.missions_flown += active
            self.missions_completed += completed
            self.done = done | failed
        else:  # every fleet flew and completed the mission: nothing crossed 0 (progress is inf)
            failed = np.zeros(b, dtype=bool)
            first, fleet_first = _no_failure((b, self.n_uavs)), _no_failure((b, 2))
            reward = self.mission_distance.copy()
            self.missions_flown += 1
            self.missions_completed += 1
            self.done = done.copy()
        outcome = MissionOutcome(
            reward=reward,
            failed=failed,
            distance=self.mission_distance,
            cruise_fraction=self.cruise_fraction,
            hover=hover,
            cruise=cruise,
            failed_component=first,
            first_failure=fleet_first,
        )
        self._draw_mission()
        return outcome

    def _attribute_failures(self, progress: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Order zero crossings on the mission's timeline (see ``MissionParams.segment_order``).

        Fleets are independent rows: only those with a crossing are looked at."""
        crossed = np.isfinite(progress)
        b = progress.shape[0]
        per_uav, fleet = _no_failure((b, self.n_uavs)), _no_failure((b, 2))
        rows = np.flatnonzero(crossed) // (self.n_uavs * self.n_components)  # sorted
        if not rows.size:
            return per_uav, fleet
        first = np.empty(rows.size, dtype=bool)
        first[0] = True
        np.not_equal(rows[1:], rows[:-1], out=first[1:])
        rows = rows[first]  # each fleet once
        progress, crossed = progress[rows], crossed[rows]
        if self.mission_params.segment_order == "hover_first":
            p = self.cruise_fraction[rows][:, None, None]
            when = np.where(self._is_hover, (1.0 - p) * progress, (1.0 - p) + p * progress)
        else:
            when = progress
        per_uav[rows] = np.where(crossed.any(axis=2), when.argmin(axis=2), -1)
        flat = when.reshape(len(rows), -1).argmin(axis=1)
        fleet[rows, 0], fleet[rows, 1] = flat // self.n_components, flat % self.n_components
        return per_uav, fleet

    def hidden_state(self) -> dict[str, np.ndarray]:
        """Privileged view (for the oracle and analysis only): hidden parameters, (B, N, C)."""
        return {
            "threshold": self.threshold,
            "severity": self.severity,
            "factor": self.factor,
            "wear_mean": np.broadcast_to(self._wear_mean, self.health.shape),
            "pre_onset_growth": np.full(self.health.shape, self.degradation.pre_onset_growth),
        }
