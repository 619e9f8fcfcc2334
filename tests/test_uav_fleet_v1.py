"""uav_fleet_v1: availability (failure, repair, preventive maintenance), its batched core, and the
PettingZoo protocol of agents that leave and come back."""

from __future__ import annotations

import dataclasses
import doctest
import itertools
import math
import pickle
from fractions import Fraction

import numpy as np
import pytest
from pettingzoo.test import api_test, parallel_api_test, parallel_seed_test, render_test

from uav_fleet_env import uav_fleet_v0, uav_fleet_v1
from uav_fleet_env.core import episode_seeds, integrate_mission, maintenance
from uav_fleet_env.core.maintenance import (
    LOST,
    MAINTENANCE,
    MAX_COST,
    MAX_MISSIONS,
    MAX_UAVS,
    QUEUED,
    REPAIR,
    SCENARIOS,
    UP,
    MaintainedFleets,
    MaintenanceParams,
    _uav_stream,
    scenario_params,
)
from uav_fleet_env.core.params import MAX_DISTANCE
from uav_fleet_env.core.streams import draw_fleets
from uav_fleet_env.parallel_env import FleetParallelEnv

SCENARIO_NAMES = sorted(SCENARIOS)

# Small fleets flying long missions: failures within a few missions, so repairs, queues and
# returns all happen in short episodes.
BUSY = {"n_uavs": 3, "max_distance": 600.0}
BUSY_DEMAND = {
    "lull_distance": (90.0, 210.0),
    "surge_distance": (570.0, 600.0),
    "fleet_range": 600.0,
}
"""The ``prescriptive`` demand with BUSY's long missions: its distances (and fleet range) scaled
as BUSY scales ``max_distance``, from 200 to 600."""


def busy(scenario: str) -> dict:
    """BUSY in ``scenario``, with BUSY_DEMAND where the scenario has a demand process."""
    demand = {"demand": BUSY_DEMAND} if SCENARIOS[scenario].demand is not None else {}
    return {**BUSY, "scenario": scenario, **demand}


def _act(rng, agents, p_request=0.2):
    return {
        a: np.array([rng.random(), float(rng.random() < p_request)], np.float32) for a in agents
    }


def _rollout(env, seed, action_seed=0, p_request=0.2):
    """Seeded random actions until the episode ends; every output recorded."""
    rng = np.random.default_rng(action_seed)
    obs, infos = env.reset(seed=seed)
    trace = [(obs, infos, env.state(), list(env.agents))]
    while env.agents:
        out = env.step(_act(rng, env.agents, p_request))
        trace.append((*out, env.state(), list(env.agents)))
    return trace


def _assert_same(x, y):
    if isinstance(x, dict):
        assert x.keys() == y.keys()
        for k in x:
            _assert_same(x[k], y[k])
    elif isinstance(x, tuple | list):
        assert len(x) == len(y)
        for a, b in zip(x, y, strict=True):
            _assert_same(a, b)
    else:
        np.testing.assert_array_equal(x, y)


# -- PettingZoo conformance ------------------------------------------------------------------

# With "remove", parallel_api_test refuses an agent that comes back ("agent cannot be revived
# once dead"): there the parameters make UAVs leave (failures, maintenance) but never return
# within the horizon. The return path is checked by test_remove_mode_protocol below.
NO_RETURN = {"max_cycles": 12, "repair_time": 40, "max_distance": 800.0}


@pytest.mark.parametrize("scenario", SCENARIO_NAMES)
def test_parallel_api_test_remove(scenario):
    kwargs = {**NO_RETURN, "n_uavs": 3, "scenario": scenario, "agent_death": "remove"}
    if scenario == "attrition":
        kwargs.pop("repair_time")
    if SCENARIOS[scenario].preventive:
        kwargs["maintenance_time"] = 30
    if SCENARIOS[scenario].demand is not None:  # a forecast within the short horizon
        kwargs["demand"] = {"forecast": 5}
    env = uav_fleet_v1.parallel_env(**kwargs)
    left = []
    step = env.step

    def counting_step(actions):  # an instance attribute: env itself is still what is tested
        before = set(env.agents)
        out = step(actions)
        if env.agents:  # (not the team's end)
            left.extend(before - set(env.agents))
        return out

    env.step = counting_step
    for i, agent in enumerate(env.possible_agents):  # the API test samples actions from these
        env.action_space(agent).seed(i)
    parallel_api_test(env, num_cycles=50)
    assert left, "no UAV left env.agents: the test would not test the removal"


@pytest.mark.parametrize("scenario", SCENARIO_NAMES)
def test_parallel_api_test_mask(scenario):
    kwargs = {**busy(scenario), "max_cycles": 40, "agent_death": "mask"}
    parallel_api_test(uav_fleet_v1.parallel_env(**kwargs), num_cycles=100)
    api_test(uav_fleet_v1.env(**kwargs), num_cycles=50)


@pytest.mark.parametrize("agent_death", ["remove", "mask"])
def test_pettingzoo_seed_and_render_tests(agent_death, capsys):
    kwargs = {**BUSY, "max_cycles": 60, "agent_death": agent_death}
    parallel_seed_test(lambda: uav_fleet_v1.parallel_env(**kwargs))
    if agent_death == "mask":
        render_test(lambda render_mode=None: uav_fleet_v1.env(**kwargs, render_mode=render_mode))
        assert "status" in capsys.readouterr().out


def test_remove_mode_protocol_with_returns():
    """What parallel_api_test checks, except that agents may come back (and must, here)."""
    env = uav_fleet_v1.parallel_env(
        **BUSY, max_cycles=80, scenario="maintenance", agent_death="remove"
    )
    left = rejoined = 0
    for seed in range(2):
        rng = np.random.default_rng(seed)
        obs, _ = env.reset(seed=seed)
        while env.agents:
            acting = list(env.agents)
            obs, rew, terms, truncs, infos = env.step(_act(rng, acting))
            now = set(env.agents)
            keys = set(acting) | now
            for d in (obs, rew, terms, truncs, infos):
                assert set(d) == keys
            assert len(set(rew.values())) == 1  # the team reward, for every agent
            over = not now
            for a in keys:
                assert env.observation_space(a).contains(obs[a])
                if over:
                    assert terms[a] or truncs[a]
                elif a in now:
                    assert not terms[a] and not truncs[a] and infos[a]["up"]
                else:  # left: truncated (it comes back) or terminated (lost)
                    assert truncs[a] != terms[a] and not infos[a]["up"]
                    assert truncs[a] == (not infos[a]["lost"])
            if not over:
                assert infos[acting[0]]["missions_elapsed"] < env.max_cycles
            left += len(set(acting) - now) * (not over)
            rejoined += len(now - set(acting))
        assert env.num_moves == env.max_cycles
    assert left > 5 and rejoined > 5


def test_mask_mode_keeps_every_agent():
    env = uav_fleet_v1.parallel_env(**BUSY, max_cycles=60, agent_death="mask")
    trace = _rollout(env, seed=1)
    down_seen = False
    for step in trace[1:-1]:
        obs, rew, terms, truncs, infos, _, agents = step
        assert agents == env.possible_agents
        assert set(obs) == set(rew) == set(env.possible_agents)
        assert not any(terms.values()) and not any(truncs.values())
        down_seen |= not all(i["up"] for i in infos.values())
    assert down_seen
    assert all(trace[-1][3].values()) and trace[-1][-1] == []
    assert len(trace) == 61  # one mission per step


@pytest.mark.parametrize("agent_death", ["remove", "mask"])
@pytest.mark.parametrize("scenario", SCENARIO_NAMES)
def test_full_episode_determinism(agent_death, scenario):
    kwargs = {**busy(scenario), "max_cycles": 60, "agent_death": agent_death}
    a = _rollout(uav_fleet_v1.parallel_env(**kwargs), seed=7)
    b = _rollout(uav_fleet_v1.parallel_env(**kwargs), seed=7)
    _assert_same(a, b)
    agents = [step[-1] for step in a]
    if agent_death == "remove" and scenario != "attrition":
        assert any(set(y) - set(x) for x, y in itertools.pairwise(agents)), "nobody rejoined"
    c = _rollout(uav_fleet_v1.parallel_env(**kwargs), seed=8)
    assert not np.array_equal(a[0][0]["uav_0"], c[0][0]["uav_0"])


def test_unseeded_resets_continue_deterministically():
    def episodes(env):
        env.reset(seed=5)
        return [env.reset()[0]["uav_0"] for _ in range(3)]

    e1, e2 = episodes(uav_fleet_v1.parallel_env()), episodes(uav_fleet_v1.parallel_env())
    _assert_same(e1, e2)
    assert not np.array_equal(e1[0], e1[1])


def test_info_keys_identical_at_reset_and_every_step():
    trace = _rollout(uav_fleet_v1.parallel_env(**BUSY, max_cycles=40), seed=2)
    keys = set(trace[0][1]["uav_0"])
    for step in trace[1:]:
        for info in step[4].values():
            assert set(info) == keys


def test_same_model_as_v0_until_the_first_failure():
    """attrition without a range cap is v0 that goes on: the same fleet, missions, wear, bits."""
    for seed in range(3):
        e0 = uav_fleet_v0.parallel_env(n_uavs=4)
        e1 = uav_fleet_v1.parallel_env(n_uavs=4, scenario="attrition")
        o0, _ = e0.reset(seed=seed)
        o1, _ = e1.reset(seed=seed)
        rng = np.random.default_rng(seed)
        while e0.agents:
            w = rng.random(4)
            o0, r0, *_, i0 = e0.step({a: [x] for a, x in zip(e0.agents, w, strict=True)})
            o1, r1, *_, i1 = e1.step({a: [x, 0.0] for a, x in zip(e1.agents, w, strict=True)})
            assert r0["uav_0"] == r1["uav_0"]
            for a in o0:
                np.testing.assert_array_equal(o0[a][:12], o1[a][:12])
                np.testing.assert_array_equal(i0[a]["health"], i1[a]["health"])
                assert i0[a]["failed_component"] == i1[a]["failed_component"]
        assert any(i["failed"] for i in i1.values())


def test_both_tasks_are_one_parallel_env_and_each_face_takes_only_its_arguments():
    e0, e1 = uav_fleet_v0.parallel_env(n_uavs=2), uav_fleet_v1.parallel_env(n_uavs=2)
    assert type(e0) is type(e1) is FleetParallelEnv
    assert (e0.metadata["name"], e1.metadata["name"]) == ("uav_fleet_v0", "uav_fleet_v1")
    assert e0.action_space("uav_0").shape == (1,) and e1.action_space("uav_0").shape == (2,)
    for key in ("task", "agent_death", "scenario"):  # v0's rule set has no hangar
        with pytest.raises(TypeError, match=f"unknown keyword argument '{key}'"):
            uav_fleet_v0.parallel_env(**{key: "mask"})
    with pytest.raises(TypeError, match="unknown keyword argument 'task'"):
        uav_fleet_v1.parallel_env(task="uav_fleet_v0")
    with pytest.raises(ValueError, match="agent_death='remove' is uav_fleet_v1's"):
        FleetParallelEnv(task="uav_fleet_v0", agent_death="remove")
    with pytest.raises(ValueError, match="task='uav_fleet_v2'"):
        FleetParallelEnv(task="uav_fleet_v2")


# -- availability ------------------------------------------------------------------------------


def test_down_uavs_are_never_allocated_distance():
    env = uav_fleet_v1.parallel_env(**BUSY, max_cycles=80, agent_death="mask", uav_range=150.0)
    down_steps = 0
    for seed in range(2):
        trace = _rollout(env, seed=seed, p_request=0.3)
        for prev, step in itertools.pairwise(trace):
            infos = step[4]
            for a, info in infos.items():
                if not prev[1 if prev is trace[0] else 4][a]["up"] or info["maintenance_started"]:
                    down_steps += 1
                    assert not info["flew"]
                    assert info["share"] == 0.0 and info["flown_distance"] == 0.0
                    assert info["hover_distance"] == info["cruise_distance"] == 0.0
                else:
                    assert info["flew"]
            flyers = [i["share"] for i in infos.values() if i["flew"]]
            if flyers:
                assert math.isclose(sum(flyers), 1.0)
    assert down_steps > 20


def _run_until(env, rng, predicate, max_steps=2000):
    for _ in range(max_steps):
        out = env.step({a: [rng.random(), 0.0] for a in env.agents})
        if predicate(out):
            return out
    raise AssertionError("the event never happened")


def _renewal_draws(env, i, k):
    """The k-th draw (0-based) of UAV i's renewal stream."""
    gen = _uav_stream(env.sim._renewal_roots[0], i)
    for _ in range(k):
        draw_fleets([gen], 1, env.sim.layout, env.sim.degradation)
    return draw_fleets([gen], 1, env.sim.layout, env.sim.degradation)


def test_repair_renews_exactly_the_failed_module():
    env = uav_fleet_v1.parallel_env(**BUSY, scenario="repair", agent_death="mask")
    env.reset(seed=3)
    rng = np.random.default_rng(0)
    out = _run_until(env, rng, lambda o: any(i["failed"] for i in o[4].values()))
    a = next(a for a, i in out[4].items() if i["failed"])
    i = env.possible_agents.index(a)
    h = env.sim.layout.n_hover_motors
    health = out[4][a]["health"]
    module = np.r_[np.arange(h), np.arange(h), [h, h]]
    renewed = np.isin(module, module[health < 0])
    assert renewed.any() and not renewed.all()
    before = {k: np.array(v[0, i]) for k, v in env.sim.hidden_state().items()}
    # It is down until it comes back, and does not wear meanwhile.
    while True:
        obs, _, _, _, infos = env.step({b: [1.0, 0.0] for b in env.agents})
        if infos[a]["returned"]:
            break
        assert not infos[a]["up"] and infos[a]["share"] == 0.0
        np.testing.assert_array_equal(infos[a]["health"], health)
    assert infos[a]["up"] and obs[a][env.sim.n_components + 2] == 1.0
    new = infos[a]["health"]
    after = {k: v[0, i] for k, v in env.sim.hidden_state().items()}
    np.testing.assert_array_equal(new[renewed], 1.0)
    np.testing.assert_array_equal(new[~renewed], health[~renewed])
    assert (after["factor"][renewed] == env.sim.degradation.initial_factor).all()
    draw = _renewal_draws(env, i, 0)
    np.testing.assert_array_equal(after["threshold"][renewed], draw["threshold"][0, 0][renewed])
    np.testing.assert_array_equal(after["severity"][renewed], draw["severity"][0, 0][renewed])
    for k in ("threshold", "severity", "factor"):
        np.testing.assert_array_equal(after[k][~renewed], before[k][~renewed])
    assert env.sim.renewals[0, i] == 1


def test_repair_takes_repair_time_missions():
    env = uav_fleet_v1.parallel_env(**BUSY, scenario="repair", repair_time=7, agent_death="mask")
    env.reset(seed=4)
    out = _run_until(env, np.random.default_rng(0), lambda o: o[4]["uav_0"]["failed"])
    assert out[4]["uav_0"]["down_for"] == 7 and out[1]["uav_0"] == out[1]["uav_1"]
    missed = 0
    while True:
        _, _, _, _, infos = env.step({b: [1.0, 0.0] for b in env.agents})
        if infos["uav_0"]["returned"]:
            missed += 1
            break
        missed += 1
        assert infos["uav_0"]["down_for"] == 7 - missed
    assert missed == 7 and infos["uav_0"]["up"]


def test_maintenance_renews_the_whole_uav():
    env = uav_fleet_v1.parallel_env(n_uavs=3, maintenance_time=4, agent_death="mask")
    env.reset(seed=0)
    for _ in range(5):
        env.step({a: [1.0, 0.0] for a in env.agents})
    worn = env.sim.health[0, 1].copy()
    assert (worn < 1).all()
    _, rew, _, _, infos = env.step({"uav_0": [1, 0], "uav_1": [1, 1], "uav_2": [1, 0]})
    assert infos["uav_1"]["maintenance_started"] and not infos["uav_1"]["flew"]
    assert infos["uav_0"]["maintenance_costs"] == env.params.maintenance_cost
    assert rew["uav_0"] == infos["uav_0"]["mission_reward"] - env.params.maintenance_cost
    assert infos["uav_1"]["down_for"] == 3  # it missed this mission, 3 more to go
    for k in range(2):
        _, _, _, _, infos = env.step({a: [1.0, 0.0] for a in env.agents})
        assert not infos["uav_1"]["up"] and infos["uav_1"]["down_for"] == 2 - k
        np.testing.assert_array_equal(infos["uav_1"]["health"], worn)
    _, _, _, _, infos = env.step({a: [1.0, 0.0] for a in env.agents})
    assert infos["uav_1"]["returned"] and infos["uav_1"]["up"] and not infos["uav_1"]["flew"]
    np.testing.assert_array_equal(infos["uav_1"]["health"], 1.0)
    hidden = env.sim.hidden_state()
    draw = _renewal_draws(env, 1, 0)
    np.testing.assert_array_equal(hidden["threshold"][0, 1], draw["threshold"][0, 0])
    np.testing.assert_array_equal(hidden["severity"][0, 1], draw["severity"][0, 0])
    assert (hidden["factor"][0, 1] == env.sim.degradation.initial_factor).all()


def test_renewals_use_the_kth_draw_of_the_uavs_own_stream_whatever_the_policy():
    """Common random numbers: two policies renew at different times; UAV i's k-th renewal is the
    k-th draw of its stream in both."""
    seen = {}
    for p_request in (0.05, 0.3):
        env = uav_fleet_v1.parallel_env(**BUSY, max_cycles=150, agent_death="mask")
        rng = np.random.default_rng(int(p_request * 100))
        env.reset(seed=11)
        while env.agents:
            _, _, _, _, infos = env.step(_act(rng, env.agents, p_request))
            for i, a in enumerate(env.possible_agents):
                if infos[a]["returned"]:
                    k = int(env.sim.renewals[0, i]) - 1
                    draw = _renewal_draws(env, i, k)["threshold"][0, 0]
                    got = env.sim.threshold[0, i]
                    new = infos[a]["health"] == 1.0
                    np.testing.assert_array_equal(got[new], draw[new])
                    seen[(p_request, i, k)] = True
    assert len(seen) > 10


@pytest.mark.parametrize("scheme", ["normalised", "sparse", "uniform"])
def test_renewal_draw_is_a_whole_uav_of_draw_fleets(scheme):
    """MaintainedFleets draws renewals itself: the very numbers, and the very generator calls,
    of draw_fleets([gen], 1, ...) for every initial-health scheme."""
    core = MaintainedFleets(3, degradation={"initial_health_scheme": scheme})
    core.reset([4])
    mine, ref = (_uav_stream(core._renewal_roots[0], 2) for _ in range(2))
    other = [_uav_stream(core._renewal_roots[0], 0) for _ in range(2)]
    for _ in range(4):  # several UAVs at once, each from its own stream
        threshold, severity = core._renewal_draws([mine, other[0]])
        for row, gen in enumerate((ref, other[1])):
            draw = draw_fleets([gen], 1, core.layout, core.degradation)
            np.testing.assert_array_equal(threshold[row], draw["threshold"][0, 0])
            np.testing.assert_array_equal(severity[row], draw["severity"][0, 0])
    assert mine.bit_generator.state == ref.bit_generator.state
    assert other[0].bit_generator.state == other[1].bit_generator.state


def test_hangar_capacity_and_refusals():
    env = uav_fleet_v1.parallel_env(
        n_uavs=5, max_distance=400.0, max_cycles=120, hangar_slots=2, agent_death="mask"
    )
    refused = 0
    for seed in range(2):
        trace = _rollout(env, seed=seed, p_request=0.4)
        for prev, step in itertools.pairwise(trace):
            before = next(iter((prev[1] if prev is trace[0] else prev[4]).values()))
            infos = step[4]
            team = infos["uav_0"]
            assert team["hangar_occupancy"] <= 2
            started = [
                i for i, a in enumerate(env.possible_agents) if infos[a]["maintenance_started"]
            ]
            refusals = [
                i for i, a in enumerate(env.possible_agents) if infos[a]["maintenance_refused"]
            ]
            assert before["hangar_occupancy"] + len(started) <= 2
            if refusals:
                refused += len(refusals)
                assert before["hangar_occupancy"] + len(started) == 2  # no slot was left
                assert not started or max(started) < min(refusals)  # lowest index first
                assert all(infos[env.possible_agents[i]]["flew"] for i in refusals)
            if team["queued_repairs"]:
                assert team["hangar_occupancy"] == 2
    assert refused > 5


def test_queue_is_fifo_and_down_for_is_exact():
    """Every prediction of missions until back comes true, queued UAVs included."""
    env = uav_fleet_v1.parallel_env(
        n_uavs=4, max_distance=900.0, max_cycles=150, hangar_slots=1, agent_death="mask"
    )
    rng = np.random.default_rng(0)
    env.reset(seed=2)
    predicted = {}  # (agent, mission at which it flies again)
    queued_seen = 0
    while env.agents:
        _, _, _, _, infos = env.step(_act(rng, env.agents, 0.1))
        t = infos["uav_0"]["missions_elapsed"]
        queued_seen += infos["uav_0"]["queued_repairs"]
        for a, info in infos.items():
            if info["up"]:
                if a in predicted:
                    assert predicted.pop(a) == t, a
            else:
                back = t + info["down_for"]
                assert predicted.setdefault(a, back) == back, a
    assert queued_seen > 3


def test_repair_scenario_ignores_maintenance_requests():
    env = uav_fleet_v1.parallel_env(n_uavs=2, scenario="repair")
    env.reset(seed=0)
    _, rew, _, _, infos = env.step({"uav_0": [1.0, 1.0], "uav_1": [1.0, 0.0]})
    assert infos["uav_0"]["maintenance_ignored"] and not infos["uav_0"]["maintenance_started"]
    assert infos["uav_0"]["flew"] and env.agents == ["uav_0", "uav_1"]
    assert rew["uav_0"] == infos["uav_0"]["mission_distance"]


def test_range_cap_loses_the_uncovered_distance():
    env = uav_fleet_v1.parallel_env(n_uavs=2, uav_range=30.0, max_distance=200.0)
    env.reset(seed=0)
    _, rew, _, _, infos = env.step({"uav_0": [1.0, 0.0], "uav_1": [0.0, 0.0]})
    d = infos["uav_0"]["mission_distance"]
    assert d > 60
    assert infos["uav_0"]["flown_distance"] == 30.0 and infos["uav_1"]["flown_distance"] == 0.0
    assert infos["uav_0"]["covered_distance"] == 30.0 == rew["uav_0"]
    h, c = infos["uav_0"]["hover_distance"], infos["uav_0"]["cruise_distance"]
    p = env.sim.cruise_fraction  # the next mission's now; the split is the flown one's
    assert math.isclose(h + c, 30.0) and 0 < h < 30 and p.shape == (1,)
    _, rew, _, _, infos = env.step({"uav_0": [1.0, 0.0], "uav_1": [1.0, 0.0]})  # equal split
    d = infos["uav_0"]["mission_distance"]
    assert math.isclose(rew["uav_0"], 2 * min(d / 2, 30.0))
    wide = uav_fleet_v1.parallel_env(n_uavs=2, uav_range=math.inf)
    wide.reset(seed=0)
    _, rew, _, _, infos = wide.step({"uav_0": [1.0, 0.0], "uav_1": [0.0, 0.0]})
    assert rew["uav_0"] == infos["uav_0"]["mission_distance"] == infos["uav_0"]["flown_distance"]


@pytest.mark.parametrize("scenario", SCENARIO_NAMES)
def test_reward_is_the_sum_of_the_info_terms(scenario):
    env = uav_fleet_v1.parallel_env(**busy(scenario), max_cycles=100, agent_death="mask")
    p = env.params
    failures = maint = 0
    for step in _rollout(env, seed=5, p_request=0.2)[1:]:
        rew, infos = step[1], step[4]
        t = infos["uav_0"]
        assert (
            rew["uav_0"]
            == t["reward"]
            == (t["mission_reward"] - t["repair_costs"] - t["maintenance_costs"])
        )
        assert t["failures"] == sum(i["failed"] for i in infos.values())
        assert t["maintenance_count"] == sum(i["maintenance_started"] for i in infos.values())
        assert t["repair_costs"] == p.repair_cost * t["failures"]
        assert t["maintenance_costs"] == p.maintenance_cost * t["maintenance_count"]
        covered = sum(i["flown_distance"] for i in infos.values())
        assert math.isclose(t["covered_distance"], covered, rel_tol=1e-12, abs_tol=1e-9)
        assert t["mission_reward"] == (t["covered_distance"] if not t["failures"] else 0.0)
        failures += t["failures"]
        maint += t["maintenance_count"]
    assert failures > 0
    assert (maint > 0) == p.preventive


def test_costs_of_failures_are_paid_in_the_failing_mission():
    env = uav_fleet_v1.parallel_env(**BUSY, scenario="repair", repair_cost=123.0)
    env.reset(seed=3)
    out = _run_until(env, np.random.default_rng(1), lambda o: next(iter(o[4].values()))["failures"])
    team = next(iter(out[4].values()))
    assert team["mission_reward"] == 0.0 and team["repair_costs"] == 123.0 * team["failures"]
    assert next(iter(out[1].values())) == -123.0 * team["failures"]


@pytest.mark.parametrize("agent_death", ["remove", "mask"])
def test_attrition_terminates_when_every_uav_is_lost(agent_death):
    env = uav_fleet_v1.parallel_env(**BUSY, scenario="attrition", agent_death=agent_death)
    trace = _rollout(env, seed=0)
    _obs, _rew, terms, truncs, infos, _, agents = trace[-1]
    assert agents == [] and all(terms.values()) and not any(truncs.values())
    assert env.num_moves < env.max_cycles
    assert (env.sim.status == LOST).all() and all(i["lost"] for i in infos.values())
    assert all(i["down_for"] == -1 for i in infos.values())
    if agent_death == "remove":
        lost = [a for step in trace[1:] for a, t in step[2].items() if t]
        assert sorted(lost) == env.possible_agents  # each terminated once, when lost
    assert env.step({}) == ({}, {}, {}, {}, {})


def test_remove_and_mask_modes_fly_the_same_missions():
    """A state-feedback policy: both modes give the same total return and final fleet."""

    def policy(env):
        h = env.sim.health[0].clip(0, 1)
        return {
            a: [h[i].mean(), float(h[i].min() < 0.35)]
            for i, a in enumerate(env.possible_agents)
            if a in env.agents
        }

    results = []
    for mode in ("remove", "mask"):
        env = uav_fleet_v1.parallel_env(**BUSY, max_cycles=120, agent_death=mode)
        env.reset(seed=9)
        total, steps = 0.0, 0
        while env.agents:
            _, rew, _, _, _infos = env.step(policy(env))
            total += next(iter(rew.values()))
            steps += 1
        results.append((total, env.sim.health.copy(), steps))
    assert results[0][0] == results[1][0]
    np.testing.assert_array_equal(results[0][1], results[1][1])
    assert results[1][2] == 120 >= results[0][2]


# -- the batched core --------------------------------------------------------------------------


def test_batched_core_equals_single_envs():
    seeds = episode_seeds(3, 4)
    params = scenario_params("maintenance", uav_range=60.0, max_cycles=120)
    core = MaintainedFleets(3, params, mission={"max_distance": 600.0})
    core.reset(seeds)
    envs = [
        uav_fleet_v1.parallel_env(**BUSY, max_cycles=120, uav_range=60.0, agent_death="mask")
        for _ in seeds
    ]
    for e, s in zip(envs, seeds, strict=True):
        e.reset(seed=s)
    rng = np.random.default_rng(0)
    rewards = np.zeros(len(seeds))
    while not core.done.all():
        w = rng.random((4, 3))
        m = rng.random((4, 3)) < 0.2
        out = core.step(w, m)
        for j, e in enumerate(envs):
            if not e.agents:
                continue
            _, rew, _, _, _infos = e.step(
                {a: [w[j, i], float(m[j, i])] for i, a in enumerate(e.possible_agents)}
            )
            assert rew["uav_0"] == out.reward[j]
            rewards[j] += out.reward[j]
            np.testing.assert_array_equal(e.sim.health[0], core.health[j])
            np.testing.assert_array_equal(e.sim.status[0], core.status[j])
    assert core.total_failures.sum() > 0 and core.total_maintenance.sum() > 0
    assert all(not e.agents for e in envs) and (core.missions_elapsed == 120).all()
    assert len(set(rewards.tolist())) == len(seeds)


def test_done_fleets_are_frozen():
    core = MaintainedFleets(2, scenario_params("repair", max_cycles=3))
    core.reset([0, 1])
    for _ in range(3):
        core.step(np.ones((2, 2)))
    assert core.done.all()
    health = core.health.copy()
    out = core.step(np.ones((2, 2)), np.ones((2, 2), dtype=bool))
    np.testing.assert_array_equal(core.health, health)
    assert (out.reward == 0).all() and not out.active.any() and (core.missions_elapsed == 3).all()


def _whole_batch_integration(core):
    """Make ``core`` integrate every UAV of the batch at every mission, those that do not fly
    over distance 0 with their own healths (what MaintainedFleets did before it integrated only
    the UAVs that fly)."""

    def fly_some(fly, hover, cruise):
        flown = np.where(core._is_hover, hover[..., None], cruise[..., None])
        health, factor, progress = integrate_mission(
            core.health, core.factor, core.threshold, core._log_severity, flown, core._noise,
            *core._wear_full, core._log_pre_growth,
        )  # fmt: skip
        core.health, core.factor = health, factor
        below = health < 0
        failed = below.any(axis=2) & fly
        if not failed.any():
            return None
        fb, fi = np.nonzero(failed)
        return failed, fb, fi, below[fb, fi], progress[fb, fi]

    zeros = np.zeros(core.status.shape)
    core._fly_some = fly_some
    core._fly_none = lambda: fly_some(zeros.astype(bool), zeros, zeros)


@pytest.mark.parametrize("small_batch", [0, 10**9])
@pytest.mark.parametrize("scenario", SCENARIO_NAMES)
def test_only_the_uavs_that_fly_are_integrated_with_the_very_same_bits(
    scenario, small_batch, monkeypatch
):
    """A UAV that does not fly wears exactly 0, so integrating those that do not fly at health 1
    (and putting their healths back) changes no bit of any trajectory: outcomes and states equal
    those of the whole batch's integration at every mission (failures, waits with healths below
    0, repairs, maintenance, done fleets), whichever way the batch's size picks."""
    monkeypatch.setattr(maintenance, "SMALL_BATCH", small_batch)
    demand = {"demand": BUSY_DEMAND} if SCENARIOS[scenario].demand is not None else {}
    params = scenario_params(scenario, max_cycles=150, uav_range=90.0, **demand)
    cores = [MaintainedFleets(3, params, mission={"max_distance": 600.0}) for _ in range(2)]
    for core in cores:
        core.reset(episode_seeds(5, 6))
    _whole_batch_integration(cores[1])
    rng = np.random.default_rng(1)
    failures = 0
    while not cores[0].done.all():
        w = rng.random((6, 3)) * (rng.random((6, 3)) < 0.8)
        m = rng.random((6, 3)) < 0.15
        a, b = (core.step(w, m) for core in cores)
        for field in dataclasses.fields(a):
            x, y = getattr(a, field.name), getattr(b, field.name)
            assert x.dtype == y.dtype and x.tobytes() == y.tobytes(), field.name
        for name in ("health", "factor", "threshold", "severity", "_status", "_clock"):
            assert getattr(cores[0], name).tobytes() == getattr(cores[1], name).tobytes(), name
        failures += int(a.failed.sum())
    assert failures > 5 and cores[1].done.all()


def test_state_dict_round_trip_continues_identically():
    params = scenario_params("maintenance", max_cycles=400)
    core = MaintainedFleets(3, params, mission={"max_distance": 600.0})
    core.reset([5, 6])
    rng = np.random.default_rng(0)
    for _ in range(60):
        core.step(rng.random((2, 3)), rng.random((2, 3)) < 0.2)
    assert core.renewals.sum() > 0 and (core.status != UP).any()
    state = pickle.loads(pickle.dumps(core.state_dict()))
    actions = [(rng.random((2, 3)), rng.random((2, 3)) < 0.2) for _ in range(100)]
    a = [core.step(*x) for x in actions]
    clone = MaintainedFleets(3, params, mission={"max_distance": 600.0})
    clone.load_state_dict(state)
    b = [clone.step(*x) for x in actions]
    for x, y in zip(a, b, strict=True):
        fields = [f.name for f in dataclasses.fields(x)]
        _assert_same({k: getattr(x, k) for k in fields}, {k: getattr(y, k) for k in fields})
    np.testing.assert_array_equal(core.health, clone.health)
    np.testing.assert_array_equal(core.down_for(), clone.down_for())


def test_pickle_round_trip_mid_episode():
    env = uav_fleet_v1.parallel_env(**BUSY, max_cycles=100, agent_death="mask")
    env.reset(seed=9)
    rng = np.random.default_rng(0)
    for _ in range(20):
        env.step(_act(rng, env.agents))
    clone = pickle.loads(pickle.dumps(env))
    for _ in range(30):
        acts = _act(rng, env.agents)
        _assert_same(env.step(acts), clone.step(acts))


def test_status_views_are_read_only():
    core = MaintainedFleets(2)
    core.reset([0])
    with pytest.raises(ValueError, match="read-only"):
        core.status[0, 0] = REPAIR
    assert {UP, REPAIR, MAINTENANCE, QUEUED, LOST} == set(range(5))


# -- bad input ---------------------------------------------------------------------------------


@pytest.fixture
def live_env():
    env = uav_fleet_v1.parallel_env(n_uavs=3)
    env.reset(seed=0)
    return env


@pytest.mark.parametrize(
    "bad, match",
    [
        ({"uav_0": [float("nan"), 0], "uav_1": [1, 0], "uav_2": [1, 0]}, "uav_0.*NaN"),
        ({"uav_0": [1, 0], "uav_1": [1, float("nan")], "uav_2": [1, 0]}, "uav_1 is NaN"),
        ({"uav_0": [1, 0], "uav_1": [float("inf"), 0], "uav_2": [1, 0]}, "uav_1.*inf"),
        ({"uav_0": [1, 0], "uav_1": [1, 0], "uav_2": [-0.1, 0]}, "uav_2.*negative"),
        ({"uav_0": [1.0], "uav_1": [1, 0], "uav_2": [1, 0]}, "uav_0 has shape"),
        ({"uav_0": [1, 0, 0], "uav_1": [1, 0], "uav_2": [1, 0]}, "uav_0 has shape"),
        ({"uav_0": [1, 0], "uav_1": [1, 0]}, "missing.*uav_2"),
        ({"uav_0": [1, 0], "uav_1": [1, 0], "uav_2": [1, 0], "uav_9": [1, 0]}, "unknown.*uav_9"),
        ({"uav_0": [1, 0], "uav_1": [1, 0], "uav_2": [[1.0], [2.0, 3.0]]}, "uav_2"),
        ({"uav_0": [10**400, 0], "uav_1": [1, 0], "uav_2": [1, 0]}, "uav_0.*float64"),
    ],
)
def test_bad_actions_raise_naming_the_agent(live_env, bad, match):
    with pytest.raises(ValueError, match=match):
        live_env.step(bad)
    assert live_env.num_moves == 0


@pytest.mark.parametrize(
    "value",
    [
        *("ab", True, [True, False], None, [1 + 0j, 0], object(), [None, 1]),
        *([0.5, True], (True, 2.0), [[np.True_], [0.3]]),  # numpy reads these as floats
    ],
)
def test_actions_that_are_not_real_numbers_raise_type_error(live_env, value):
    with pytest.raises(TypeError, match="action of uav_1"):
        live_env.step({"uav_0": [1, 0], "uav_1": value, "uav_2": [1, 0]})


def test_every_two_number_form_is_one_action(live_env):
    forms = {
        "uav_0": np.array([[1.0, 0.0]], np.float16),
        "uav_1": (1, 0),
        "uav_2": np.array([[2], [0]], np.uint8),
    }
    _, _, _, _, infos = live_env.step(forms)
    assert [infos[a]["share"] for a in live_env.possible_agents] == [0.25, 0.25, 0.5]
    _, _, _, _, infos = live_env.step({"uav_0": [2**70, 0], "uav_1": [2**70, 0], "uav_2": [0, 0]})
    assert [infos[a]["share"] for a in live_env.possible_agents] == [0.5, 0.5, 0.0]


def test_all_zero_weights_split_equally_among_the_up_uavs():
    env = uav_fleet_v1.parallel_env(n_uavs=3, agent_death="mask")
    env.reset(seed=0)
    _, _, _, _, infos = env.step({"uav_0": [0, 1], "uav_1": [0, 0], "uav_2": [0, 0]})
    assert [infos[a]["share"] for a in env.possible_agents] == [0.0, 0.5, 0.5]


def test_action_for_an_absent_agent_names_it():
    env = uav_fleet_v1.parallel_env(n_uavs=3, agent_death="remove")
    env.reset(seed=0)
    env.step({"uav_0": [1, 0], "uav_1": [1, 1], "uav_2": [1, 0]})
    assert env.agents == ["uav_0", "uav_2"]
    with pytest.raises(ValueError, match=r"not in env\.agents \['uav_1'\]"):
        env.step({"uav_0": [1, 0], "uav_1": [1, 0], "uav_2": [1, 0]})
    with pytest.raises(ValueError, match=r"missing action\(s\) for \['uav_2'\]"):
        env.step({"uav_0": [1, 0]})
    env.step({"uav_0": [1, 0], "uav_2": [1, 0]})  # the live agents only: fine


def test_unknown_scenario_suggests_the_name():
    with pytest.raises(ValueError, match="did you mean 'maintenance'"):
        uav_fleet_v1.parallel_env(scenario="maintenace")
    with pytest.raises(ValueError, match="did you mean 'attrition'"):
        scenario_params("atrition")
    with pytest.raises(TypeError, match="did you mean 'repair_time'"):
        scenario_params("repair", repair_tme=3)
    with pytest.raises(TypeError, match="did you mean 'repair_time'"):
        uav_fleet_v1.parallel_env(repair_tme=3)


@pytest.mark.parametrize(
    "kwargs, exc, match",
    [
        ({"maintenance_time": 10}, ValueError, "maintenance_time=10 must be < repair_time=10"),
        ({"repair_time": 2}, ValueError, "maintenance_time=3 must be < repair_time=2"),
        ({"hangar_slots": 0}, ValueError, "hangar_slots"),
        ({"repair_cost": -1.0}, ValueError, "repair_cost"),
        ({"maintenance_cost": -0.5}, ValueError, "maintenance_cost"),
        ({"uav_range": 0.0}, ValueError, "uav_range"),
        ({"uav_range": -math.inf}, ValueError, "uav_range"),
        ({"uav_range": math.nan}, ValueError, "uav_range"),
        ({"max_cycles": 0}, ValueError, "max_cycles"),
        ({"max_cycles": 2.5}, ValueError, "max_cycles"),
        ({"repair_time": 0}, ValueError, "repair_time"),
        ({"maintenance_time": 0}, ValueError, "maintenance_time"),
        ({"max_cycles": "300"}, TypeError, "max_cycles"),
        ({"max_cycles": None}, TypeError, "max_cycles"),
        ({"repair_cost": "400"}, TypeError, "repair_cost"),
        ({"uav_range": None}, TypeError, "uav_range"),
        ({"hangar_slots": True}, TypeError, "hangar_slots"),
        ({"scenario": 3}, TypeError, "scenario"),
        ({"agent_death": "kill"}, ValueError, "agent_death"),
        ({"agent_death": None}, TypeError, "agent_death"),
        ({"observe_fleet": "yes"}, TypeError, "observe_fleet"),
        ({"n_uavs": 0}, ValueError, "n_uavs"),
        ({"n_uavs": 10**9}, ValueError, "n_uavs=1000000000 .*GiB"),
        ({"n_uavs": 4000, "observe_fleet": True}, ValueError, "observe_fleet"),
        ({"max_distance": -1}, ValueError, "max_distance"),
        ({"render_mode": "video"}, ValueError, "render_mode"),
        ({"n_uav": 3}, TypeError, "did you mean 'n_uavs'"),
        ({"repair_cost": 1e308}, ValueError, r"repair_cost=1e\+308 exceeds MAX_COST=1e\+12"),
        ({"maintenance_cost": 1e13}, ValueError, r"maintenance_cost=.* exceeds MAX_COST=1e\+12"),
        ({"repair_time": 2**63}, ValueError, r"repair_time=9223372036854775808 exceeds MAX_MISSI"),
        ({"maintenance_time": 2**63}, ValueError, "maintenance_time=.* exceeds MAX_MISSIONS"),
        (
            {"max_cycles": 10**12 + 1},
            ValueError,
            r"max_cycles=1000000000001 exceeds MAX_MISSIONS=1e\+12",
        ),
        ({"max_cycles": 1e300}, ValueError, "max_cycles=1e.300 exceeds MAX_MISSIONS"),
        (
            {"max_cycles": -(10**5000)},
            ValueError,
            r"max_cycles=-2\*\*16609 must be an integer >= 1",
        ),
        ({"repair_cost": 10**5000}, ValueError, r"repair_cost=2\*\*16609 is beyond the float64"),
        ({"uav_range": Fraction(10**400)}, ValueError, "uav_range=.* beyond the float64 range"),
        ({"n_uavs": Fraction(10**400)}, ValueError, "n_uavs=.* beyond the float64 range"),
    ],
)
def test_invalid_configuration_raises_naming_it(kwargs, exc, match):
    with pytest.raises(exc, match=match):
        uav_fleet_v1.parallel_env(**kwargs)


def test_cost_and_time_bounds_cover_every_fleet_the_memory_guard_allows():
    """MAX_COST and MAX_MISSIONS are set for MAX_UAVS, the largest fleet the core accepts: a
    mission's costs (at most one per UAV), an episode's return (in float32 too) and every count
    of missions (clocks, missions until back, queue tickets) stay within their dtypes."""
    MaintainedFleets(MAX_UAVS, layout={"n_hover_motors": 1})  # (builds no fleet arrays yet)
    with pytest.raises(ValueError, match=r"n_uavs=1082402 .*MAX_FLEET_BYTES"):
        MaintainedFleets(MAX_UAVS + 1, layout={"n_hover_motors": 1})
    worst_return = MAX_COST * MAX_UAVS * MAX_MISSIONS
    assert worst_return < np.finfo(np.float32).max
    longest_wait = (MAX_UAVS + 1) * MAX_MISSIONS
    assert longest_wait < np.iinfo(np.int64).max


@pytest.mark.parametrize("agent_death", ["remove", "mask"])
def test_rewards_at_the_cost_and_time_bounds_are_finite(agent_death):
    """At the largest costs and times, with every UAV failing in its first mission (the longest
    missions), every reward term is finite and the clocks hold the largest visits exactly."""
    env = uav_fleet_v1.parallel_env(
        n_uavs=8,
        max_distance=MAX_DISTANCE,
        max_cycles=6,
        repair_cost=MAX_COST,
        maintenance_cost=MAX_COST,
        repair_time=MAX_MISSIONS,
        maintenance_time=MAX_MISSIONS - 1,
        hangar_slots=3,
        uav_range=math.inf,
        agent_death=agent_death,
    )
    env.reset(seed=0)
    first = True
    with np.errstate(all="raise"):
        while env.agents:
            actions = {a: [1.0, float(first and a == "uav_0")] for a in env.agents}
            obs, rewards, _, _, infos = env.step(actions)
            first = False
            for a, info in infos.items():
                terms = info["mission_reward"], info["repair_costs"], info["maintenance_costs"]
                assert all(math.isfinite(x) for x in (*terms, rewards[a]))
                assert rewards[a] == terms[0] - terms[1] - terms[2] >= -8 * MAX_COST
                assert env.observation_space(a).contains(obs[a])
    down = [info["down_for"] for info in infos.values()]
    assert max(down) >= 2 * MAX_MISSIONS and all(type(d) is int for d in down)  # queued: exact
    assert env.sim.total_failures[0] == 7 and env.sim.total_maintenance[0] == 1


def test_parameters_are_normalised_and_scenarios_valid():
    p = scenario_params(
        "maintenance", max_cycles=50.0, repair_cost=np.float32(10), hangar_slots=None
    )
    assert type(p.max_cycles) is int and type(p.repair_cost) is float and p.hangar_slots is None
    assert all(isinstance(s, MaintenanceParams) for s in SCENARIOS.values())
    assert not SCENARIOS["attrition"].repairable and not SCENARIOS["repair"].preventive
    env = uav_fleet_v1.parallel_env(scenario="repair", maintenance_time=2)
    assert env.params.preventive and env.params.repair_time == SCENARIOS["repair"].repair_time


# -- spaces, rendering, registration, docs ---------------------------------------------------


@pytest.mark.parametrize("scenario", ["maintenance", "prescriptive"])
@pytest.mark.parametrize("observe_fleet", [False, True])
def test_observation_and_state_layout(observe_fleet, scenario):
    env = uav_fleet_v1.parallel_env(**busy(scenario), max_cycles=60, observe_fleet=observe_fleet)
    n, c, h = 3, env.sim.n_components, env.sim.forecast_length
    assert h == (30 if scenario == "prescriptive" else 0)
    for step in _rollout(env, seed=3):
        obs, infos, state = step[0], step[1 if len(step) == 4 else 4], step[-2]
        assert env.state_space.contains(state) and state.shape == (n * (c + 2) + 5 + h,)
        for a, o in obs.items():
            assert o.shape == (c + 7 + (n * (c + 2) if observe_fleet else 0) + h,)
            # the forecast: the last h entries of both, every other entry where it was
            assert o[len(o) - h :].tobytes() == state[len(state) - h :].tobytes()
            assert env.observation_space(a).contains(o)
            i = env.possible_agents.index(a)
            info = infos[a]
            assert o[c + 2] == info["up"] == state[n * c + i]
            assert (o[c + 3] == 0) == (info["down_for"] == 0) and o[c + 3] == state[n * (c + 1) + i]
            np.testing.assert_array_equal(o[:c], np.clip(info["health"], 0, 1).astype(np.float32))
            assert o[c + 6] == np.float32(info["missions_elapsed"] / env.max_cycles)
            if observe_fleet:
                np.testing.assert_array_equal(o[c + 7 : len(o) - h], state[: n * (c + 2)])


def test_render_ansi_shows_the_status():
    env = uav_fleet_v1.parallel_env(n_uavs=2, render_mode="ansi")
    env.reset(seed=0)
    env.step({"uav_0": [1, 0], "uav_1": [1, 1]})
    text = env.render()
    assert "hangar 1/1" in text and "maint 2" in text and "pB" in text


def test_registered_with_pettingzoo():
    import pettingzoo

    if not hasattr(pettingzoo, "make"):
        pytest.skip("pettingzoo < 1.27 has no registry; import uav_fleet_v1 directly")
    env = pettingzoo.make("parallel", "uav_fleet/UAVFleet-v1", n_uavs=3, scenario="repair")
    env = getattr(env, "unwrapped", env)
    assert env.n_uavs == 3 and env.scenario == "repair"
    aec = pettingzoo.make("aec", "uav_fleet/UAVFleet-v1", scenario="attrition")
    assert aec.possible_agents == [f"uav_{i}" for i in range(4)]


def test_the_docstring_example_runs():
    result = doctest.testmod(uav_fleet_v1, raise_on_error=False, verbose=False)
    assert result.attempted >= 5 and result.failed == 0
