"""B fleets on one core (:class:`~uav_fleet_env.core.MaintainedFleets`, any rule set), each slot an
episode stream of its own, seeded and truncated exactly as the single envs do it: the engine of
every batched env, v0's and v1's.

Slot ``j`` keeps a :class:`numpy.random.SeedSequence` root, as ``UAVFleetAllocationEnv`` and
``FleetParallelEnv`` keep one: ``reset(seed=s)`` makes it ``SeedSequence(s + j)`` and plays the
root itself; every later episode of the slot (auto-reset, or a reset without a seed) is the root's
next spawned child. Slot ``j`` therefore plays exactly what a single env plays after
``reset(seed=s + j)`` followed by ``reset()`` calls.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any, Generic, TypeVar

import numpy as np

from ..checks import build_simulator
from ..core import FleetSimulator, MaintainedFleets, MaintenanceOutcome
from ..core.memory import BYTES_PER_COMPONENT, MAX_BATCH_BYTES, check_batch_memory
from ..core.params import check_int, shown

SlotSeeds = int | Sequence[int | np.random.SeedSequence | None] | None
Core = TypeVar("Core", bound=MaintainedFleets)


def check_num_envs(num_envs: Any, name: str = "num_envs") -> int:
    """An integer >= 1 (an integral float such as 4.0 counts), as the envs check ``n_uavs``:
    ``TypeError`` for a bool, a string, None or another non-number, else ``ValueError``."""
    return check_int(name, num_envs)


def slot_seeds(seed: SlotSeeds, n: int) -> list[int | np.random.SeedSequence | None]:
    """Per-slot seeds: ``s`` -> ``[s, s + 1, ...]``, a list as given (ints, ``SeedSequence``s or
    None), None -> all None."""
    if seed is None:
        return [None] * n
    if isinstance(seed, int | np.integer) and not isinstance(seed, bool):
        return [int(seed) + j for j in range(n)]
    if isinstance(seed, str | bytes) or not isinstance(seed, Sequence | np.ndarray):
        raise TypeError(f"seed must be an int, a list of {n} ints/None, or None; got {seed!r}")
    seeds = list(seed)
    if len(seeds) != n:
        raise ValueError(f"seed is a list of {len(seeds)} seeds; expected one per slot ({n})")
    for j, s in enumerate(seeds):
        if isinstance(s, np.random.SeedSequence) or s is None:
            continue
        if isinstance(s, bool) or not isinstance(s, int | np.integer):
            raise TypeError(f"seed[{j}]={s!r} must be an int, a SeedSequence or None")
        if s < 0:
            raise ValueError(f"seed[{j}]={s!r} must be >= 0")
    return [s if s is None or isinstance(s, np.random.SeedSequence) else int(s) for s in seeds]


class FleetBatch(Generic[Core]):
    """Seeding and stepping of ``num_envs`` fleets on one core ``sim`` (a
    :class:`~uav_fleet_env.core.MaintainedFleets` of any rule set, v0's :class:`FleetSimulator`
    included; not reset yet), seeded as the single envs seed theirs (the module docstring). The
    core truncates and terminates the episodes itself; :func:`v0_fleets` builds v0's."""

    def __init__(self, num_envs: int, sim: Core) -> None:
        self.num_envs = check_num_envs(num_envs)
        self.sim: Core = sim
        self.n_uavs = sim.n_uavs
        self.max_cycles: int = sim.params.max_cycles
        self.started = False
        self._roots: list[np.random.SeedSequence | None] = [None] * self.num_envs

    def _episode(self, j: int, seed: int | np.random.SeedSequence | None) -> np.random.SeedSequence:
        # The single envs' rule (FleetParallelEnv.reset), slot by slot: a seed (or the first
        # reset) makes a new root, whose first episode is the root itself; later episodes are its
        # next children.
        root = self._roots[j]
        if isinstance(seed, np.random.SeedSequence):
            root = self._roots[j] = seed
        elif seed is not None or root is None:
            root = self._roots[j] = np.random.SeedSequence(seed)
        return root if root.n_children_spawned == 0 else root.spawn(1)[0]

    def reset(self, seed: SlotSeeds = None, mask: np.ndarray | None = None) -> np.ndarray:
        """Start new episodes in every slot (or those in ``mask``); return the slots reset."""
        seeds = slot_seeds(seed, self.num_envs)
        if mask is None:
            self.sim.reset([self._episode(j, s) for j, s in enumerate(seeds)])
            self.started = True
            return np.arange(self.num_envs)
        if not self.started:
            raise RuntimeError("a partial reset (reset_mask) needs a full reset() first")
        idx = np.flatnonzero(mask)
        slots = idx.tolist()
        self.sim.reset_fleets(slots, [self._episode(j, seeds[j]) for j in slots])
        return idx

    def reset_slots(self, idx: np.ndarray, seeds: SlotSeeds = None) -> None:
        """Auto-reset: the next episode of each slot's own stream, as a single env's ``reset()``
        (or of ``seeds``, one per slot of ``idx``)."""
        slots = idx.tolist()
        given = slot_seeds(seeds, len(slots))
        self.sim.reset_fleets(
            slots, [self._episode(j, s) for j, s in zip(slots, given, strict=True)]
        )

    @property
    def num_moves(self) -> np.ndarray:
        """(B,) missions of each slot's current episode (a new array)."""
        if not self.started:
            return np.zeros(self.num_envs, dtype=np.int64)
        return self.sim.missions_elapsed.copy()

    def step(self, action: Any) -> tuple[MaintenanceOutcome, np.ndarray, np.ndarray]:
        """Fly one mission in every slot with ``action``: the allocation (B, N), or ``(weights,
        requests)``, each (B, N), where the rule set has maintenance. Returns (outcome,
        terminated (B,), truncated (B,)) of the slots' episodes (slots already done stay
        frozen: their flags stay up)."""
        out = self.sim.step(*action) if isinstance(action, tuple) else self.sim.step(action)
        terminated = self.sim.terminated.copy()
        return out, terminated, self.sim.truncated & ~terminated

    def state_dict(self) -> dict:
        """The batch mid-episode, for an exact resume (the slots' seed roots are not kept: a
        caller that resumes passes the seeds of the episodes it starts)."""
        return self.sim.state_dict()

    def load_state_dict(self, state: dict) -> None:
        self.sim.load_state_dict(state)
        self.started = True


def v0_fleets(num_envs: int, n_uavs: int, **fleet: Any) -> FleetBatch[FleetSimulator]:
    """``num_envs`` fleets of ``uav_fleet_v0`` (``fleet``: the arguments of
    :func:`~uav_fleet_env.checks.build_simulator`), their memory checked first."""
    b = check_num_envs(num_envs)
    sim = build_simulator(n_uavs, **fleet)
    check_batch_memory(b, sim.n_uavs, sim.n_components)
    return FleetBatch(b, sim)


def check_fleets_fit(count: int, sim: MaintainedFleets, name: str, extra: int = 0) -> None:
    """Refuse ``name=count`` fleets like ``sim`` (each with ``extra`` bytes of its views) beyond
    ``MAX_BATCH_BYTES``, before any of them is allocated: the estimate of
    :meth:`MaintainedFleets.reset`."""
    n, c = sim.n_uavs, sim.n_components
    per_fleet = n * c * BYTES_PER_COMPONENT + sim.extra_bytes(n, c) + extra
    fit = MAX_BATCH_BYTES // per_fleet
    if count > fit:
        raise ValueError(
            f"{name}={shown(count)} is more than the {fit} fleets of {n} UAVs that fit in "
            f"MAX_BATCH_BYTES = {MAX_BATCH_BYTES / 2**30:.4g} GiB (about {per_fleet} bytes per "
            "fleet); step fewer fleets at once"
        )
