"""B fleets on one :class:`~uav_fleet_env.core.FleetSimulator`, each slot an episode stream of its
own, seeded and truncated exactly as the single envs do it: the engine of both batched envs.

Slot ``j`` keeps a :class:`numpy.random.SeedSequence` root, as ``UAVFleetAllocationEnv`` and
``UAVFleetParallelEnv`` keep one: ``reset(seed=s)`` makes it ``SeedSequence(s + j)`` and plays the
root itself; every later episode of the slot (auto-reset, or a reset without a seed) is the root's
next spawned child. Slot ``j`` therefore plays exactly what a single env plays after
``reset(seed=s + j)`` followed by ``reset()`` calls.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np

from ..checks import build_simulator
from ..core import FleetSimulator, MaintenanceOutcome
from ..core.memory import check_batch_memory
from ..core.params import check_int
from ..observation import FleetObservation, fleet_observation

SlotSeeds = int | Sequence[int | np.random.SeedSequence | None] | None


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


class SlotEpisodes:
    """The episode streams of ``num_envs`` slots on one batched core ``sim`` (its ``reset(seeds)``
    and ``reset_fleets(slots, seeds)``), seeded as the single envs seed theirs (see the module
    docstring): :class:`FleetBatch`'s and ``MaintainedFleetBatch``'s seeding and resets. A
    subclass sets ``sim`` and calls ``__init__`` with ``num_envs`` checked (:func:`check_num_envs`)
    and its memory too (this allocates per slot); :meth:`_restarted` hears of the slots that start
    a new episode."""

    sim: Any

    def __init__(self, num_envs: int) -> None:
        self.num_envs = num_envs
        self.started = False
        self._roots: list[np.random.SeedSequence | None] = [None] * self.num_envs

    def _restarted(self, idx: np.ndarray | None) -> None:
        """Slots ``idx`` (every slot if None) just started a new episode."""

    def _episode(self, j: int, seed: int | np.random.SeedSequence | None) -> np.random.SeedSequence:
        # The single envs' rule (FleetAgents._next_episode), slot by slot: a seed (or the first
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
            self._restarted(None)
            self.started = True
            return np.arange(self.num_envs)
        if not self.started:
            raise RuntimeError("a partial reset (reset_mask) needs a full reset() first")
        idx = np.flatnonzero(mask)
        slots = idx.tolist()
        self.sim.reset_fleets(slots, [self._episode(j, seeds[j]) for j in slots])
        self._restarted(idx)
        return idx

    def reset_slots(self, idx: np.ndarray, seeds: SlotSeeds = None) -> None:
        """Auto-reset: the next episode of each slot's own stream, as a single env's ``reset()``
        (or of ``seeds``, one per slot of ``idx``)."""
        slots = idx.tolist()
        given = slot_seeds(seeds, len(slots))
        self.sim.reset_fleets(
            slots, [self._episode(j, s) for j, s in zip(slots, given, strict=True)]
        )
        self._restarted(idx)


class FleetBatch(SlotEpisodes):
    """Seeding, stepping and truncation of ``num_envs`` fleets (see the module docstring)."""

    def __init__(self, num_envs: int, n_uavs: int, **fleet: Any) -> None:
        """``fleet``: the arguments of :func:`~uav_fleet_env.checks.build_simulator`."""
        b = check_num_envs(num_envs)
        self.sim: FleetSimulator = build_simulator(n_uavs, **fleet)
        self.max_cycles: int = self.sim.params.max_cycles
        self.n_uavs = self.sim.n_uavs
        check_batch_memory(b, self.n_uavs, self.sim.n_components)
        self.num_moves = np.zeros(b, dtype=np.int64)
        super().__init__(b)

    def _restarted(self, idx: np.ndarray | None) -> None:
        if idx is None:
            self.num_moves[:] = 0
        else:
            self.num_moves[idx] = 0

    def observation(self, privileged: bool = False) -> FleetObservation:
        """What a policy sees of every fleet before the next mission (:class:`FleetObservation`);
        the simulator itself only if ``privileged``."""
        return fleet_observation(self.sim, privileged)

    def state_dict(self) -> dict:
        """The batch mid-episode, for an exact resume (the slots' seed roots are not kept: a
        caller that resumes passes the seeds of the episodes it starts)."""
        return {**self.sim.state_dict(), "num_moves": self.num_moves.copy()}

    def load_state_dict(self, state: dict) -> None:
        self.sim.load_state_dict(state)
        self.num_moves = np.array(state["num_moves"], dtype=np.int64)
        self.started = True

    def step(self, allocation: np.ndarray) -> tuple[MaintenanceOutcome, np.ndarray, np.ndarray]:
        """Fly one mission in every slot: (outcome, terminated (B,), truncated (B,)) of this
        mission (a failure, or ``max_cycles`` missions)."""
        out = self.sim.step(allocation)
        self.num_moves += 1
        return out, out.terminated.copy(), out.truncated.copy()
