"""UAV fleet task allocation with failures, repairs and preventive maintenance (PettingZoo
ParallelEnv), version 1.

The fleet of :mod:`uav_fleet_env.uav_fleet_v0` (same UAVs, components, hidden degradation and
missions), but a failure no longer ends the episode: the failed UAV goes to the hangar for repair
(or is lost, in ``attrition``), and UAVs may be sent to preventive maintenance. UAVs are *up* or
*down*; only up UAVs fly. The team's goal: cover as much mission distance as possible over
``max_cycles`` missions, net of repair and maintenance costs.

==========================  ===================================================================
Property                    Value
==========================  ===================================================================
Import                      ``from uav_fleet_env import uav_fleet_v1``
API                         ``parallel_env`` (native), ``env`` / ``raw_env`` (AEC)
Agents                      ``uav_0 ... uav_{N-1}``, ``N = n_uavs >= 1``, all of them in
                            ``env.agents`` until the end; with ``agent_death="remove"`` only
                            the up UAVs (outside PettingZoo's contract: they come back)
Action space (each agent)   ``Box(0, 1, (2,), float32)``: [share weight, maintenance request];
                            ``action_encoding="logit"``: ``Box([-5, 0], [5, 1], (2,), float32)``,
                            [share logit, maintenance request]
Observation space           ``Box(0, 1, (C + 7 + H,), float32)``; ``(C + 7 + N (C + 2) + H,)``
                            with ``observe_fleet=True``; ``H`` is the demand's forecast length
                            (``prescriptive``: 30; 0 in the other scenarios)
State space                 ``Box(0, 1, (N (C + 2) + 5 + H,), float32)``
Reward                      cooperative, the same for every agent: covered distance of the
                            mission if no UAV failed in it (else 0), minus repair and
                            maintenance costs
Termination                 when every UAV is lost (only where failures are not repaired:
                            ``attrition``)
Truncation                  after ``max_cycles`` missions
==========================  ===================================================================

**Scenarios** (``scenario=``; the values are in ``SCENARIOS`` of
:mod:`uav_fleet_env.core.maintenance`, the one place they are set; ``maintenance``'s costs are
the candidate of ``scripts/calibrate_v1.py`` with the largest headroom, ``docs/availability.md``):
``attrition`` (a failed UAV is lost for good, no preventive maintenance, no range
cap: v0 that goes on after the first failure; the episode terminates when no UAV is left),
``repair`` (corrective repair only, unlimited hangar, no range cap), ``maintenance`` (repair and
preventive maintenance sharing a small hangar, a range cap per UAV), ``prescriptive``
(``maintenance``'s hangar and repairs, visits at 100, with demand in lulls and surges seen 30
missions ahead and a range of ``200 / N`` per UAV: **Demand** below). Every field can be
overridden by the argument of the same name.

**One step is one mission** of distance ``D`` and cruise fraction ``p`` from v0's mission
generator (with a demand process, ``D`` is the demand's). Its events, in order:

1. UAVs whose time in the hangar is up come back, renewed, and queued repairs take the free
   slots (first failed first, ties by lowest index). This happens at the end of the previous
   step, so that the observation, and ``env.agents``, already show who is up for the mission.
2. Preventive maintenance requests of up UAVs take the remaining free slots, lowest agent index
   first; a request that does not fit is refused (the UAV flies; ``maintenance_refused``). An
   accepted request pays ``maintenance_cost`` and the UAV does not fly this mission.
3. The mission is flown by the up UAVs (allocation and range below); the wear of each component
   is v0's (:func:`uav_fleet_env.core.integrate_mission`); UAVs in the hangar advance one mission.
4. A UAV that has a component below 0 at the end of the mission has failed: ``repair_cost`` is
   paid for it and it joins the hangar queue (or is lost, in ``attrition``). Then 1. for the next
   mission.

So a UAV that fails in mission ``t`` and finds a free slot misses missions ``t+1 ...
t+repair_time`` and flies mission ``t+repair_time+1`` (its repair clock starts when it gets a
slot, later if it queues); a UAV whose maintenance starts in step ``t`` misses missions ``t ...
t+maintenance_time-1``.

**Allocation and range.** The allocation is over the UAVs that fly: weights of down UAVs (and of
UAVs starting maintenance this step) are ignored and the others normalised, ``a_i = w_i /
sum(w)``; all weights zero among them is an equal split among them; with no UAV up nothing flies
(reward 0). UAV ``i`` flies ``min(a_i D, uav_range)``, hovering the fraction ``1 - p`` of it and
cruising the fraction ``p`` (v0's split); the part of ``D`` no UAV flies is lost (not covered).
``uav_range=inf`` is no cap: every mission's distance is covered, as in v0. With a demand process
the range is at most ``demand.fleet_range / N`` (``env.sim.uav_range``: the smaller of the two).

**Demand** (``demand``: a :class:`uav_fleet_env.core.demand.DemandParams`, a dict of its fields,
or None; ``prescriptive``'s is ``DemandParams()``, the other scenarios have none). Missions come
in *lulls* and *surges* that alternate, each regime's length geometric (means ``mean_lull``,
``mean_surge`` missions), each mission's distance uniform over its regime's range
(``lull_distance``, ``surge_distance``; a distance above ``demand.surge_threshold`` is a surge's);
the cruise fractions stay the mission generator's. The fleet sees the upcoming mission (as in
every scenario) and a forecast of the ``forecast`` missions after it, exact, or with
``forecast_noise > 0`` each entry multiplied by ``max(0, 1 + forecast_noise * z)``, ``z``
standard normal, drawn anew at every mission. With ``fleet_range`` 200 and ``N`` UAVs, a surge
needs every UAV up, while in a lull a UAV in the hangar costs nothing: a policy that reads the
forecast can send UAVs to maintenance before a surge. The demand comes from a stream of its own
(the episode seed's fifth child), drawn whole at reset: it never depends on the actions, and the
fleet, cruise fractions, wear noise and new parts are those of the same episode seed without a
demand process.

**Failure and repair.** The whole distance reward of a mission in which any UAV fails is lost
(as in v0: the mission did not complete). A repaired UAV comes back with every *motor module*
(a hover motor's bearing and coil, or the pusher's bearing and coil) that had a component below 0
replaced by a new one: health 1.0 (not a draw of the initial-health scheme: a new part), factor
``DegradationParams.initial_factor``, a fresh onset threshold and severity drawn as
:func:`uav_fleet_env.core.streams.draw_fleets` draws them. Every other module keeps its health,
factor and hidden parameters. Parts are swapped when the UAV comes back: while it is down its
healths stay as they were when it left (it does not wear), so a UAV in repair shows the failed
component at 0 (raw value below 0 in the infos). In ``attrition`` (``repair_time=None``) a failed
UAV is lost: it never comes back and takes no hangar slot.

**Preventive maintenance.** An up UAV requests it with its action; if accepted (step 2), it is in
the hangar for ``maintenance_time`` missions (``< repair_time``), costs ``maintenance_cost`` and
renews the whole UAV (every component new, as above). Where the scenario has no preventive
maintenance (``maintenance_time=None``: ``attrition``, ``repair``), requests are ignored: the UAV
flies, and ``maintenance_ignored`` is set in its info.

**Hangar.** At most ``hangar_slots`` UAVs are in the hangar (repair or maintenance) at once
(``None``: unlimited). Failed UAVs always enter the queue, FIFO; a queued UAV is down and its
repair clock starts when it gets a slot. Queued repairs take freed slots before any maintenance
request can, so while the queue is not empty every request is refused.

**Renewal randomness.** UAV ``i``'s ``k``-th renewal (repair or maintenance) uses the ``k``-th
draw of UAV ``i``'s own renewal stream, and every draw is a whole new UAV's hidden parameters
(``C`` components), whatever part of it is used: which parts a policy renews never shifts the
draws of another renewal, so every policy meets the same missions, wear noise and new parts
(common random numbers).

**Reward** (distance units, the team's; every agent in the step's dicts gets the same value):
``mission_reward - repair_costs - maintenance_costs`` where ``mission_reward`` is the covered
distance ``sum_i min(a_i D, uav_range)`` if no flying UAV failed in the mission, else 0;
``repair_costs`` is ``repair_cost`` times the UAVs that failed in it (in ``attrition``: lost);
``maintenance_costs`` is ``maintenance_cost`` times the maintenance visits started in the step.
The infos carry the three terms.

**agent_death.** ``"mask"`` (default): every agent stays in ``env.agents`` the whole episode,
observes its availability, and must act; the actions of down agents are validated, then ignored
(libraries with fixed agent sets send them); every agent gets the reward; the flags are all False
until the episode ends (then all terminated or all truncated). This is PettingZoo's contract:
``parallel_api_test`` and ``api_test`` pass (``tests/test_pettingzoo_conformance.py``).

``"remove"``: ``env.agents`` is the up UAVs (``possible_agents`` is fixed). A UAV that goes down
leaves ``env.agents`` at the end of the step: it is in that step's dicts with ``truncated=True``
(it will be back: bootstrap) or ``terminated=True`` (lost). When it is back it rejoins
``env.agents`` and appears in the dicts of the step it came back in (flags False, its first
observation; like every agent there, it gets the step's team reward, although it did not fly):
the dicts of a step (observations, rewards, flags, infos) hold the agents that acted in it and
those that came back at its end. When no UAV is up and the episode is not over, the step goes on
flying the following missions (with no UAV, so reward 0 and no cost: nothing is lost) until one is
back or the horizon is reached, so ``env.agents`` is empty only when the episode is over
(``missions_skipped`` in the infos; one step is then several missions). Actions are required from
exactly the agents in ``env.agents``: an action for an agent not in it (down) or a missing one is a
``ValueError`` naming them. A UAV that comes back is an agent revived after it was done, which is
outside PettingZoo's contract: ``parallel_api_test`` refuses it ("agent cannot be revived once
dead"; it passes where no UAV comes back, as in ``attrition``, where a failed UAV is lost), RLlib
and Tianshou cannot follow it, TorchRL only through a wrapper (``docs/integrations.md``);
``black_death_v0`` gives its UAVs fixed slots for vector envs.

**Actions.** ``step`` takes a dict ``{agent: action}``. Agent ``i``'s action is two real numbers
``[w_i, m_i]`` of any integer or floating dtype, in any shape holding exactly two elements
(``(2,)`` as in the action space, ``(1, 2)``, ``(2, 1)``): the share weight ``w_i >= 0`` (read as
in v0: weights above 1 are weights; NaN, inf and negative weights are a ``ValueError``) and the
maintenance request, *requested iff* ``m_i > 0.5`` (a ``Box`` rather than a ``Dict`` or
``MultiDiscrete`` space: it is what SB3, TorchRL, Tianshou and RLlib drive; NaN is a
``ValueError``). A size other than 2 is a ``ValueError``; bools, strings, bytes, complex numbers,
None and other objects are a ``TypeError``, each naming the agent.

With ``action_encoding="logit"`` the first number is a share logit ``l_i`` in ``[-5, 5]``
(``LOGIT_BOUND`` of :mod:`uav_fleet_env.allocation`; beyond it clipped to it; NaN and inf are a
``ValueError`` naming the agent and the option) and the allocation is the softmax over the UAVs
that fly, ``a_i = exp(l_i) / sum_{j flies} exp(l_j)``, 0 for the others (down, or starting
maintenance): every action is an allocation of its own up to a common shift of the flying UAVs'
logits, and no weight-0 corner collapses onto the equal split (v0's docstring says why that
matters). The maintenance request is unchanged (``m_i > 0.5``, Box ``[0, 1]``).

**Observation of agent i** (``C = 2 * n_hover_motors + 2``, ``h = n_hover_motors``):

==============  ==============================================  ==============  ======
Index           Meaning                                         Unit            Range
==============  ==============================================  ==============  ======
[0, C)          own component healths, v0's order               health          [0, 1]
C               upcoming mission's hover distance               max_distance    [0, 1]
C+1             upcoming mission's cruise distance              max_distance    [0, 1]
C+2             own availability: 1 up, 0 down                  flag            {0, 1}
C+3             own missions until back (clipped; 0 if up,      ``back_scale``  [0, 1]
                1 if lost)
C+4             UAVs in the hangar                              ``slots``       [0, 1]
C+5             failed UAVs queued for the hangar               N               [0, 1]
C+6             missions elapsed                                horizon         [0, 1]
[C+7, C+7+NC)   all UAVs' healths (only ``observe_fleet``)      health          [0, 1]
next N          all UAVs' availability (idem)                   flag            {0, 1}
next N          all UAVs' missions until back (idem)            ``back_scale``  [0, 1]
last H          forecast distances of the ``H`` missions after  max_distance    [0, 1]
                the upcoming one, nearest first (only with a
                demand process; clipped)
==============  ==============================================  ==============  ======

Healths are clipped to [0, 1] (raw values in the infos). ``back_scale`` is ``repair_time`` (else
``maintenance_time``, else 1); ``slots`` is ``hangar_slots``, or ``N`` when unlimited. The
missions until back of a queued UAV are exact (its wait plus ``repair_time``), and above
``repair_time`` they read 1. The forecast is the last ``H = demand.forecast`` entries, so every
other entry keeps its index (without a demand process ``H = 0``: the observation is the one
before demand existed, bit for bit); it is ``env.sim.forecast()[0] / max_distance`` in float32,
clipped to [0, 1] (a distance never exceeds ``max_distance``; a noisy forecast may), the same in
every agent's observation.

**State** (``N (C + 2) + 5 + H`` entries): ``[0, NC)`` every UAV's clipped healths in agent order,
``[NC, NC+N)`` every UAV's availability, ``[NC+N, NC+2N)`` every UAV's missions until back (as in
the observation), then hangar occupancy (/ ``slots``), queued repairs (/ N), the upcoming hover
and cruise distance (/ ``max_distance``) and missions elapsed (/ ``max_cycles``); then
``[N (C + 2) + 5, N (C + 2) + 5 + H)``: the forecast, as the observation's last ``H``
entries.

**Infos** (the same keys at reset and at every step). Per agent: ``health`` (raw healths, float64
array), ``share`` (allocation used, 0 if it did not fly), ``hover_distance``,
``cruise_distance``, ``flown_distance`` (this mission), ``flew``, ``failed`` (in this mission),
``failed_component`` (its component that crossed 0 first, or -1), ``maintenance_requested`` (the
decoded request), ``maintenance_started``, ``maintenance_refused``, ``maintenance_ignored``,
``returned`` (came back at the end of this step, renewed), ``up`` (for the next mission),
``down_for`` (missions until back: 0 if up, -1 if lost), ``lost``. The team's, in every agent's
info: ``mission_distance`` (D), ``covered_distance``, ``mission_reward``, ``repair_costs``,
``maintenance_costs``, ``reward`` (of the step), ``failures``, ``maintenance_count`` (started),
``hangar_occupancy``, ``queued_repairs``, ``missions_elapsed``, ``missions_skipped``. Availability
fields describe the moment of the observation; the others the mission flown in the step.

**Arguments.**

- ``scenario`` (str, ``"maintenance"``): ``"attrition"``, ``"repair"``, ``"maintenance"`` or
  ``"prescriptive"``; an unknown name is a ``ValueError`` with a did-you-mean hint.
- ``max_cycles`` (int in ``[1, MAX_MISSIONS]``), ``repair_time`` (int in ``[1, MAX_MISSIONS]``,
  or None: failed UAVs are lost), ``repair_cost`` (in ``[0, MAX_COST]``), ``maintenance_time``
  (int in ``[1, MAX_MISSIONS]`` and < ``repair_time``, or None: no preventive maintenance),
  ``maintenance_cost`` (in ``[0, MAX_COST]``), ``hangar_slots`` (int >= 1, or None: unlimited),
  ``uav_range`` (> 0, ``inf`` allowed): each defaults to the scenario's value
  (``FROM_SCENARIO``) and is validated, a ``ValueError`` or ``TypeError`` naming the field and
  the bound it breaks (see :class:`uav_fleet_env.core.maintenance.MaintenanceParams`). The
  bounds, in :mod:`uav_fleet_env.core.maintenance`: ``MAX_COST = 1e12`` distance units (a
  million of the longest missions) keeps every reward term finite, in float32 too, for any
  fleet the memory guard allows (at most ``MAX_UAVS``, about 1.08 million UAVs: every UAV
  failing in one mission costs at most about 1.1e18, an episode at most about 1.1e30);
  ``MAX_MISSIONS = 10**12`` keeps every count of missions (the hangar clocks, a queued UAV's
  missions until back, the queue's order) within the core's int64.
- ``demand`` (a ``DemandParams``, a dict of its fields, or None: no demand process; default the
  scenario's): an unknown field is a ``TypeError`` listing the valid ones; a bad value a
  ``ValueError`` or ``TypeError`` naming the field (a range inverted or negative, a surge not
  above the lull, ``mean_lull``/``mean_surge`` below 1, a negative ``forecast_noise``,
  ``fleet_range <= 0``); a ``forecast`` beyond ``max_cycles`` and surges beyond
  ``max_distance`` (the observations' scale) are ``ValueError`` naming both.
- ``n_uavs`` (int, 4), ``max_distance`` (float, 200), ``n_hover_motors`` (int, 4),
  ``degradation``, ``mission``, ``observe_fleet`` (bool, False), ``render_mode`` (None,
  ``"human"``, ``"ansi"``: the health table with each UAV's status, ``"rgb_array"``: v0's heat
  map with a status column, each UAV's status and last share, and hatched rows for UAVs not up;
  with a demand process the title's second line says whether the upcoming mission is a surge and
  how many missions later the forecast's next surge is): as in v0 otherwise.
  The memory guard is v0's (``MAX_FLEET_BYTES``, 2 GiB per fleet): about 233 000 UAVs, or about
  3000 with ``observe_fleet=True``.
- ``agent_death`` (str, ``"mask"``): ``"mask"`` or ``"remove"`` (above).
- ``action_encoding`` (str, ``"weight"``): ``"weight"`` or ``"logit"`` (**Actions**); another
  value is a ``ValueError`` naming the option.

Unknown keyword arguments raise ``TypeError`` with a did-you-mean hint, and so does a value of
the wrong type, naming the argument (as in v0).

**Seeding.** ``reset(seed=s)`` fixes the episode: an episode seed spawns the fleet, mission and
noise streams (the very ones of v0: episode ``s`` of v1 starts with the fleet and missions of
episode ``s`` of v0) and a renewal stream, none of which depends on the actions. Later ``reset()``
calls without a seed continue deterministically. ``env.sim`` is the batched core
(:class:`uav_fleet_env.core.maintenance.MaintainedFleets`, a batch of one): ``reset(seed=s)``
runs episode ``s`` of ``MaintainedFleets.reset([..., s, ...])``.

>>> from uav_fleet_env import uav_fleet_v1
>>> env = uav_fleet_v1.parallel_env(n_uavs=2)  # scenario "maintenance"
>>> obs, infos = env.reset(seed=0)
>>> obs["uav_0"].shape
(17,)
>>> obs, rewards, terms, truncs, infos = env.step({"uav_0": [1.0, 0.0], "uav_1": [0.5, 1.0]})
>>> infos["uav_1"]["maintenance_started"], infos["uav_1"]["up"], env.agents
(True, False, ['uav_0', 'uav_1'])
>>> round(infos["uav_0"]["mission_distance"], 2), infos["uav_0"]["flown_distance"]
(135.44, 80.0)
>>> rewards["uav_0"], infos["uav_0"]["maintenance_costs"]
(-220.0, 300.0)

**Version history.**

- v1: availability (failure, repair, preventive maintenance, a hangar), a range per UAV,
  ``max_cycles``-long episodes, scenarios, ``agent_death``; the batched core ``MaintainedFleets``.
  The default ``agent_death`` was ``"remove"`` until issue 28 and is ``"mask"`` since (the mode
  that passes PettingZoo's API tests); pass ``agent_death="remove"`` for the former behaviour.
  Issue 29 added the ``prescriptive`` scenario and the ``demand`` argument, and the forecast as
  the last entries of the observation and the state (the other scenarios unchanged, bit for
  bit).
- v0: initial release (closed-form wear integration, per-episode hidden parameters per UAV and
  component, action-independent random streams).
"""

from pettingzoo.utils.conversions import parallel_to_aec

from .checks import check_kwargs
from .core.maintenance import FROM_SCENARIO, build_maintained_fleets
from .parallel_env import AGENT_DEATH_MODES, FleetParallelEnv

__all__ = [
    "AGENT_DEATH_MODES",
    "FROM_SCENARIO",
    "FleetParallelEnv",
    "env",
    "parallel_env",
    "raw_env",
]

ARGUMENTS = (FleetParallelEnv.__init__, build_maintained_fleets)
"""Where this task's keyword arguments are defined: the env's own, then its core builder's."""
NOT_ARGUMENTS = ("task",)


def parallel_env(**kwargs) -> FleetParallelEnv:
    """The native ParallelEnv (see the module docstring for every argument)."""
    check_kwargs(ARGUMENTS, kwargs, without=NOT_ARGUMENTS)
    return FleetParallelEnv(task="uav_fleet_v1", **kwargs)


def raw_env(**kwargs):
    """The AEC view of :func:`parallel_env` (``parallel_to_aec``, order enforced)."""
    return parallel_to_aec(parallel_env(**kwargs))


def env(**kwargs):
    """The AEC env with the usual wrappers (``parallel_to_aec`` already enforces call order)."""
    return raw_env(**kwargs)
