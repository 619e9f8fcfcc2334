"""The argument checks every floor shares: the engine (``core``, ``batched``) and the views (the
PettingZoo and Gymnasium envs) come here, so the engine never imports a view.

Unknown keyword arguments are refused with a did-you-mean hint (``n_uav=8`` must not run 4 UAVs),
a retired name with its new one."""

from __future__ import annotations

import difflib
import inspect
import numbers
from collections.abc import Callable
from typing import Any

import numpy as np

from .core import (
    ComponentLayout,
    DegradationParams,
    FleetSimulator,
    MaintainedFleets,
    MissionParams,
)
from .core.params import check_int, check_real, coerce

RENDER_MODES = ("human", "ansi", "rgb_array")

RENAMED = {
    "fleet_size": "n_uavs",
    "fleet_sizes": "n_uavs_list",
    "horizon": "max_cycles",
    "max_missions": "max_cycles",
}
"""Names given up for one name per thing (issue 28): refused with the new name, never aliased."""


def renamed_hint(key: str) -> str:
    """``"; it is now called 'n_uavs'"`` for a retired name, else ``""``."""
    new = RENAMED.get(key)
    return f"; it is now called {new!r} (renamed in 0.2)" if new else ""


def check_kwargs(
    target: Callable[..., Any] | tuple[Callable[..., Any], ...],
    kwargs: dict[str, Any],
    without: tuple[str, ...] = (),
) -> None:
    """Refuse a key of ``kwargs`` that is not a named argument of ``target`` (or of one of the
    callables ``target`` holds: a view and the builder its ``**fleet`` goes to), or is one of
    ``without`` (arguments a view over ``target`` sets itself)."""
    valid: list[str] = []
    for function in target if isinstance(target, tuple) else (target,):
        for n, p in inspect.signature(function).parameters.items():
            if n in ("self", *without, *valid) or p.kind in (p.VAR_POSITIONAL, p.VAR_KEYWORD):
                continue
            valid.append(n)
    for key in kwargs:
        if key not in valid:
            hint = difflib.get_close_matches(key, valid, n=1)
            extra = renamed_hint(key) or (f"; did you mean {hint[0]!r}?" if hint else "")
            raise TypeError(f"unknown keyword argument {key!r}{extra} (valid: {', '.join(valid)})")


def build_simulator(
    n_uavs: int,
    *,
    max_cycles: int = 1000,
    max_distance: float | None = None,
    n_hover_motors: int = 4,
    degradation: Any = None,
    mission: Any = None,
) -> FleetSimulator:
    """The simulator a ``uav_fleet_v0`` view runs on, from the view's keyword arguments
    (validated in this order: ``n_uavs``, ``mission`` and ``max_distance`` (which replaces the
    mission's), ``degradation``, ``n_hover_motors``, ``max_cycles``).

    Its signature is the one definition of v0's fleet arguments: every view (the ParallelEnv,
    the Gymnasium view and vector env, the agent batch) takes its own arguments and hands the
    rest (``**fleet``) here; :func:`simulator_arguments` gives them back."""
    n_uavs = check_int("n_uavs", n_uavs)
    mission_p = coerce(MissionParams, mission, "mission")
    if max_distance is not None:
        fields_ = {**mission_p.__dict__, "max_distance": check_real("max_distance", max_distance)}
        mission_p = MissionParams(**fields_)
    degradation_p = coerce(DegradationParams, degradation, "degradation")
    layout = ComponentLayout(n_hover_motors)
    return FleetSimulator(
        n_uavs,
        degradation=degradation_p,
        mission=mission_p,
        layout=layout,
        max_cycles=check_max_cycles(max_cycles),
    )


def simulator_arguments(sim: MaintainedFleets) -> dict[str, Any]:
    """The keyword arguments of :func:`build_simulator` that build ``sim`` again (validated
    values, ``max_distance`` inside ``mission``)."""
    return {
        "n_uavs": sim.n_uavs,
        "max_cycles": sim.params.max_cycles,
        "n_hover_motors": sim.layout.n_hover_motors,
        "degradation": sim.degradation,
        "mission": sim.mission_params,
    }


def check_max_cycles(max_cycles: int) -> int:
    return check_int("max_cycles", max_cycles)


def check_seed(seed: Any) -> int | None:
    """``reset``'s seed: None or an int >= 0 (``SeedSequence`` would take True as 1)."""
    if seed is None:
        return None
    if isinstance(seed, bool | np.bool_) or not isinstance(seed, numbers.Integral):
        raise TypeError(f"seed must be None or an int >= 0, got {seed!r} ({type(seed).__name__})")
    if seed < 0:
        raise ValueError(f"seed={seed} must be >= 0")
    return int(seed)


def check_bool(name: str, value: Any) -> bool:
    # bool("no") is True: only a real bool says what it means.
    if not isinstance(value, bool | np.bool_):
        raise TypeError(f"{name} must be a bool, got {value!r} ({type(value).__name__})")
    return bool(value)


def check_render_mode(render_mode: str | None) -> str | None:
    if render_mode is not None and not (
        isinstance(render_mode, str) and render_mode in RENDER_MODES
    ):
        raise ValueError(f"render_mode={render_mode!r} is not one of {RENDER_MODES} or None")
    return render_mode
