"""The named allocation policies (this table is their spec): name -> factory, and the defaults.

A policy sees a batch of ``B`` fleets of ``N`` UAVs with ``C`` components each and returns one
allocation per fleet, ``(B, N)`` on the simplex (non-negative, each row summing to 1): UAV ``i``
of fleet ``b`` flies ``a[b, i]`` of the upcoming mission's hover and cruise distance.

============================  ==========  ===============================================
Name                          Privileged  Share of UAV ``i``
============================  ==========  ===============================================
``equal``                     no          ``1 / N``
``proportional``              no          ``∝ min_c health[i, c]`` (the paper's text)
``softmax_min``               no          ``softmax(min_c health[i, c])`` (the paper's code)
``wear_aware``                no          ``∝`` estimated remaining distance, from the wear
                                          observed so far this episode (+ a lookahead)
``wear_aware_tuned``          no          ``wear_aware`` with more lookahead, sharpened
                                          (``∝ share**1.2``); tuned on held-out episodes
``oracle``                    **yes**     expected remaining distance from the hidden state,
                                          with a one-step lookahead (a *ceiling*)
``oracle_proportional``       **yes**     ``∝`` expected remaining distance (no lookahead)
============================  ==========  ===============================================

The oracles read the hidden per-episode parameters (onset thresholds, severities, acceleration
factors) that no deployable policy can observe: they bound what any allocator could achieve,
they are not baselines to beat. ``wear_aware`` uses only what the observation shows (healths
after each mission, the missions, its own allocations) plus the published model's population
parameters (:class:`~uav_fleet_env.core.DegradationParams`: ranges and means, never the
per-episode draws).

Where they live: the interface (:class:`~baselines.policy.Policy`) in :mod:`baselines.policy`;
``equal``, ``proportional`` and ``softmax_min`` in :mod:`baselines.heuristics`; ``wear_aware`` and
``wear_aware_tuned`` (:class:`~baselines.wear_filter.WearAwarePolicy`, its Kalman wear filter) in
:mod:`baselines.wear_filter`; the oracles in :mod:`baselines.oracle`; the remaining-distance and
capacity-share maths both of the latter use in :mod:`baselines.fluid`.

A trained allocator plugs in through :class:`~baselines.policy.StatePolicy`, which builds the
centralized state (:func:`uav_fleet_env.observation.fleet_state`) and calls a function
``(B, obs_dim) -> (B, N)``.

>>> import numpy as np
>>> from baselines.registry import make_policy
>>> from uav_fleet_env.observation import fleet_observation
>>> from uav_fleet_env.core import FleetSimulator, episode_seeds
>>> sim = FleetSimulator(3)
>>> sim.reset(episode_seeds(0, 2))
>>> policy = make_policy("proportional")
>>> policy.reset(batch=2, n_uavs=3)
>>> a = policy.act(fleet_observation(sim))
>>> a.shape, np.allclose(a.sum(axis=1), 1.0)
((2, 3), True)
"""

from __future__ import annotations

import difflib
import re
from collections.abc import Callable, Iterable
from functools import partial
from typing import Any

from .availability import _KNOB, _RULE, ALLOCATIONS, ComposedPolicy, FleetPolicy
from .heuristics import EqualPolicy, ProportionalPolicy, SoftmaxMinPolicy
from .oracle import OraclePolicy
from .planner import RolloutPolicy
from .policy import Policy
from .wear_filter import WEAR_AWARE_KNOBS, WearAwarePolicy

POLICIES: dict[str, Callable[..., Policy]] = {
    "equal": EqualPolicy,
    "proportional": ProportionalPolicy,
    "softmax_min": SoftmaxMinPolicy,
    **{
        name: partial(WearAwarePolicy, lookahead_weight=weight, sharpness=sharpness)
        for name, (weight, sharpness) in WEAR_AWARE_KNOBS.items()
    },
    "oracle": OraclePolicy,
    "oracle_proportional": partial(OraclePolicy, lookahead=False),
}
"""Every named policy: name -> factory taking the policy's keyword arguments."""

DEFAULT_POLICIES = (
    "equal",
    "proportional",
    "softmax_min",
    "wear_aware",
    "wear_aware_tuned",
    "oracle",
)
"""The policies the CLI and the README table compare."""


def make_policy(name: str, **kwargs: Any) -> Policy:
    """A fresh policy by registry name; unknown names raise ``ValueError`` with suggestions."""
    if name not in POLICIES:
        close = difflib.get_close_matches(str(name), POLICIES, n=1)
        hint = f" (did you mean {close[0]!r}?)" if close else ""
        raise ValueError(f"unknown policy {name!r}{hint}; known policies: {sorted(POLICIES)}")
    policy = POLICIES[name](**kwargs)
    policy.name = name
    return policy


def make_policies(names: Iterable[str] = DEFAULT_POLICIES) -> dict[str, Policy]:
    """``{name: make_policy(name)}`` for several names (duplicates are an error)."""
    names = list(names)
    dupes = sorted({n for n in names if names.count(n) > 1})
    if dupes:
        raise ValueError(f"policy name(s) given more than once: {dupes}")
    return {n: make_policy(n) for n in names}


# -- uav_fleet_v1 ----------------------------------------------------------------------------
PLANNERS = ("rollout", "oracle_rollout")
"""Rollout planners (:mod:`baselines.planner`), named ``rollout+life<k>``."""


def make_fleet_policy(name: str) -> FleetPolicy:
    """``<allocation>+<rule><knob>``, e.g. ``equal+rtf``, ``wear_aware+life10``,
    ``oracle+life10``, or a planner ``rollout+life10`` / ``oracle_rollout+life10``; a clear
    ``ValueError`` for anything else."""
    allocation, sep, rule = name.partition("+")
    if allocation in PLANNERS:
        m = re.match(rf"^life{_KNOB}$", rule)
        if m is None:
            raise ValueError(f"{name!r}: a planner is {allocation}+life<k> (its base policy)")
        return RolloutPolicy(float(m.group(1)), privileged=allocation == "oracle_rollout")
    m = _RULE.match(rule) if sep else None
    if m is None or allocation not in ALLOCATIONS:
        raise ValueError(
            f"unknown v1 policy {name!r}: expected <allocation>+<rule><knob> with allocation in "
            f"{ALLOCATIONS} and rule rtf, health<h>, life<k>, periodic<T>, deadline<k>, "
            "group<a>/<b>, lull<a>/surge<b> or (for lookahead) margin<k> (e.g. "
            "'wear_aware+life10')"
        )
    kind, knob, word, knob2 = m.group(1), m.group(2) or "", m.group(3), m.group(4)
    if (kind == "rtf") != (knob == ""):
        raise ValueError(f"{name!r}: rtf takes no knob, every other rule needs one")
    two = {"lull": "surge", "group": None}  # the rules of two knobs, and the second's word
    if (kind in two) != (knob2 is not None) or (kind in two and word != two[kind]):
        raise ValueError(
            f"{name!r}: lull<a>/surge<b> and group<a>/<b> take two knobs, every other rule one"
        )
    if kind == "group" and not float(knob2) > float(knob):
        raise ValueError(
            f"{name!r}: group<a>/<b> sends the UAVs below b once one is below a: b > a"
        )
    return ComposedPolicy(
        allocation, kind, float(knob) if knob else 0.0, float(knob2 or 0.0), name=name
    )


FAMILIES: dict[str, tuple[str, tuple[float, ...]]] = {
    "equal+health": ("knob: weakest health", (0.2, 0.3, 0.4, 0.5, 0.6)),
    "equal+periodic": ("knob: missions flown", (30, 45, 60, 80, 100)),
    "wear_aware+life": ("knob: missions left", (4, 6, 10, 15, 20, 30)),
    "stagger+life": ("knob: missions left", (6, 10, 15, 20, 30)),
    "oracle+life": ("knob: missions left (true)", (2, 4, 6, 10, 15, 20)),
    "oracle_stagger+life": ("knob: missions left (true)", (4, 6, 10, 15, 20, 30)),
}
"""Tuned families of policies with their knob grids (``scripts/calibrate_v1.py``)."""

UNTUNED = (
    "equal+rtf",
    "proportional+rtf",
    "wear_aware+rtf",
    "stagger+rtf",
    "oracle+rtf",
    "oracle_stagger+rtf",
)
"""Policies without a knob, in every scenario."""

TUNED_KNOBS: dict[str, dict[str, float]] = {
    "maintenance": {
        "equal+health": 0.5,
        "equal+periodic": 30,
        "wear_aware+life": 10,
        "stagger+life": 30,
        "oracle+life": 10,
        "oracle_stagger+life": 30,
    },
}
"""The pick of ``scripts/calibrate_v1.py`` per scenario with preventive maintenance (one knob
per family for every fleet size, tuned on held-out seed-1 episodes; ``results/v1_calibration.json``
holds the search). Scenarios without preventive maintenance have no knob to tune."""


TUNED_POLICIES: dict[str, tuple[str, ...]] = {
    "prescriptive": (
        "wear_aware+life30",
        "stagger+life30",
        "wear_aware+deadline10",
        "wear_aware+lull30/surge10",
        "wear_aware+group15/20",
        "lookahead+margin2",
        "oracle+life15",
        "oracle_lookahead+margin0.5",
    ),
}
"""Scenarios whose tuned set is a list of names (``scripts/calibrate_prescriptive.py`` picks
them, ``results/prescriptive_calibration.json`` holds the search): families with two knobs
and the planner, where :data:`FAMILIES`' one grid per family does not fit. Their defaults end
with the upper bound's row, ``bound``."""


def default_policies(scenario: str, preventive: bool) -> list[str]:
    """The policies ``baselines.evaluate --env uav_fleet_v1`` runs for ``scenario``."""
    names = list(UNTUNED)
    if scenario in TUNED_POLICIES:
        return [*names, *TUNED_POLICIES[scenario], "bound"]
    if preventive:
        knobs = TUNED_KNOBS.get(scenario)
        if knobs is None:
            raise ValueError(f"scenario {scenario!r} has no tuned knobs in TUNED_KNOBS")
        names += [f"{family}{knobs[family]:g}" for family in FAMILIES]
    return names
