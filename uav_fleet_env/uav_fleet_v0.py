"""UAV fleet task allocation (PettingZoo ParallelEnv), version 0.

Each agent is a UAV with ``n_hover_motors`` hover motors and one pusher motor, each with a bearing
and a coil (10 components by default). Every step is one mission: its total distance ``D`` is
shared among the UAVs by their share weights, each UAV hovers ``a_i D (1 - p)`` and cruises
``a_i D p``. Hover distance wears the hover motors, cruise distance the pusher. Components degrade
with hidden, per-episode parameters (onset threshold, severity, an acceleration factor that grows
with distance flown). The team's goal: fly as many missions as possible before any component fails.

==========================  ===================================================================
Property                    Value
==========================  ===================================================================
Import                      ``from uav_fleet_env import uav_fleet_v0``
API                         ``parallel_env`` (native), ``env`` / ``raw_env`` (AEC)
Agents                      ``uav_0 ... uav_{N-1}``, ``N = n_uavs >= 1``
Action space (each agent)   ``Box(0, 1, (1,), float32)``: share weight; with
                            ``action_encoding="logit"``: ``Box(-5, 5, (1,), float32)``, a logit
Observation space           ``Box(0, 1, (C + 2,), float32)``; ``(C + 2 + N C,)`` with
                            ``observe_fleet=True``
State space                 ``Box(0, 1, (N C + 2,), float32)``
Reward                      cooperative: every agent gets ``D`` if the mission completed, else 0
Termination                 after the first mission at whose end any component is below 0
Truncation                  after ``max_cycles`` missions
==========================  ===================================================================

**Actions.** ``step`` takes a dict ``{agent: action}`` with an action for every live agent
(any other container is a ``TypeError``). Agent ``i``'s action is its share weight ``w_i >= 0``:
one real number of any integer or floating dtype (float16 to float64, int8 to uint64, a Python
int, float or ``Fraction``, as v1 reads them), as a scalar or an array-like of any shape holding
exactly one element (``(1,)`` as in the action space, ``()``, ``(1, 1)``; agents may mix forms in
one step). The allocation is
``a = w / sum(w)`` (all zero: equal split; weights too large to sum in float64 are scaled down
first, which keeps their ratios). Weights above 1 are accepted as weights; NaN, inf and negative
weights and a size other than 1 raise ``ValueError``; bools, strings, bytes, complex numbers,
None and other objects raise ``TypeError``, each naming the agent.

With ``action_encoding="logit"`` agent ``i``'s action (read the same way) is a logit ``l_i``
instead, in ``Box(-LOGIT_BOUND, LOGIT_BOUND)`` (``LOGIT_BOUND = 5``, in
:mod:`uav_fleet_env.allocation`), and the allocation is the softmax ``a_i = exp(l_i) / sum_j
exp(l_j)``: every action inside the Box is an allocation of its own up to a common shift of all
logits (equal logits: the equal split), so a Gaussian policy's noise never stops mattering, where
with weights every action whose weights are all 0 (the Box's lower corner, where a clipped
Gaussian lands) is the equal split. Logits beyond the bounds are clipped to them; NaN and inf are
a ``ValueError`` naming the agent and the option. Infos, rewards and everything else are the
same; the default, ``"weight"``, is the paper's task, unchanged.

**Observation of agent i** (``C = 2 * n_hover_motors + 2`` components):

=============  ===========================================  ============  ======
Index          Meaning                                      Unit          Range
=============  ===========================================  ============  ======
[0, h)         hover bearing healths (``h = n_hover_motors``)  health      [0, 1]
[h, 2h)        hover coil healths                           health        [0, 1]
[2h, 2h+1)     pusher bearing health                        health        [0, 1]
[2h+1, C)      pusher coil health                           health        [0, 1]
[C, C+1)       upcoming mission's hover distance            max_distance  [0, 1]
[C+1, C+2)     upcoming mission's cruise distance           max_distance  [0, 1]
[C+2, C+2+NC)  all UAVs' healths (only ``observe_fleet``)    health        [0, 1]
=============  ===========================================  ============  ======

Healths are clipped to [0, 1]; the raw values (negative once failed) are in the infos. The
**state** is every UAV's ``C`` healths in agent order followed by the upcoming mission's hover and
cruise distance (``N C + 2`` values): the input of a centralized allocator.

**Infos** (same keys at reset and at every step): ``health`` (raw component healths after the
mission, float64 array; finite whatever the distance: a component that fails far into a long
mission ends far below 0, see :mod:`uav_fleet_env.core.dynamics`), ``share`` (allocation),
``hover_distance``, ``cruise_distance`` (flown this mission), ``failed_component`` (index of the
component that crossed 0 first, or -1), ``mission_distance``.

**Arguments.**

- ``n_uavs`` (int, 4): fleet size, >= 1. A fleet whose estimated memory exceeds
  ``MAX_FLEET_BYTES`` (2 GiB, :mod:`uav_fleet_env.core.memory`) is refused: about 400 bytes
  per component, and per agent 4 KiB plus 20 bytes per observation entry (its spaces and
  dicts). With ``observe_fleet=True`` every observation holds all ``N C`` healths, so memory
  grows as ``N**2``: the limit is then about 3200 UAVs, else about 250 000.
- ``max_cycles`` (int, 1000): missions before truncation, in ``[1, 10**12]``.
- ``max_distance`` (float, 200): shortcut for ``mission={"max_distance": ...}``; in
  ``(0, 1e6]`` (``MAX_DISTANCE``: no single mission is longer than a million minutes).
- ``observe_fleet`` (bool, False): append all UAVs' healths to each observation.
- ``action_encoding`` (str, ``"weight"``): ``"weight"`` (share weights in ``[0, 1]``) or
  ``"logit"`` (share logits in ``[-5, 5]``, softmax; see **Actions**); another value is a
  ``ValueError`` naming the option.
- ``n_hover_motors`` (int, 4), >= 1.
- ``degradation`` (``DegradationParams`` | dict | None): hidden dynamics, see
  :class:`uav_fleet_env.core.DegradationParams` (units, the paper's defaults and the bounds on
  a new component's wear rate, ``MIN_WEAR_RATE`` to ``MAX_WEAR_RATE``, there).
- ``mission`` (``MissionParams`` | dict | None): mission generator.
- ``render_mode`` (None | ``"human"`` (prints the table) | ``"ansi"`` (returns it) |
  ``"rgb_array"`` (a heat map drawn with matplotlib, headless)).

Unknown keyword arguments raise ``TypeError`` (``n_uav=8`` does not silently run 4 UAVs), and so
does a value of the wrong type, naming the argument: the integers must be integers (an integral
float such as ``4.0`` counts; a bool, a string or None does not), ``max_distance`` a real number
(not a bool or a string), ``observe_fleet`` a bool (``"no"`` is not False), and every field of
``degradation`` / ``mission`` as documented there. A value out of range is a ``ValueError``.

**Seeding.** ``reset(seed=s)`` (``s`` None or an int >= 0) fixes the episode: the initial fleet,
hidden parameters, missions and wear noise are drawn from streams spawned from ``s`` that never
depend on the actions, so every policy meets the same episode. Later ``reset()`` calls without a
seed continue deterministically.

>>> from uav_fleet_env import uav_fleet_v0
>>> env = uav_fleet_v0.parallel_env(n_uavs=2)
>>> obs, infos = env.reset(seed=0)
>>> obs["uav_0"].shape
(12,)
>>> obs, rewards, terms, truncs, infos = env.step({"uav_0": [1.0], "uav_1": [0.5]})
>>> round(infos["uav_0"]["share"], 3), round(float(rewards["uav_0"]), 2)
(0.667, 135.44)

**Version history.**

- v0: initial release (closed-form wear integration, per-episode hidden parameters per UAV and
  component, action-independent random streams).
"""

from pettingzoo.utils.conversions import parallel_to_aec

from .checks import build_simulator, check_kwargs
from .parallel_env import FleetParallelEnv

__all__ = ["FleetParallelEnv", "env", "parallel_env", "raw_env"]

ARGUMENTS = (FleetParallelEnv.__init__, build_simulator)
"""Where this task's keyword arguments are defined: the env's own, then its core builder's."""
NOT_ARGUMENTS = ("task", "agent_death")
"""The env's arguments this task does not take (its rule set: no UAV leaves before the end)."""


def parallel_env(**kwargs) -> FleetParallelEnv:
    """The native ParallelEnv (see the module docstring for every argument)."""
    check_kwargs(ARGUMENTS, kwargs, without=NOT_ARGUMENTS)
    return FleetParallelEnv(task="uav_fleet_v0", **kwargs)


def raw_env(**kwargs):
    """The AEC view of :func:`parallel_env` (``parallel_to_aec``, order enforced)."""
    return parallel_to_aec(parallel_env(**kwargs))


def env(**kwargs):
    """The AEC env with the usual wrappers (``parallel_to_aec`` already enforces call order)."""
    return raw_env(**kwargs)
