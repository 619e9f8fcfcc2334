"""The autoreset bookkeeping of both native vector envs, whose slots are the rows of one batch core:
:class:`FleetBatchVectorEnv`, the ``AutoresetMode`` enum and its check, and the vector render modes.

:mod:`uav_fleet_env.batched.allocation_vector` (v0) and
:mod:`uav_fleet_env.batched.maintained_vector` (v1) build on it; the former's module docstring
specifies the behaviour (seeding, the three autoreset modes, ``reset_mask``, infos and their
masks, ``final_obs`` / ``final_info``, sub-env attributes).

On gymnasium 1.0, which has no ``AutoresetMode``, :data:`AutoresetMode` is a stand-in enum with
the same values.
"""

from __future__ import annotations

from enum import Enum
from typing import Any

import gymnasium
import numpy as np

from .fleets import SlotSeeds

try:
    from gymnasium.vector import AutoresetMode
except ImportError:  # gymnasium 1.0

    class AutoresetMode(Enum):  # type: ignore[no-redef]
        """Stand-in for ``gymnasium.vector.AutoresetMode`` (gymnasium >= 1.1), same values."""

        NEXT_STEP = "NextStep"
        SAME_STEP = "SameStep"
        DISABLED = "Disabled"


__all__ = [
    "VECTOR_RENDER_MODES",
    "AutoresetMode",
    "FleetBatchVectorEnv",
    "check_autoreset_mode",
    "check_vector_render_mode",
]

VECTOR_RENDER_MODES = ("ansi", "rgb_array")


def check_autoreset_mode(value: Any) -> AutoresetMode:
    if isinstance(value, Enum) and not isinstance(value, AutoresetMode):
        value = value.value  # our stand-in and gymnasium's enum are interchangeable by value
    try:
        return AutoresetMode(value)
    except ValueError:
        valid = ", ".join(repr(m.value) for m in AutoresetMode)
        raise ValueError(f"autoreset_mode={value!r} is not one of {valid}") from None


def check_vector_render_mode(render_mode: str | None) -> str | None:
    """``render_mode`` if a vector env renders it (a tuple of frames, one per slot), else a
    ``ValueError``."""
    if render_mode is not None and render_mode not in VECTOR_RENDER_MODES:
        raise ValueError(
            f"render_mode={render_mode!r}: the vector env renders {VECTOR_RENDER_MODES} (a "
            "tuple of frames, one per slot) or None; 'human' is the single env's"
        )
    return render_mode


class FleetBatchVectorEnv(gymnasium.vector.VectorEnv):
    """A Gymnasium ``VectorEnv`` whose slot ``j`` is row ``j`` of one batched core, stepped by one
    call: seeding through its ``_fleets``, Gymnasium's autoreset modes, ``reset_mask``,
    ``SyncVectorEnv``'s info masks and ``final_obs``/``final_info``, ``get_attr``/``call``/
    ``set_attr``, ``render``'s checks (the bookkeeping that
    :mod:`~uav_fleet_env.batched.allocation_vector`'s module docstring specifies).

    A subclass sets ``_fleets`` (``reset(seed, mask) -> slots``, ``reset_slots(slots)``,
    ``step(action) -> (outcome, terminated, truncated)``, ``started``, ``num_moves``) and
    ``num_envs``, calls :meth:`_init_modes` (where it checks those arguments) and
    :meth:`_init_bookkeeping` (last), and implements the hooks: ``_allocation`` (the batch
    action, checked), ``slot_action`` (one slot's), ``_obs``, ``_step_info``, ``_reset_info``,
    ``_write_reset_rows``, ``_shared_attrs`` and ``_frames``.
    """

    metadata = {"render_modes": list(VECTOR_RENDER_MODES), "render_fps": 4}

    _fleets: Any
    autoreset_mode: AutoresetMode

    def _init_modes(self, render_mode: str | None, autoreset_mode: Any) -> None:
        """Check and set ``render_mode`` then ``autoreset_mode`` (and ``metadata``)."""
        self.render_mode = check_vector_render_mode(render_mode)
        self.autoreset_mode = check_autoreset_mode(autoreset_mode)
        self.metadata = {**type(self).metadata, "autoreset_mode": self.autoreset_mode}

    def _init_bookkeeping(self) -> None:
        self._same_step = self.autoreset_mode == AutoresetMode.SAME_STEP
        # NextStep: slots to reset on the next step; Disabled: slots that may not be stepped.
        self._ended = np.zeros(self.num_envs, dtype=bool)
        self._info: dict[str, Any] = {}
        self._slot_attrs: dict[str, tuple[Any, ...]] = {}  # set_attr's, one value per slot

    @property
    def num_moves(self) -> np.ndarray:
        """(B,) missions of each slot's current episode."""
        return self._fleets.num_moves

    # -- hooks -------------------------------------------------------------------------------
    def _allocation(self, actions: Any) -> Any:
        """The batch action, checked (the first bad slot named), as the core steps it."""
        raise NotImplementedError

    def slot_action(self, action: Any) -> Any:
        """One slot's action as the batch action of a batch of one, checked with the single
        env's messages (no slot named)."""
        raise NotImplementedError

    def check_action(self, action: Any) -> None:
        """Raise the ``ValueError``/``TypeError`` the single env's ``step`` (and its
        ``check_action``) raises for one slot's ``action``, without stepping."""
        self.slot_action(action)

    def _obs(self) -> np.ndarray:
        """(B, ...) the observation of every slot now."""
        raise NotImplementedError

    def _step_info(self, action: Any, out: Any) -> dict[str, Any]:
        """The info of every slot after a step (arrays, one row per slot; new ones)."""
        raise NotImplementedError

    def _reset_info(self) -> dict[str, Any]:
        """The info of every slot just after a reset (arrays, one row per slot; new ones)."""
        raise NotImplementedError

    def _write_reset_rows(self, obs: np.ndarray, info: dict[str, Any], idx: np.ndarray) -> None:
        """Overwrite rows ``idx`` with the first observation and info of their new episode."""
        raise NotImplementedError

    def _shared_attrs(self) -> dict[str, Any]:
        """What every slot's single env has, the same in all slots."""
        raise NotImplementedError

    def _per_slot_attrs(self) -> dict[str, tuple[Any, ...]]:
        """What every slot's single env has, one value per slot (e.g. ``num_moves``)."""
        return {}

    def _frames(self) -> tuple[Any, ...]:
        """One frame per slot in ``render_mode`` (not None; after the first reset)."""
        raise NotImplementedError

    # -- episode -----------------------------------------------------------------------------
    def reset(self, *, seed: SlotSeeds = None, options: dict | None = None):
        if self.closed:
            raise RuntimeError("reset() called after close()")
        if isinstance(seed, int | np.integer) and not isinstance(seed, bool):
            super().reset(seed=int(seed))
        mask = self._reset_mask(options)
        idx = self._fleets.reset(seed, mask)
        obs = self._obs()
        if mask is None:
            self._ended[:] = False
            info = self._reset_info()
        else:
            self._ended[idx] = False
            info = {k: v.copy() for k, v in self._info.items()}
            self._write_reset_rows(obs, info, idx)
        self._info = info
        return obs, self._masked(info, mask)

    def _reset_mask(self, options: dict | None) -> np.ndarray | None:
        if not options or options.get("reset_mask") is None:
            return None
        mask = options["reset_mask"]
        if not isinstance(mask, np.ndarray) or mask.dtype != np.bool_:
            raise TypeError(
                f"options['reset_mask'] must be a numpy bool array of shape ({self.num_envs},)"
            )
        if mask.shape != (self.num_envs,):
            raise ValueError(
                f"options['reset_mask'] has shape {mask.shape}; expected ({self.num_envs},)"
            )
        if not mask.any():
            raise ValueError(
                "options['reset_mask'] has no True value: it must select at least one slot to "
                "reset, as in Gymnasium's SyncVectorEnv (pass options=None to reset every slot)"
            )
        if not self._fleets.started:
            raise RuntimeError("reset(options={'reset_mask': ...}) before the first full reset()")
        return mask

    def step(self, actions):
        self._check_steppable()
        obs, rewards, terminated, truncated, info, final = self.advance(self._allocation(actions))
        return obs, rewards, terminated, truncated, {**self._masked(info), **final}

    def _check_steppable(self) -> None:
        if self.closed:
            raise RuntimeError("step() called after close()")
        if not self._fleets.started:
            raise RuntimeError("step() called before reset()")

    def advance(self, action: Any):
        """One step with a batch action already checked (as :meth:`_allocation` or
        :meth:`slot_action` gives it): ``(obs, rewards, terminated, truncated, info, final)``,
        ``info`` without its masks, ``final`` SameStep's ``final_obs`` / ``final_info`` entries
        (empty where no slot ended, and in the other modes). The single envs step through it:
        their batch of one checks its action once, with their messages."""
        self._check_steppable()
        mode = self.autoreset_mode
        if mode == AutoresetMode.DISABLED and self._ended.any():
            raise RuntimeError(
                f"slot(s) {np.flatnonzero(self._ended).tolist()} ended their episode and "
                "autoreset_mode is Disabled: call reset(options={'reset_mask': mask}) first"
            )
        out, terminated, truncated = self._fleets.step(action)
        rewards = np.array(out.reward, dtype=np.float64)
        obs = self._obs()
        info = self._step_info(action, out)
        ended = terminated | truncated
        if self._same_step:
            if not ended.any():
                self._info = info
                return obs, rewards, terminated, truncated, info, {}
            idx = np.flatnonzero(ended)
            final = self._final(obs, info, idx)
            info = {k: v.copy() for k, v in info.items()}
            self._fleets.reset_slots(idx)
            self._write_reset_rows(obs, info, idx)
            self._info = info
            return obs, rewards, terminated, truncated, info, final
        if mode == AutoresetMode.NEXT_STEP and self._ended.any():
            # These slots were flown too (their old episode is over: the core keeps them
            # frozen, or nothing else sees them); the reset overwrites them with their next
            # episode's start.
            idx = np.flatnonzero(self._ended)
            self._fleets.reset_slots(idx)
            self._write_reset_rows(obs, info, idx)
            rewards[idx] = 0.0
            terminated[idx] = truncated[idx] = False
            ended[idx] = False
        self._ended = ended
        self._info = info
        return obs, rewards, terminated, truncated, info, {}

    def _masked(self, info: dict[str, Any], mask: np.ndarray | None = None) -> dict[str, Any]:
        """``info`` with ``SyncVectorEnv``'s mask ``_key`` beside each key: True where ``mask``
        (every slot if None)."""
        if mask is None:
            mask = np.ones(self.num_envs, dtype=bool)
        out: dict[str, Any] = {}
        for key, value in info.items():
            out[key], out[f"_{key}"] = value, mask.copy()
        return out

    def _final(self, obs: np.ndarray, info: dict[str, Any], idx: np.ndarray) -> dict[str, Any]:
        """SameStep's ``final_obs`` / ``final_info`` for the slots ``idx`` that ended, laid out
        as ``SyncVectorEnv`` lays them out: an object array, None where no episode ended, and
        infos zero under a False mask."""
        ended = np.zeros(self.num_envs, dtype=bool)
        ended[idx] = True
        final_obs = np.full(self.num_envs, None, dtype=object)
        for j in idx:
            final_obs[j] = obs[j].copy()
        final_info = {}
        for key, value in info.items():
            rows = np.zeros_like(value)
            rows[idx] = value[idx]
            final_info[key] = rows
        return {
            "final_obs": final_obs,
            "_final_obs": ended,
            "final_info": self._masked(final_info, ended),
            "_final_info": ended.copy(),
        }

    # -- sub-env attributes, as SyncVectorEnv has them -----------------------------------------
    def get_attr(self, name: str) -> tuple[Any, ...]:
        """One value per slot of the single env's attribute ``name``."""
        if name in self._slot_attrs:
            return self._slot_attrs[name]
        shared = self._shared_attrs()
        if name in shared:
            return (shared[name],) * self.num_envs
        per_slot = self._per_slot_attrs()
        if name in per_slot:
            return per_slot[name]
        known = sorted({*shared, *per_slot, *self._slot_attrs, "render"})
        raise AttributeError(
            f"get_attr({name!r}): the slots have no attribute {name!r}; they have {known}"
        )

    def call(self, name: str, *args: Any, **kwargs: Any) -> tuple[Any, ...]:
        """Call ``name`` in every slot (a value that is not callable is returned as it is)."""
        if name == "render" and name not in self._slot_attrs:
            frames = self.render()  # one core draws every slot's frame
            return (None,) * self.num_envs if frames is None else frames
        return tuple(v(*args, **kwargs) if callable(v) else v for v in self.get_attr(name))

    def set_attr(self, name: str, values: Any) -> None:
        """Set ``name`` in every slot: one value for all, or a list/tuple of one per slot."""
        if not isinstance(values, list | tuple):
            values = [values] * self.num_envs
        if len(values) != self.num_envs:
            raise ValueError(
                "Values must be a list or tuple with length equal to the number of environments. "
                f"Got `{len(values)}` values for {self.num_envs} environments."
            )
        if name in self._shared_attrs() or name in self._per_slot_attrs():
            raise AttributeError(  # (SyncVectorEnv cannot set them either)
                f"set_attr({name!r}): {name} is fixed when the env is built; make a new one "
                f"with gym.make_vec(..., {name}=...)"
            )
        self._slot_attrs[name] = tuple(values)

    # -- rendering ---------------------------------------------------------------------------
    def render(self) -> tuple[Any, ...] | None:
        """One frame per slot (see ``_frames``); None, with a warning, without a render_mode."""
        if self.render_mode is None:
            gymnasium.logger.warn("render() called without a render_mode; nothing to render")
            return None
        if not self._fleets.started:
            raise RuntimeError("render() called before reset()")
        return self._frames()

    def close_extras(self, **kwargs: Any) -> None:
        pass
