"""The allocation-policy interface: :class:`Policy`, and :class:`StatePolicy` for trained agents.

A policy sees a batch of ``B`` fleets of ``N`` UAVs with ``C`` components each and returns one
allocation per fleet, ``(B, N)`` on the simplex (non-negative, each row summing to 1): UAV ``i``
of fleet ``b`` flies ``a[b, i]`` of the upcoming mission's hover and cruise distance.
:func:`normalise_shares` is how the policies turn non-negative share weights into such rows.

A trained allocator plugs in through :class:`StatePolicy`, which builds the centralized state
(:func:`uav_fleet_env.observation.fleet_state`) and calls a function ``(B, obs_dim) -> (B, N)``.
The named policies are in :mod:`baselines.registry`.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from collections.abc import Callable
from typing import Any

import numpy as np

from uav_fleet_env.allocation import weights_to_allocation
from uav_fleet_env.observation import FleetObservation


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


MIN_TOTAL_WEIGHT = 1e-12
"""Below this fleet total, share weights carry no information: split equally instead."""


def normalise_shares(weights: np.ndarray) -> np.ndarray:
    """(B, N) non-negative finite weights -> simplex rows; an equal split where the total ~0."""
    total = weights.sum(axis=1, keepdims=True)
    ok = total > MIN_TOTAL_WEIGHT
    out = np.divide(weights, np.where(ok, total, 1.0))
    return np.where(ok, out, 1.0 / weights.shape[1])
