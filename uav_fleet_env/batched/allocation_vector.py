"""A native Gymnasium vector env of the centralized allocation view: B fleets, one core step.

``gym.make_vec("uav_fleet/UAVFleetAllocation-v0", num_envs=B, ...)`` builds
:class:`UAVFleetAllocationVectorEnv`, which steps all B fleets with a single
:meth:`FleetSimulator.step <uav_fleet_env.core.FleetSimulator.step>` call instead of B
``UAVFleetAllocationEnv`` copies in a ``SyncVectorEnv``. Slot ``j`` is that single env, bit for
bit (observations, rewards, flags and infos), given the seed rule below.

==========================  ====================================================================
Property                    Value
==========================  ====================================================================
Make                        ``gym.make_vec("uav_fleet/UAVFleetAllocation-v0", num_envs=B, ...)``
                            (``vectorization_mode="sync"`` still gives B single envs)
Slots                       ``num_envs = B >= 1`` fleets of ``N = n_uavs`` UAVs
single_observation_space    the single env's: ``Box(0, 1, (N C + 2,), float32)``
observation_space           ``Box(0, 1, (B, N C + 2), float32)`` (``batch_space``)
single_action_space         ``Box(0, 1, (N,), float32)``: share weights, normalised to the simplex
action_space                ``Box(0, 1, (B, N), float32)``; NaN, inf, negative or mis-shaped:
                            ``ValueError`` naming the slot and the UAV; with
                            ``action_encoding="logit"`` ``Box(-5, 5)``: logits, softmax
Rewards                     ``(B,)`` float64: ``D`` if the slot's mission completed, else 0
Terminated / truncated      ``(B,)`` bool: failure / ``max_cycles`` missions, per slot
Autoreset                   ``metadata["autoreset_mode"]``: ``NextStep`` (default, as Gymnasium),
                            ``SameStep`` or ``Disabled`` (the ``autoreset_mode`` argument)
Render modes                ``"ansi"``, ``"rgb_array"``: a tuple of B frames
==========================  ====================================================================

**Arguments**: those of ``UAVFleetAllocationEnv`` (``n_uavs``, ``max_cycles``, ``max_distance``,
``n_hover_motors``, ``degradation``, ``mission``, ``render_mode``, ``action_encoding``),
``num_envs``, and
``autoreset_mode`` (an ``AutoresetMode`` or its value ``"SameStep"``, ``"NextStep"``,
``"Disabled"``). Unknown keyword arguments raise ``TypeError`` with a did-you-mean hint.

**Seeding.** ``reset(seed=s)`` gives slot ``j`` exactly the episode of the single env after
``reset(seed=s + j)`` (Gymnasium's ``SyncVectorEnv`` rule); ``reset(seed=[s0, s1, ...])`` (one int
or None per slot) gives slot ``j`` that of ``reset(seed=s_j)``. Every later episode of slot ``j``
(an auto-reset, or ``reset()`` without a seed) is the one the single env plays at its next
``reset()`` without a seed: each slot keeps its own ``SeedSequence`` root, as the single env does.
``reset()`` with no seed at all draws fresh OS entropy per slot, like the single env.

**Autoreset mode.** The default is Gymnasium's, ``NextStep``, which every Gymnasium vector
wrapper takes (observation wrappers such as ``NormalizeObservation``, ``FlattenObservation``,
``DtypeObservation``, ``RescaleObservation`` refuse ``SameStep`` from gymnasium 1.1): an ended
slot returns its final observation; the next step resets it, ignores its action (it is still
checked) and returns its first observation, reward 0, not done, and the reset info.
``autoreset_mode="SameStep"`` is the batch's natural shape, and what a trainer that learns from
every step wants: the core flies every slot on every call and
:meth:`FleetSimulator.reset_fleets` restarts the slots that ended in the same call, so every
step is a real transition of every slot (no step with an ignored action and a reward of 0 to mask
out of a loss, which matters here: an episode ends on the first component failure, often after a
few dozen missions), and the final observation needed to bootstrap a truncated episode arrives
with the step that ended it. The returned observation of an ended slot is its new episode's
first; the final one is in ``infos["final_obs"]``. ``RecordEpisodeStatistics`` and
``NormalizeReward`` count ``SameStep`` right from gymnasium 1.4 only (1.1-1.3 treat every env as
``NextStep`` and drop each episode's first step). ``"Disabled"``: nothing resets itself;
stepping a slot that ended raises ``RuntimeError`` until ``reset(options={"reset_mask": mask})``
restarts it.

On gymnasium 1.0, which has no ``AutoresetMode``, ``metadata["autoreset_mode"]`` is the stand-in
enum of :mod:`~uav_fleet_env.batched.vector_base` (where this bookkeeping lives), same values.

**Infos** have the keys, shapes and dtypes that Gymnasium's ``SyncVectorEnv`` of the single
envs gives, in each mode: the single env's keys batched, ``health`` (B, N, C) raw healths,
``allocation`` (B, N), ``hover_distance`` (B, N), ``cruise_distance`` (B, N) (flown this
mission), ``failed_component`` (B, N) int64 (or -1), ``mission_distance`` (B,), each with its
mask ``_health``, ``_allocation``, ... (B,) bool: True for the slots the info is about (every
slot, except after ``reset(options={"reset_mask": mask})``, where the others keep their last
values under a False mask). A slot that auto-reset shows its reset info. In ``SameStep`` mode,
on a step where some slot's episode ended (and only then, so testing for the key works), infos
also hold ``final_obs``, a (B,) object array holding that slot's final observation (None for
the others), ``final_info``, the info of that final step (its keys above, with their masks;
zeros where the mask is False), and the masks ``_final_obs`` / ``_final_info``.

**Sub-env attributes**, as ``SyncVectorEnv`` has them: ``get_attr(name)`` gives a tuple of one
value per slot of what the single env has (``n_uavs``, ``max_cycles``, ``action_encoding``,
``render_mode``, ``observation_space``, ``action_space``); ``call("render")`` the frames;
``set_attr(name, values)`` takes one value or one per slot (a list or tuple of length B, else a
``ValueError``) and sets an attribute of the caller's, which ``get_attr`` and ``call`` then give
back per slot (the single env's are fixed when the env is built: an ``AttributeError`` says so).
An unknown name is an ``AttributeError`` listing the known ones.

**Options.** ``reset(options={"reset_mask": mask})`` (a (B,) bool array, as Gymnasium >= 1.1)
starts new episodes in the masked slots only (seeds as above, for those slots); the other slots
go on and report their last info. A mask with no True value is a ``ValueError``, as in
Gymnasium's ``SyncVectorEnv`` and ``AsyncVectorEnv`` (a reset that resets nothing is a mistake:
to see the current observations, keep those of the last step). Other option keys are ignored, as
by the single env.

>>> import gymnasium as gym, numpy as np, uav_fleet_env
>>> envs = gym.make_vec("uav_fleet/UAVFleetAllocation-v0", num_envs=3, n_uavs=2, max_cycles=4)
>>> obs, infos = envs.reset(seed=0)  # slot j: the single env after reset(seed=0 + j)
>>> obs.shape, infos["health"].shape, envs.metadata["autoreset_mode"].value
((3, 22), (3, 2, 10), 'NextStep')
>>> for _ in range(4):
...     obs, rewards, terms, truncs, infos = envs.step(np.ones((3, 2)))
>>> truncs, rewards.round(1)  # the next step starts each slot's next episode
(array([ True,  True,  True]), array([111.9, 196. , 185.7]))
>>> same = gym.make_vec("uav_fleet/UAVFleetAllocation-v0", num_envs=3, n_uavs=2, max_cycles=4,
...                     autoreset_mode="SameStep")
>>> _ = same.reset(seed=0)
>>> for _ in range(4):
...     obs, rewards, terms, truncs, infos = same.step(np.ones((3, 2)))
>>> infos["_final_obs"], infos["final_obs"][0].shape  # the final observations, reset in place
(array([ True,  True,  True]), (22,))
>>> envs.close(), same.close()
(None, None)
"""

from __future__ import annotations

from enum import Enum
from typing import Any

import gymnasium
import numpy as np
from gymnasium.vector.utils import batch_space

from ..allocation import (
    actions_to_weights,
    batch_to_allocation,
    check_action_encoding,
    real_weights,
    share_bounds,
    weights_to_allocation,
)
from ..checks import build_simulator, check_kwargs
from ..core import MaintenanceOutcome
from ..observation import fleet_state, state_dim
from ..render import ansi_table, rgb_array
from .fleets import v0_fleets
from .vector_base import AutoresetMode, FleetBatchVectorEnv

__all__ = ["UAVFleetAllocationVectorEnv", "make_allocation_vec_env"]

INFO_KEYS = (
    "health",
    "allocation",
    "hover_distance",
    "cruise_distance",
    "failed_component",
    "mission_distance",
)


class UAVFleetAllocationVectorEnv(FleetBatchVectorEnv):
    """See the module docstring: it is the specification of this vector env."""

    def __init__(
        self,
        num_envs: int = 1,
        n_uavs: int = 4,
        *,
        render_mode: str | None = None,
        autoreset_mode: str | Enum = AutoresetMode.NEXT_STEP,
        action_encoding: str = "weight",
        **fleet: Any,
    ) -> None:
        """``fleet``: the arguments of :func:`~uav_fleet_env.checks.build_simulator`."""
        self.action_encoding = check_action_encoding(action_encoding)
        self._fleets = v0_fleets(num_envs, n_uavs, **fleet)
        self._init_modes(render_mode, autoreset_mode)
        self.sim = self._fleets.sim
        self.num_envs = self._fleets.num_envs
        self.n_uavs = self._fleets.n_uavs
        self.max_cycles = self._fleets.max_cycles
        b, n = self.num_envs, self.n_uavs
        self._names = [f"uav_{i}" for i in range(n)]
        dim = state_dim(n, self.sim.n_components)
        self.single_observation_space = gymnasium.spaces.Box(0.0, 1.0, (dim,), np.float32)
        low, high = share_bounds(self.action_encoding)
        self.single_action_space = gymnasium.spaces.Box(low, high, (n,), np.float32)
        self.observation_space = batch_space(self.single_observation_space, b)
        self.action_space = batch_space(self.single_action_space, b)
        self._init_bookkeeping()

    # -- actions -----------------------------------------------------------------------------
    def _allocation(self, actions) -> np.ndarray:
        b, n = self.num_envs, self.n_uavs
        w = real_weights(actions, (b, n), "one row of share weights per slot")
        return batch_to_allocation(w, self._names, lambda j, _: f"slot {j}", self.action_encoding)

    def slot_action(self, action: Any) -> np.ndarray:
        w = real_weights(action, (self.n_uavs,), "share weights")
        return weights_to_allocation(actions_to_weights(w, self.action_encoding))[None]

    # -- observations and infos --------------------------------------------------------------
    def _obs(self, idx: np.ndarray | None = None) -> np.ndarray:
        s = self.sim
        hover, cruise = s.upcoming_legs()
        if idx is None:
            return fleet_state(s.health, hover, cruise, s.mission_params.max_distance)
        return fleet_state(s.health[idx], hover[idx], cruise[idx], s.mission_params.max_distance)

    def _step_info(self, alloc: np.ndarray, out: MaintenanceOutcome) -> dict[str, Any]:
        # Copies: the infos are the caller's, and must not follow the simulator's buffers.
        return {
            "health": self.sim.health.copy(),
            "allocation": alloc,
            "hover_distance": np.array(out.hover, dtype=float),
            "cruise_distance": np.array(out.cruise, dtype=float),
            "failed_component": np.array(out.failed_component, dtype=np.int64),
            "mission_distance": np.array(out.distance, dtype=float),
        }

    def _reset_info(self) -> dict[str, Any]:
        b, n = self.num_envs, self.n_uavs
        return {
            "health": self.sim.health.copy(),
            "allocation": np.zeros((b, n)),
            "hover_distance": np.zeros((b, n)),
            "cruise_distance": np.zeros((b, n)),
            "failed_component": np.full((b, n), -1, dtype=np.int64),
            "mission_distance": np.zeros(b),
        }

    def _write_reset_rows(self, obs: np.ndarray, info: dict[str, Any], idx: np.ndarray) -> None:
        """Overwrite rows ``idx`` with the first observation and info of their new episode."""
        obs[idx] = self._obs(idx)
        info["health"][idx] = self.sim.health[idx]
        for key in ("allocation", "hover_distance", "cruise_distance", "mission_distance"):
            info[key][idx] = 0.0
        info["failed_component"][idx] = -1

    # -- sub-env attributes, as SyncVectorEnv has them -----------------------------------------
    def _shared_attrs(self) -> dict[str, Any]:
        """What every slot's single env has, the same in all slots."""
        return {
            "n_uavs": self.n_uavs,
            "max_cycles": self.max_cycles,
            "action_encoding": self.action_encoding,
            "render_mode": self.render_mode,
            "observation_space": self.single_observation_space,
            "action_space": self.single_action_space,
        }

    # -- rendering ---------------------------------------------------------------------------
    def _frames(self) -> tuple[Any, ...]:
        names = self.sim.layout.names
        draw = rgb_array if self.render_mode == "rgb_array" else ansi_table
        return tuple(
            draw(self.sim.health[j], names, f"slot {j}, mission {self.num_moves[j]}")
            for j in range(self.num_envs)
        )


def make_allocation_vec_env(num_envs: int = 1, **kwargs: Any) -> UAVFleetAllocationVectorEnv:
    """The ``vector_entry_point`` of ``uav_fleet/UAVFleetAllocation-v0`` (see the module doc)."""
    check_kwargs(
        (UAVFleetAllocationVectorEnv.__init__, build_simulator), {"num_envs": num_envs, **kwargs}
    )
    return UAVFleetAllocationVectorEnv(num_envs, **kwargs)
