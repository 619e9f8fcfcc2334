"""Random streams of an episode, independent of the actions taken in it.

An episode seed spawns three generators: the initial fleet and its hidden parameters, the mission
sequence, and the wear noise. Each mission consumes a fixed amount of each stream whatever the
allocation, so every policy run on the same episode seed meets the same fleet, the same missions
and the same noise (common random numbers for paired evaluation).

Draws are buffered in chunks for speed; numpy generators yield the same sequence whether a
block is drawn at once or in pieces, so the chunk size never changes results.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from .params import ComponentLayout, DegradationParams, MissionParams

SeedLike = int | np.random.SeedSequence | None
CHUNK = 16
"""Missions buffered per refill (a refill is two generator calls per episode slot: fewer,
larger refills take the per-call cost off the hot path of small batches)."""


def episode_seeds(seed: int, n_episodes: int) -> list[int]:
    """``n_episodes`` distinct 32-bit episode seeds derived from one ``seed``.

    Episode ``j`` of an evaluation with ``seed`` is exactly ``env.reset(seed=episode_seeds(seed,
    n)[j])``.
    """
    if n_episodes < 1:
        raise ValueError(f"n_episodes={n_episodes} must be >= 1")
    return [int(s) for s in np.random.SeedSequence(seed).generate_state(n_episodes)]


def spawn_streams(seed: SeedLike) -> tuple[np.random.Generator, ...]:
    """(fleet, mission, noise) generators of one episode."""
    ss = seed if isinstance(seed, np.random.SeedSequence) else np.random.SeedSequence(seed)
    return tuple(np.random.Generator(np.random.PCG64(s)) for s in ss.spawn(3))


def draw_fleet(
    rng: np.random.Generator, n_uavs: int, layout: ComponentLayout, params: DegradationParams
) -> dict[str, np.ndarray]:
    """Initial health and hidden parameters of one fleet, each ``(n_uavs, n_components)``."""
    return {k: v[0].copy() for k, v in draw_fleets([rng], n_uavs, layout, params).items()}


def draw_fleets(
    rngs: Sequence[np.random.Generator],
    n_uavs: int,
    layout: ComponentLayout,
    params: DegradationParams,
) -> dict[str, np.ndarray]:
    """:func:`draw_fleet` of each generator, stacked: each ``(len(rngs), n_uavs, n_components)``.

    Every fleet is drawn from its own generator, in the same order; the arithmetic on the draws
    is elementwise (or per UAV), so doing it for all fleets at once gives the same numbers."""
    shape = (n_uavs, layout.n_components)
    lo, hi = params.initial_health_range
    if params.initial_health_scheme == "sparse":
        alpha = np.full(layout.n_components, params.sparse_concentration)
        draws = _stack([rng.dirichlet(alpha, size=n_uavs) for rng in rngs])
        health = 1.0 - params.sparse_depth * draws
    else:
        health = _stack([rng.uniform(lo, hi, size=shape) for rng in rngs])
        if params.initial_health_scheme == "normalised":
            health *= params.initial_health_mean / health.mean(axis=-1, keepdims=True)
            np.minimum(health, 1.0, out=health)
    threshold = _stack([rng.uniform(*params.onset_threshold_range, size=shape) for rng in rngs])
    u = _stack([rng.random(shape) for rng in rngs])
    b_lo, b_hi = params.bearing_severity_range
    c_lo, c_hi = params.coil_severity_range
    severity = np.where(layout.is_bearing, b_lo + (b_hi - b_lo) * u, c_lo + (c_hi - c_lo) * u)
    return {
        "health": health,
        "factor": np.full(health.shape, params.initial_factor),
        "threshold": threshold,
        "severity": severity,
    }


def _stack(arrays: list[np.ndarray]) -> np.ndarray:
    """``np.stack(arrays)``; a view of the only array when there is one (new draws either way)."""
    return arrays[0][None] if len(arrays) == 1 else np.stack(arrays)


class MissionNoiseStreams:
    """Per-episode mission and noise streams for a batch of episodes stepped in lockstep."""

    def __init__(
        self,
        generators: Sequence[tuple[np.random.Generator, np.random.Generator]],
        noise_shape: tuple[int, ...],
        mission: MissionParams,
    ) -> None:
        self._gens = list(generators)
        self._noise_shape = noise_shape
        self._mission = mission
        b = len(self._gens)
        self._chunk = CHUNK  # read once: a test changes CHUNK to show it changes nothing
        self._uniform = np.empty((b, self._chunk, 2))
        # float32 noise: 30 % faster to draw, and z needs no more precision than that.
        self._noise = np.empty((b, self._chunk, *noise_shape), dtype=np.float32)
        self._pos = self._chunk

    def _refill(self) -> None:
        # Drawn straight into the buffers: the same numbers as drawing and copying them.
        for i, (m_rng, n_rng) in enumerate(self._gens):
            m_rng.random(out=self._uniform[i])
            n_rng.standard_normal(dtype=np.float32, out=self._noise[i])
        self._pos = 0
        # (B, chunk) each: the missions of the whole chunk at once (elementwise, so the same
        # numbers as one mission at a time)
        self._set_missions()

    def _set_missions(self) -> None:
        self._distance, self._fraction = self._mission_from_uniform(self._uniform)
        self._set_legs()

    def _set_legs(self) -> None:
        self._hover, self._cruise = (_readonly(x) for x in _legs(self._distance, self._fraction))

    def replace(
        self, i: int, mission_rng: np.random.Generator, noise_rng: np.random.Generator
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Give episode slot ``i`` new streams (auto-reset); return its first mission.

        The first draw is the new episode's upcoming mission and the slot's unread buffer is
        refilled with the draws after it, so the slot continues exactly as a fresh episode.
        """
        d, p, z = self.replace_many([i], [(mission_rng, noise_rng)])
        return d[0], p[0], z[0]

    def replace_many(
        self,
        slots: Sequence[int] | np.ndarray,
        generators: Sequence[tuple[np.random.Generator, np.random.Generator]],
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """:meth:`replace` for several distinct slots at once (each drawn from its own new
        generators); return their first missions, ``(len(slots),)``, ``(len(slots),)`` and
        ``(len(slots), *noise_shape)``."""
        rest = self._chunk - self._pos
        u = np.empty((len(slots), 1 + rest, 2))
        z = np.empty((len(slots), 1 + rest, *self._noise_shape), dtype=np.float32)
        for j, (i, (mission_rng, noise_rng)) in enumerate(zip(slots, generators, strict=True)):
            self._gens[i] = (mission_rng, noise_rng)
            mission_rng.random(out=u[j])  # drawn in place: the same numbers
            noise_rng.standard_normal(dtype=np.float32, out=z[j])
        distance, fraction = self._mission_from_uniform(u)
        if rest:
            idx, k = np.asarray(slots), self._pos
            self._uniform[idx, k:] = u[:, 1:]
            self._noise[idx, k:] = z[:, 1:]
            self._distance[idx, k:] = distance[:, 1:]
            self._fraction[idx, k:] = fraction[:, 1:]
            self._set_legs()
        return distance[:, 0], fraction[:, 0], z[:, 0]

    def _mission_from_uniform(self, u: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        m = self._mission
        distance = m.min_distance + (m.max_distance - m.min_distance) * u[..., 0]
        p_lo, p_hi = m.cruise_fraction_range
        return distance, p_lo + (p_hi - p_lo) * u[..., 1]

    def state_dict(self) -> dict:
        """Everything needed to continue the streams exactly (generator states and buffers)."""
        return {
            "generators": [(m.bit_generator.state, n.bit_generator.state) for m, n in self._gens],
            "uniform": self._uniform.copy(),
            "noise": self._noise.copy(),
            "pos": self._pos,
        }

    def load_state_dict(self, state: dict) -> None:
        for (m, n), (ms, ns) in zip(self._gens, state["generators"], strict=True):
            m.bit_generator.state, n.bit_generator.state = ms, ns
        if np.shape(state["noise"]) != self._noise.shape:
            raise ValueError(
                f"stream state buffers {np.shape(state['noise'])[1]} missions, these streams "
                f"{self._chunk}: it was saved by another version of the simulator"
            )
        self._uniform[...] = state["uniform"]
        self._noise[...] = state["noise"]
        self._pos = int(state["pos"])
        self._set_missions()

    def next(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(distance (B,), cruise_fraction (B,), noise (B, *noise_shape)) of the next mission."""
        if self._pos == self._chunk:
            self._refill()
        k = self._pos
        self._pos += 1
        return self._distance[:, k], self._fraction[:, k], self._noise[:, k]

    def legs(self) -> tuple[np.ndarray, np.ndarray]:
        """(hover (B,), cruise (B,)) distances of the mission :meth:`next` returned last:
        ``distance * (1 - cruise_fraction)`` and ``distance * cruise_fraction``, computed with the
        chunk (views of read-only arrays)."""
        k = self._pos - 1
        return self._hover[:, k], self._cruise[:, k]


def _legs(distance: np.ndarray, fraction: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Hover and cruise distances of missions: the one formula the simulator uses."""
    return distance * (1.0 - fraction), distance * fraction


def _readonly(a: np.ndarray) -> np.ndarray:
    a.flags.writeable = False
    return a
