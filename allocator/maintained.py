"""The set allocator with its maintenance head on ``uav_fleet_v1`` (issue 17): what it sees,
the batched fleets it trains on, and the :class:`~baselines.availability.FleetPolicy` that flies
it through the v1 paired harness.

One :class:`MaintainedRows` builds the rows in training and in evaluation alike: the renewing
wear filter of the v1 baselines (a renewed part starts afresh), the set rows of
``allocator.features.uav_features`` over the UAVs that are up, and the v1 columns of
``allocator.features.maintenance_rows``. The policy's shares (direct actions; residual ones
fly the rule's, :meth:`MaintainedRows.shares`) and requests go to the simulator (it drops the
weights of UAVs that do not fly and refuses requests beyond the free hangar slots, lowest index
first); the filter is told what each UAV really flew.
"""

from __future__ import annotations

import dataclasses
import warnings
from collections.abc import Callable, Mapping, Sequence
from typing import Any

import numpy as np

from allocator.env import AllocatorStep, slot_counts
from allocator.features import (
    FeatureConfig,
    forecast_columns,
    maintenance_rows,
    prognostic_features,
    uav_features,
)
from allocator.set_sac import SetSACAgent
from allocator.shipped import ShippedActor
from baselines.availability import (
    AvailabilityObservation,
    ComposedPolicy,
    FleetPolicy,
    RenewingWearFilter,
    flown_distance,
    flying_uavs,
    missions_left,
)
from baselines.forecast import forecast_deadlines
from baselines.harness import evaluate_availability
from baselines.registry import make_fleet_policy
from baselines.stats import paired_ci
from uav_fleet_env.core.maintenance import (
    MaintainedFleets,
    MaintenanceOutcome,
    MaintenanceParams,
    scenario_params,
)
from uav_fleet_env.observation import fleet_state

SeedSource = Callable[[int], list[np.random.SeedSequence]]
REFERENCE_POLICY = "wear_aware+life10"
"""The baseline an evaluation is paired against where :data:`REFERENCE_POLICIES` names none: the
best tuned non-privileged policy of the ``maintenance`` scenario (docs/availability.md)."""
REFERENCE_POLICIES = {"prescriptive": "wear_aware+deadline10"}
"""Per scenario, the best tuned rule (``results/baselines-prescriptive.json``: the planner is
not a rule to be paired against, it is the learner's witness)."""


RESIDUAL_SHARES = False
"""Whether residual actions on ``uav_fleet_v1`` correct the rule's shares too, or only its
requests (the shares fly as the rule's: ``prescriptive``'s headroom is the visits' timing, and
learned residual shares made 8 to 13 failures per episode where the rule makes none, in two
development runs 500 updates after the critic burn-in; docs/set_allocator.md)."""


PLANNERS = {"prescriptive": "lookahead+margin2"}
"""Per scenario, the non-privileged planner (``results/baselines-prescriptive.json``): the witness
of its headroom, and what residual actions with ``features.v1_prior`` 'planner' correct."""


def reference_policy(scenario: str) -> str:
    """The baseline a learner on ``scenario`` is paired against."""
    return REFERENCE_POLICIES.get(scenario, REFERENCE_POLICY)


def residual_prior(features: FeatureConfig, scenario: str | None) -> str | None:
    """The policy a v1 head's residual actions correct (``features.v1_prior``: its scenario's
    :func:`reference_policy`, or its planner of :data:`PLANNERS`), None for direct actions; a
    ``ValueError`` where residual actions have no known scenario, or it has no planner."""
    if features.action != "residual":
        return None
    if scenario is None:
        raise ValueError(
            "residual actions on uav_fleet_v1 correct their scenario's tuned rule or planner: the "
            "scenario they were trained on is not known"
        )
    if features.v1_prior == "rule":
        return reference_policy(scenario)
    if scenario not in PLANNERS:
        raise ValueError(
            f"features.v1_prior 'planner': scenario {scenario!r} has no planner (those with one: "
            f"{', '.join(PLANNERS)})"
        )
    return PLANNERS[scenario]


def accepted_requests(requests: np.ndarray, obs: AvailabilityObservation) -> np.ndarray:
    """(B, N) bool: the requests the simulator accepts, the up UAVs' in index order up to the
    hangar's free slots (``uav_fleet_env.uav_fleet_v1``, step 2); none where the scenario has
    no preventive maintenance (``repair``: requests are ignored, the UAV flies)."""
    return obs.up & ~flying_uavs(requests, obs)


def check_scenario(trained: str, flown: MaintenanceParams) -> None:
    """Refuse to fly a maintenance head trained on the v1 scenario ``trained`` on ``flown``
    settings that its rows (:class:`MaintainedRows`) read otherwise, and warn of the others.

    The rows read the horizon (the fraction of the episode left), the hangar's slots (how many
    are free), whether there is preventive maintenance (without it no slot is free and
    requests are ignored) and whether there is a demand forecast and how long
    (:func:`~allocator.features.forecast_columns`): other values change what the policy sees,
    a ``ValueError`` naming each, the checkpoint's value and the env's. The costs, the repair
    and maintenance times and the range reach it only through what happens (the filter reads
    the env's range to know what each UAV flew): the policy flies, with a ``UserWarning``
    naming each difference, as it was learned for other ones."""
    try:
        params = scenario_params(trained)
    except ValueError as err:
        raise ValueError(
            f"the allocator was trained on uav_fleet_v1 scenario {trained!r}, which this "
            f"version does not have: {err}"
        ) from None
    read: list[str] = []
    other: list[str] = []
    for field in dataclasses.fields(MaintenanceParams):
        mine, theirs = getattr(params, field.name), getattr(flown, field.name)
        if mine == theirs:
            continue
        seen = (
            field.name in ("max_cycles", "hangar_slots")
            or (field.name == "maintenance_time" and (mine is None) != (theirs is None))
            or (field.name == "demand" and _forecast(mine) != _forecast(theirs))
        )
        (read if seen else other).append(f"{field.name}: checkpoint {mine!r}, env {theirs!r}")
    if read:
        raise ValueError(
            f"the allocator was trained on uav_fleet_v1 scenario {trained!r}, and this env "
            f"changes what its rows read (the fraction of the horizon left, the hangar's free "
            f"slots, whether there is preventive maintenance, the demand forecast): "
            f"{'; '.join(read)}; fly it on the checkpoint's values"
        )
    if other:
        warnings.warn(
            f"the allocator was trained on uav_fleet_v1 scenario {trained!r}; this env differs "
            f"in settings its rows do not read (it flies, but was learned for the checkpoint's): "
            f"{'; '.join(other)}",
            UserWarning,
            stacklevel=3,
        )


def _forecast(demand: Any) -> tuple[int, float] | None:
    """What the rows read of a scenario's demand (the forecast's length, and the fleet's range
    its windows are over), None without a demand process."""
    return None if demand is None else (int(demand.forecast), float(demand.fleet_range))


class MaintainedRows:
    """Set rows of a batch of ``uav_fleet_v1`` fleets, and the wear filter behind them."""

    def __init__(self, features: FeatureConfig, rule: str | None = None) -> None:
        self.config = features
        self._filter = RenewingWearFilter()
        self._rule: ComposedPolicy | None = None
        self._fresh = True
        if features.action == "residual":
            if rule is None:
                raise ValueError(
                    "residual actions on uav_fleet_v1 correct the scenario's tuned rule "
                    "(reference_policy): name it (rule=...)"
                )
            composed = make_fleet_policy(rule)
            if not isinstance(composed, ComposedPolicy) or composed.wear_filter is None:
                raise ValueError(
                    f"the residual prior {rule!r} must be a non-privileged rule that reads the "
                    "wear filter (wear_aware+<rule>)"
                )
            self._rule = composed.reading(self._filter)
        self.prior: np.ndarray | None = None  # the rule's shares of the last rows (residual)
        self._weights: np.ndarray | None = None  # its weights before the requests (residual)

    def reset(self, n_uavs: int) -> None:
        if n_uavs != self.config.size:
            self.config = self.config.for_fleet(n_uavs)
        self._filter.reset()
        self._fresh = True  # the rule learns the batch size from the first rows

    def rows(self, obs: AvailabilityObservation) -> np.ndarray:
        """(B, N, uav_dim + v1_columns(forecast, residual)) raw rows for the upcoming decision
        (updates the filter with the last mission: call once per decision)."""
        asked = None
        if self._rule is None:
            self.remaining = remaining = self._filter.remaining(obs)
        else:
            if self._fresh:
                self._rule.reset(*obs.up.shape)  # it resets the filter it shares: still fresh
                self._fresh = False
            weights, asks = self._rule.decide(obs)  # it reads the filter: once per decision
            self._weights = weights
            self.remaining = remaining = self._rule.estimate()
            w = np.where(flying_uavs(asks, obs), self._rule.planned(weights, asks, obs), 0.0)
            total = w.sum(axis=1, keepdims=True)
            self.prior = np.divide(w, total, out=np.zeros_like(w), where=total > 0)
            asked = asks & obs.up
        view = obs.v0_view()
        extra, _ = prognostic_features(remaining, view, self.config, obs.up)
        state = fleet_state(view.health, view.hover, view.cruise, view.mission.max_distance)
        flat = np.concatenate([state, extra.astype(np.float32)], axis=1)
        rows = uav_features(flat, self.config, self.prior, obs.up)
        sim = obs.sim
        params = sim.params
        time_left = 1.0 - obs.missions_elapsed / params.max_cycles
        # no slot a request could take where the scenario has no preventive maintenance; with
        # one slot (every scenario's) the count is the free fraction
        free = obs.free_slots * float(params.preventive)
        ahead = None
        if params.demand is not None:
            distances = np.concatenate([(obs.hover + obs.cruise)[:, None], obs.forecast], axis=1)
            p = float(np.mean(sim.mission_params.cruise_fraction_range))
            dead = forecast_deadlines(
                remaining, sim.layout, obs.up, distances, p, sim.uav_range, sim.mean_distance
            )
            ahead = forecast_columns(dead, obs.forecast, params.demand.fleet_range)
        return maintenance_rows(rows, missions_left(remaining, obs), time_left, free, ahead, asked)

    def shares(
        self, action: np.ndarray, requests: np.ndarray, obs: AvailabilityObservation
    ) -> np.ndarray:
        """(B, N) the share weights the policy's ``action`` (B, N) flies with its ``requests``
        (B, N): the action itself (direct), or on residual actions the rule's weights of the
        last rows as it would fly them with these requests (a UAV the rule sends to the hangar
        but the policy does not flies its weight: deferring a visit keeps it flying), times
        the action where :data:`RESIDUAL_SHARES` (the uniform action flies the rule)."""
        if self._rule is None:
            return action
        assert self._weights is not None, "rows() first"
        planned = self._rule.planned(self._weights, np.asarray(requests, bool), obs)
        return planned * np.asarray(action, float) if RESIDUAL_SHARES else planned

    def state_dict(self) -> dict[str, Any]:
        state: dict[str, Any] = {"filter": self._filter.state_dict()}
        if self._rule is not None and self._weights is not None:  # the decision under way
            state.update(prior=self.prior, weights=self._weights, remaining=self.remaining)
        return state

    def load_state_dict(self, state: Mapping[str, Any]) -> None:
        last = state["filter"]["last"]
        if self._rule is not None and last is not None:  # mid-episode: the rule is under way
            self._rule.reset(*np.shape(last)[:2])
            self._fresh = False
            self.prior, self._weights = np.array(state["prior"]), np.array(state["weights"])
            self.remaining = np.array(state["remaining"])
            self._rule.restore(self.remaining)
        self._filter.load_state_dict(state["filter"])

    def restart(self, obs: AvailabilityObservation, slots: np.ndarray) -> None:
        """The fleets ``slots`` began new episodes (``obs``: after their reset): their filter
        starts afresh, the others' stands (:meth:`RenewingWearFilter.restart`)."""
        if self._rule is not None:
            raise ValueError(
                "residual actions on uav_fleet_v1 need fleets that end together: the rule they "
                "correct does not restart one fleet of its batch"
            )
        self._filter.restart(obs, slots)

    def record(self, shares: np.ndarray, requests: np.ndarray, obs: AvailabilityObservation):
        """Fold in the mission just decided: what each UAV flies of ``shares`` (B, N) once the
        accepted ``requests`` (B, N) are in the hangar (the simulator's normalisation and
        range cap)."""
        flying = obs.up & ~accepted_requests(requests, obs)
        self._filter.record(flown_distance(shares, flying, obs), obs)


def split_action(action: np.ndarray, n: int) -> tuple[np.ndarray, np.ndarray]:
    """(shares (B, n), bool requests (B, n)) of a maintenance agent's ``(B, 2 n)`` actions."""
    action = np.asarray(action)
    if action.ndim != 2 or action.shape[1] != 2 * n:
        raise ValueError(
            f"maintenance actions must have shape (B, {2 * n}) (shares, then requests), got "
            f"{action.shape}"
        )
    if not np.isfinite(action).all():
        raise ValueError("maintenance actions contain NaN or inf")
    return action[:, :n], action[:, n:] > 0.5


def act_on_up(act: Callable[[np.ndarray], np.ndarray], obs: np.ndarray, width: int) -> np.ndarray:
    """(B, width) actions of ``act`` for the rows of ``obs`` (B, N, F) with a UAV up, zeros for
    the others: a fleet with every UAV down has nothing to decide (nothing flies)."""
    out = np.zeros((obs.shape[0], width), np.float32)
    some = obs[..., -1].max(axis=1) > 0.5
    if some.any():
        out[some] = act(obs[some])
    return out


class MaintainedSetAllocatorEnv:
    """``num_envs`` ``uav_fleet_v1`` fleets over ``n_uavs_list`` (one batched simulator per
    size, slots split as :class:`~allocator.env.SetAllocatorEnv`'s), seen as padded set rows.

    Every episode lasts the scenario's horizon, so all fleets end together and start again
    together. The time left is in each row, so the horizon is a true end of the episode: the
    last transition is ``terminated`` (no bootstrap, as Pardo et al. 2018 argue for a
    time-aware state).

    A fleet whose UAVs are all down has no decision to make (nothing flies, nothing is paid):
    its transition runs from its last decision to its next (``ready``: the transitions
    complete after a step, to store, with the missions each spans, so that the target
    discounts a wait of k missions by ``gamma ** k``), and the networks never see a fleet
    without a UAV up.

    The requests stored are the ones the simulator accepted (:func:`accepted_requests`): with
    one free slot and two requests the lower index goes, which an order-free critic could not
    tell from the requests made."""

    def __init__(
        self, features: FeatureConfig, n_uavs_list: Sequence[int], num_envs: int,
        params: MaintenanceParams, next_seeds: SeedSource, rule: str | None = None,
    ) -> None:  # fmt: skip
        if features.action == "residual" and params.repair_time is None:
            raise ValueError(
                "residual actions on uav_fleet_v1 need fleets that end together (a scenario "
                "with repairs): the rule they correct does not restart one fleet of its batch"
            )
        self.counts = slot_counts(list(n_uavs_list), num_envs)
        self.n_uavs_list = tuple(int(n) for n in n_uavs_list)
        self.n_max = max(self.n_uavs_list)
        self.params = params
        self.sims = [MaintainedFleets(n, params) for n in self.n_uavs_list]
        self.rows = [MaintainedRows(features.for_fleet(n), rule) for n in self.n_uavs_list]
        self._next_seeds = next_seeds
        self._starts = np.cumsum([0, *self.counts])
        self._obs: list[AvailabilityObservation] = []
        self._rules: dict[int, ComposedPolicy] = {}  # rule_actions' policies, per size
        self._steps = 0  # steps since the episodes began, and at the rules' last decision
        self._rule_step = -1

    @property
    def num_envs(self) -> int:
        return int(self._starts[-1])

    def _pad(self, rows: np.ndarray) -> np.ndarray:
        out = np.zeros((rows.shape[0], self.n_max, rows.shape[2]), np.float32)
        out[:, : rows.shape[1]] = rows
        return out

    def _observe(self) -> np.ndarray:
        self._obs = [AvailabilityObservation.of(sim) for sim in self.sims]
        return np.concatenate(
            [self._pad(r.rows(o)) for r, o in zip(self.rows, self._obs, strict=True)]
        )

    def reset(self) -> np.ndarray:
        self._start([self._next_seeds(count) for count in self.counts])
        return self._current

    def _start(self, seeds: list[list[np.random.SeedSequence]]) -> None:
        self._seeds = seeds
        self._rules, self._steps, self._rule_step = {}, 0, -1
        self._held = np.zeros(sum(len(g) for g in seeds), bool)  # a transition awaits its next
        for sim, rows, group in zip(self.sims, self.rows, seeds, strict=True):
            sim.reset(group)
            rows.reset(sim.n_uavs)
        self._current = self._observe()
        self._from = np.zeros_like(self._current)  # the held transitions' rows, action, reward
        self._action = np.zeros((self.num_envs, 2 * self.n_max), np.float32)
        self._reward = np.zeros(self.num_envs, np.float32)
        self._missions = np.zeros(self.num_envs, np.int64)

    def observe(self) -> np.ndarray:
        if not self._obs:
            raise RuntimeError("the fleets have no episode yet: reset() first")
        return self._current

    def step(self, action: np.ndarray) -> AllocatorStep:
        if not self._obs:
            raise RuntimeError("the fleets have no episode yet: reset() first")
        action = np.array(action, np.float32)  # its requests become the accepted ones
        if action.shape != (self.num_envs, 2 * self.n_max):
            raise ValueError(
                f"actions must have shape {(self.num_envs, 2 * self.n_max)} (shares, then "
                f"requests, padded to {self.n_max} UAVs), got {action.shape}"
            )
        bad = ~np.isfinite(action).all(axis=1) | (action[:, : self.n_max] < 0).any(axis=1)
        if bad.any():
            raise ValueError(
                f"actions of fleet slot(s) {np.flatnonzero(bad)[:5].tolist()} are NaN, inf or "
                "negative shares: shares must be finite weights >= 0"
            )
        rewards = []
        self._steps += 1
        for g, (sim, rows, seen) in enumerate(zip(self.sims, self.rows, self._obs, strict=True)):
            part = action[self._starts[g] : self._starts[g + 1]]
            n = sim.n_uavs
            asks = part[:, self.n_max : self.n_max + n] > 0.5
            shares = rows.shares(part[:, :n], asks, seen)  # residual: on the rule's
            rows.record(shares, asks, seen)
            part[:, self.n_max : self.n_max + n] = accepted_requests(asks, seen)
            out: MaintenanceOutcome = sim.step(shares.astype(float), asks)
            rewards.append(out.reward)
        final = self._observe()
        reward = np.concatenate(rewards)
        ended = np.zeros(0, np.int64)
        missions = np.zeros(0, np.int64)
        done = np.concatenate([sim.done for sim in self.sims])
        self._gather(action, reward, final, done)
        obs = final
        if done.any():
            ended = np.flatnonzero(done)
            missions = np.concatenate([sim.missions_elapsed for sim in self.sims])[done]
            # every fleet at once (the scenarios with a fixed horizon), or those that ended
            # (attrition: each at its own mission) while the others fly on
            obs = self.reset() if done.all() else self._restart(final)
        self._current = obs
        return AllocatorStep(
            obs=obs, reward=reward, terminated=done,
            truncated=np.zeros_like(done), final_obs=final, ended=ended, missions=missions,
        )  # fmt: skip

    def rule_actions(self, name: str, quiet: np.ndarray | None = None) -> np.ndarray:
        """(num_envs, 2 n_max) the actions of the baseline ``name`` (``baselines.registry``,
        e.g. the scenario's :func:`reference_policy`) for the upcoming decision: its shares and
        the requests it makes, padded as :meth:`step` takes them (warm-up demonstrations); the
        fleet slots ``quiet`` (num_envs,) bool make no request and fly the rule's shares
        without (run to failure).

        Its policies, one per size, follow the fleets with their own wear filters, so they must
        decide every step from the episodes' start: a ``RuntimeError`` otherwise. Not for
        fleets that end each at its own mission (``attrition``: refused)."""
        if not self._obs:
            raise RuntimeError("the fleets have no episode yet: reset() first")
        if self.params.repair_time is None:
            raise ValueError(
                "rule_actions needs fleets that end together (a scenario with repairs): a rule's "
                "wear filter does not restart one fleet of its batch"
            )
        if self._rule_step == -2:
            raise RuntimeError(
                "rule_actions must decide every step from the episodes' start (its wear filter "
                "follows the fleets), and these fleets were restored mid-episode"
            )
        if self._rule_step != self._steps - 1:
            raise RuntimeError(
                f"rule_actions must decide every step from the episodes' start (its wear filter "
                f"follows the fleets): this is step {self._steps}, its last was {self._rule_step}"
            )
        out = np.zeros((self.num_envs, 2 * self.n_max), np.float32)
        for g, (sim, seen, rows) in enumerate(zip(self.sims, self._obs, self.rows, strict=True)):
            if g not in self._rules:
                made = make_fleet_policy(name)
                if not isinstance(made, ComposedPolicy):
                    raise ValueError(f"rule_actions flies a rule (<allocation>+<rule>): {name!r}")
                self._rules[g] = made
                made.reset(sim.batch_size, sim.n_uavs)
            rule = self._rules[g]
            weights, asks = rule.decide(seen)
            if quiet is not None:
                asks = asks & ~quiet[self._starts[g] : self._starts[g + 1], None]
            weights = rule.commit(weights, asks, seen)  # its filter told what flies
            # as shares of the UAVs that fly (the simulator's normalisation): a clone fits them
            flying = seen.up & ~accepted_requests(asks, seen)
            w = np.where(flying, np.asarray(weights, float), 0.0)
            total = w.sum(axis=1, keepdims=True)
            shares = np.divide(w, total, out=np.zeros_like(w), where=total > 0)
            if rows.prior is not None:  # residual actions: the uniform one flies the rule
                shares = seen.up / np.maximum(seen.up.sum(axis=1, keepdims=True), 1)
            part = out[self._starts[g] : self._starts[g + 1]]
            part[:, : sim.n_uavs] = shares
            part[:, self.n_max : self.n_max + sim.n_uavs] = asks
        self._rule_step = self._steps
        return out

    def _restart(self, final: np.ndarray) -> np.ndarray:
        """New episodes in the fleets that ended (their seeds drawn in slot order, as a whole
        reset draws them); the rows of ``final`` but for theirs (the others' filters read the
        last mission already: they are not read again)."""
        obs = final.copy()
        for g, (sim, rows) in enumerate(zip(self.sims, self.rows, strict=True)):
            slots = np.flatnonzero(sim.done)
            if not slots.size:
                continue
            seeds = self._next_seeds(slots.size)
            sim.reset_fleets(slots, seeds)
            self._obs[g] = seen = AvailabilityObservation.of(sim)
            rows.restart(seen, slots)
            obs[self._starts[g] : self._starts[g + 1]] = self._pad(rows.rows(seen))
            for i, seed in zip(slots.tolist(), seeds, strict=True):
                self._seeds[g][i] = seed
        return obs

    def _gather(
        self, action: np.ndarray, reward: np.ndarray, final: np.ndarray, done: np.ndarray
    ) -> None:
        """Fill ``ready`` (obs, action, reward, next obs, terminated, truncated, missions)
        with the transitions that end at this step's ``final`` rows: the fleets with a UAV up
        again, or at the horizon."""
        decided = self._current[..., -1].max(axis=1) > 0.5
        self._from[decided] = self._current[decided]
        self._action[decided] = action[decided]
        self._reward[decided] = 0.0
        self._missions[decided] = 0
        self._reward += reward
        self._missions += 1
        self._held |= decided
        some = final[..., -1].max(axis=1) > 0.5
        close = self._held & (some | done)
        # at the horizon with every UAV down the next rows are never acted on (no bootstrap):
        # the transition's own rows stand in for them
        nxt = np.where(some[:, None, None], final, self._from)
        self.ready = (
            self._from[close].copy(), self._action[close].copy(), self._reward[close].copy(),
            nxt[close].copy(), done[close].copy(), np.zeros(int(close.sum()), bool),
            self._missions[close].copy(),
        )  # fmt: skip
        self.ready_slots = np.flatnonzero(close)  # the fleet slot of each
        self._held &= ~close

    _HELD = ("_current", "_from", "_action", "_reward", "_missions", "_held")
    """What a mid-episode state holds besides the fleets and the filters: the rows flown next
    and the transitions awaiting their next rows."""

    def state_dict(self) -> dict[str, Any]:
        """The seeds of the episodes under way; mid-episode (attrition's fleets end each at its
        own mission) also the fleets, the wear filters and the held transitions."""
        state: dict[str, Any] = {
            "seeds": [[[int(s.entropy), list(s.spawn_key)] for s in g] for g in self._seeds]  # type: ignore[arg-type]
        }
        if any(sim.missions_elapsed.any() for sim in self.sims):
            state["fleets"] = [sim.state_dict() for sim in self.sims]
            state["filters"] = [rows.state_dict() for rows in self.rows]
            state.update({k.lstrip("_"): np.array(getattr(self, k)) for k in self._HELD})
        return state

    def load_state_dict(self, state: Mapping[str, Any]) -> None:
        self._start(
            [
                [np.random.SeedSequence(e, spawn_key=tuple(k)) for e, k in group]
                for group in state["seeds"]
            ]
        )
        if "fleets" not in state:
            return
        for sim, rows, fleet, filt in zip(
            self.sims, self.rows, state["fleets"], state["filters"], strict=True
        ):
            sim.load_state_dict(fleet)
            rows.load_state_dict(filt)
        self._obs = [AvailabilityObservation.of(sim) for sim in self.sims]
        for k in self._HELD:
            setattr(self, k, np.array(state[k.lstrip("_")]))
        self._rule_step = -2  # mid-episode: no rule followed these fleets from their start


class MaintenanceHeadPolicy(FleetPolicy):
    """A set agent with a maintenance head flying ``uav_fleet_v1`` (its own shares and requests,
    deterministic by default). A fleet with no UAV up gets no shares and no requests.

    ``rule`` (e.g. ``"life10"``), an ablation: its shares with the requests of
    ``wear_aware+<rule>`` on the same filter instead of its own (the paired difference with
    that baseline is then the shares' alone). ``prior``: the rule residual actions correct
    (``features.action`` 'residual'; the scenario's :func:`reference_policy`)."""

    privileged = False

    def __init__(
        self, agent: SetSACAgent | ShippedActor, features: FeatureConfig,
        deterministic: bool = True, rule: str | None = None, prior: str | None = None,
    ) -> None:  # fmt: skip
        if agent.maintenance is None:
            raise ValueError(
                "this set allocator has no maintenance head (trained on uav_fleet_v0): fly it "
                "with allocator.policy.SetFleetPolicy, which adds a maintenance rule"
            )
        self.agent, self.deterministic = agent, deterministic
        self.name = "set+learned" if rule is None else f"set+{rule}"
        self._rows = MaintainedRows(features, prior)
        self._rule: ComposedPolicy | None = None
        if rule is not None:
            composed = make_fleet_policy(f"wear_aware+{rule}")
            assert isinstance(composed, ComposedPolicy), "a rule name gives a composed policy"
            self._rule = composed

    def reset(self, batch: int, n_uavs: int) -> None:
        self._rows.reset(n_uavs)
        if self._rule is not None:
            self._rule.reset(batch, n_uavs)

    def act(self, obs: AvailabilityObservation) -> tuple[np.ndarray, np.ndarray]:
        rows = self._rows.rows(obs)
        b, n = obs.up.shape
        shares, asks = np.zeros((b, n)), np.zeros((b, n), bool)
        some = obs.up.any(axis=1)
        if some.any():
            action = self.agent.act(self.agent.scaling.obs(rows[some]), self.deterministic)
            shares[some], asks[some] = split_action(action, n)
        if self._rule is not None:
            asks = self._rule.maintenance(obs, self._rows.remaining)
        asks &= obs.up
        shares = self._rows.shares(shares, asks, obs)  # residual: on the prior rule's
        self._rows.record(shares, asks, obs)
        return shares, asks


def paired_v1_evaluation(
    agent: SetSACAgent, features: FeatureConfig, params: MaintenanceParams,
    n_uavs_list: Sequence[int], episodes: int, seed: int,
    reference: str = REFERENCE_POLICY, prior: str | None = None,
) -> dict[str, float]:  # fmt: skip
    """The agent against ``reference`` (:func:`reference_policy` of its scenario) on the same
    episodes at each fleet size: ``allocator_return_mean`` (over sizes), and per size its mean
    return and the paired difference with its 95 % CI."""
    out: dict[str, float] = {}
    means = []
    for n in n_uavs_list:
        policy = MaintenanceHeadPolicy(agent, features.for_fleet(n), prior=prior)
        runs = evaluate_availability(
            {"allocator": policy, "reference": make_fleet_policy(reference)},
            n, params, episodes, seed, batch=episodes,
        )  # fmt: skip
        mine, ref = runs["allocator"], runs["reference"]
        diff = paired_ci(mine.ret, ref.ret)
        means.append(float(mine.ret.mean()))
        out[f"n{n}_return_mean"] = means[-1]
        out[f"n{n}_reference_mean"] = float(ref.ret.mean())
        out[f"n{n}_diff_mean"] = diff.mean
        out[f"n{n}_diff_ci95_lo"], out[f"n{n}_diff_ci95_hi"] = diff.ci95
        out[f"n{n}_maintenance_mean"] = float(mine.maintenance.mean())
        out[f"n{n}_failures_mean"] = float(mine.failures.mean())
    out["allocator_return_mean"] = float(np.mean(means))
    return dict(sorted(out.items()))
