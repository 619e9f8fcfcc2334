"""The rules, the forecast planner and the upper bound of the ``prescriptive`` scenario."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from script_modules import load_script

from baselines.bound import renewal_bound
from baselines.fluid import new_uav_capacity
from baselines.forecast import (
    deadline_urgency,
    demand_threshold,
    forecast_deadlines,
    group_urgency,
    lookahead_urgency,
)
from baselines.harness import evaluate_availability, summary_records
from baselines.registry import TUNED_POLICIES, default_policies, make_fleet_policy
from uav_fleet_env.core import ComponentLayout, DegradationParams, episode_seeds
from uav_fleet_env.core.demand import DemandParams
from uav_fleet_env.core.maintenance import MaintenanceParams, scenario_params

DEMAND = DemandParams()
INF = np.inf


def test_demand_threshold_reads_the_regime_from_the_distance():
    left = np.array([[12.0, 25.0, 40.0], [12.0, 25.0, 40.0]])
    distance = np.array([50.0, 195.0])  # a lull's mission, a surge's
    u = demand_threshold(left, distance, DEMAND, lull=15, surge=30)
    assert np.array_equal(u, [[12.0, INF, INF], [12.0, 25.0, INF]])


def test_group_sends_the_campaign_once_one_uav_is_due():
    up = np.ones((2, 3), dtype=bool)
    left = np.array([[8.0, 18.0, 40.0], [12.0, 18.0, 40.0]])
    u = group_urgency(left, up, trigger=10, below=20)
    assert np.array_equal(u, [[8.0, 18.0, INF], [INF, INF, INF]])  # fleet 1: nobody below 10
    up[0, 0] = False  # the trigger must be up
    assert np.isinf(group_urgency(left, up, trigger=10, below=20)).all()


def test_deadline_starts_the_queue_when_uavs_wear_out_together():
    up = np.ones((1, 3), dtype=bool)
    # one slot, 3-mission visits: the 3rd UAV waits 6 missions, so its slack is 14 - 6 = 8
    left = np.array([[12.0, 13.0, 14.0]])
    assert np.isinf(deadline_urgency(left, up, 1, 3, margin=8)).all()
    u = deadline_urgency(left, up, 1, 3, margin=9)
    assert np.array_equal(u, left)  # every up UAV is a candidate, the most worn first
    # alone, the same UAV waits for nothing: life<9> would not ask either
    assert np.isinf(deadline_urgency(np.array([[12.0, 90, 90]]), up, 1, 3, margin=9)).all()
    # two slots halve the wait
    assert np.isinf(deadline_urgency(left, up, 2, 3, margin=9)).all()
    # a UAV that is down is no candidate and waits for no one
    down = np.array([[True, False, True]])
    assert np.isinf(deadline_urgency(left, down, 1, 3, margin=9)[0, 1])


def test_forecast_deadlines_count_the_missions_along_the_forecast():
    layout = ComponentLayout(4)
    c = layout.n_components
    remaining = np.full((1, 2, c), 100.0)  # 100 of hover and of cruise: 200 at the mean mix
    up = np.ones((1, 2), dtype=bool)
    flat = np.full((1, 11), 40.0)  # 20 per UAV per mission: 200 / 20 = 10 missions
    dead = forecast_deadlines(remaining, layout, up, flat, 0.5, np.inf, 40.0)
    assert np.array_equal(dead, [[10.0, 10.0]])
    surge = flat.copy()
    surge[0, 2:] = 80.0  # 20, 20, then 40 per mission: 40 + 4 * 40 = 200 -> 6 missions
    assert np.array_equal(
        forecast_deadlines(remaining, layout, up, surge, 0.5, np.inf, 40), [[6, 6]]
    )
    # the range cap: at most 25 per mission
    assert np.array_equal(forecast_deadlines(remaining, layout, up, surge, 0.5, 25.0, 40), [[8, 8]])
    # past the forecast: the mean mission's share
    short = np.full((1, 4), 40.0)  # 80 flown in the window, 120 left at 20 per mission
    assert np.allclose(forecast_deadlines(remaining, layout, up, short, 0.5, np.inf, 40), 4 + 6)


def _plan(dead, distances, up=None, down_for=None, waiting=None, margin=2.0, life_value=0.0):
    dead = np.asarray(dead, dtype=float)
    up = np.ones(dead.shape, dtype=bool) if up is None else up
    down_for = np.zeros(dead.shape, dtype=np.int64) if down_for is None else down_for
    waiting = np.zeros(dead.shape, dtype=bool) if waiting is None else waiting
    return lookahead_urgency(
        dead, np.asarray(distances, float), up, down_for, waiting, 10, 25.0, 1, 3, margin,
        life_value,
    )  # fmt: skip


def test_lookahead_pulls_a_visit_out_of_the_coming_surge():
    # 8 UAVs of range 25; a surge (195: every UAV needed) from mission 6 to 16
    d = np.array([[50.0] * 6 + [195.0] * 10 + [50.0] * 15])
    dead = np.full((1, 8), 100.0)
    dead[0, 0] = 10.0  # would fail in the surge: its visit must be done before mission 6
    u = _plan(dead, d)
    assert np.isinf(u[0, 1:]).all()
    # the cheapest start where its absence loses nothing is any of 0..3; with no value on its
    # life the first is taken now, with a value on it the latest (3): nothing now
    assert u[0, 0] == 10.0
    assert np.isinf(_plan(dead, d, life_value=1.0)).all()
    # no surge in sight: with a value on its life it flies until its margin
    calm = np.full((1, 31), 50.0)
    assert np.isinf(_plan(dead, calm, life_value=1.0)).all()
    dead[0, 0] = 1.5
    assert _plan(dead, calm, life_value=1.0)[0, 0] == 1.5  # past its margin: now


def test_lookahead_respects_the_hangar():
    d = np.full((1, 31), 50.0)
    dead = np.full((1, 8), 100.0)
    dead[0, :2] = [2.5, 2.0]  # both due now; one slot: the earliest deadline goes first
    u = _plan(dead, d)
    assert u[0, 1] == 2.0 and np.isinf(u[0, 0])  # the other's plan waits for the slot
    down_for = np.zeros((1, 8), dtype=np.int64)
    down_for[0, 7] = 2  # the slot is busy for 2 more missions: no start now
    up = np.ones((1, 8), dtype=bool)
    up[0, 7] = False
    assert np.isinf(_plan(dead, d, up=up, down_for=down_for)[0, :2]).all()
    # a failed UAV queued behind it holds the slot for its repair (10 missions) after it
    up[0, 6] = False
    down_for[0, 6] = 12
    waiting = np.zeros((1, 8), dtype=bool)
    waiting[0, 6] = True
    dead[0, :2] = [14.0, 60.0]  # latest start 12: the slot is free only from 12 on
    u = _plan(dead, d, up=up, down_for=down_for, waiting=waiting, life_value=1.0)
    assert np.isinf(u).all()
    dead[0, 0] = 13.0  # latest start 11: no free start before it, the earliest free is 12
    assert np.isinf(_plan(dead, d, up=up, down_for=down_for, waiting=waiting)).all()


@pytest.mark.parametrize(
    "name, error",
    [
        ("wear_aware+margin3", "lookahead"),
        ("lookahead+life10", "margin"),
        ("wear_aware+lull10", "two knobs"),
        ("wear_aware+life10/surge3", "two knobs"),
        ("wear_aware+deadline", "needs one"),
        ("wear_aware+group10", "two knobs"),
        ("wear_aware+group10/surge20", "two knobs"),
        ("wear_aware+lull10/20", "two knobs"),
    ],
)
def test_names_refused(name, error):
    with pytest.raises(ValueError, match=error):
        make_fleet_policy(name)


def test_names_round_trip():
    for name in ("wear_aware+lull15/surge30", "wear_aware+deadline12", "lookahead+margin3",
                 "wear_aware+group10/20",
                 "oracle_lookahead+margin1"):  # fmt: skip
        assert make_fleet_policy(name).name == name
    assert make_fleet_policy("oracle_lookahead+margin1").privileged
    assert not make_fleet_policy("lookahead+margin3").privileged


def test_forecast_rules_need_a_demand_process():
    with pytest.raises(ValueError, match="no demand process"):
        evaluate_availability(["lookahead+margin3"], 4, scenario_params("maintenance"), 2, 0)


@pytest.fixture(scope="module")
def prescriptive_results():
    names = ["equal+rtf", "wear_aware+life20", "wear_aware+deadline15", "wear_aware+lull15/surge30",
             "lookahead+margin3", "oracle+life10", "oracle_lookahead+margin1"]  # fmt: skip
    params = scenario_params("prescriptive")
    res = evaluate_availability(names, 8, params, 60, 5, batch=60)
    seeds = np.asarray(episode_seeds(5, 60), dtype=np.uint32)
    return res, renewal_bound(8, params, seeds)


def test_controllable_cost_and_common_demand(prescriptive_results):
    res, bound = prescriptive_results
    first = next(iter(res.values()))
    for m in res.values():
        assert np.array_equal(m.demand, first.demand)  # every policy meets the same missions
        assert np.allclose(m.controllable_cost, m.demand - m.ret)
    assert np.allclose(bound.demand, first.demand, rtol=1e-12)  # (summed by legs)
    rows = summary_records(res)
    assert all(
        "controllable_cost_mean" in r and len(r["controllable_cost_ci95"]) == 2 for r in rows
    )


def test_no_policy_beats_the_bound(prescriptive_results):
    res, bound = prescriptive_results
    assert (bound.maintenance > 0).all() and (bound.controllable_cost > 0).all()
    for name, m in res.items():
        assert m.ret.mean() < bound.ret.mean(), name
    # per episode too, but for the wear noise's spread around the expected lives
    best = max(res.values(), key=lambda m: m.ret.mean())
    assert (best.ret <= bound.ret + 0.02 * bound.demand).all()


def test_the_planner_beats_the_rules_on_these_episodes(prescriptive_results):
    res, _ = prescriptive_results
    cost = {name: m.controllable_cost.mean() for name, m in res.items()}
    rules = ("wear_aware+life20", "wear_aware+deadline15", "wear_aware+lull15/surge30")
    assert cost["lookahead+margin3"] < min(cost[r] for r in rules)


def test_bound_on_maintenance_and_its_refusals():
    seeds = np.arange(20, dtype=np.uint32)
    a = renewal_bound(8, scenario_params("maintenance"), seeds)
    b = renewal_bound(8, scenario_params("maintenance"), seeds)
    assert np.array_equal(a.ret, b.ret)  # deterministic
    res = evaluate_availability(["wear_aware+life10", "oracle+life10"], 8,
                                scenario_params("maintenance"), 20, 0, batch=20)  # fmt: skip
    seeds0 = np.asarray(episode_seeds(0, 20), dtype=np.uint32)
    bound0 = renewal_bound(8, scenario_params("maintenance"), seeds0)
    assert all(m.ret.mean() < bound0.ret.mean() for m in res.values())
    with pytest.raises(ValueError, match="attrition"):
        renewal_bound(4, scenario_params("attrition"), seeds)


def test_the_harness_flies_the_bound_by_name_on_its_own_episodes():
    """``bound`` among the harness's policies is the bound of the same episodes, in the order
    asked; any other string in a mapping is refused by name."""
    params = scenario_params("maintenance")
    res = evaluate_availability(["bound", "wear_aware+life10"], 4, params, 6, 3, batch=6)
    assert list(res) == ["bound", "wear_aware+life10"]
    alone = renewal_bound(4, params, np.asarray(episode_seeds(3, 6), dtype=np.uint32))
    assert np.array_equal(res["bound"].ret, alone.ret)
    assert np.array_equal(res["bound"].maintenance, alone.maintenance)
    with pytest.raises(ValueError, match="policy 'x' is the string 'equal'"):
        evaluate_availability({"x": "equal"}, 4, params, 2, 0)


# -- the calibration script and the committed picks ---------------------------------------------
RESULTS = Path(__file__).resolve().parents[1] / "results"


def test_tuned_policies_are_the_committed_calibrations_picks():
    doc = json.loads((RESULTS / "prescriptive_calibration.json").read_text())
    assert list(TUNED_POLICIES["prescriptive"]) == list(doc["picks"].values())
    chosen = doc["candidates"][doc["chosen"]]
    assert chosen["picks"] == doc["picks"]
    assert scenario_params("prescriptive") == MaintenanceParams(**chosen["params"])
    # the chosen setting is the one with the best screened gain at 8 UAVs
    gains = {k: c["screening"]["8"]["gain"] for k, c in doc["candidates"].items()}
    assert doc["chosen"] == max(gains, key=gains.__getitem__)
    names = default_policies("prescriptive", True)
    assert names[-1] == "bound" and all(p in names for p in doc["picks"].values())


def test_calibration_tunes_and_refuses_to_overwrite(tmp_path, monkeypatch, capsys):
    cal = load_script("calibrate_prescriptive")
    monkeypatch.setattr(cal, "FLEET_SIZES", (4, 8))
    monkeypatch.setattr(cal, "CANDIDATES", {"a": {}, "b": {"maintenance_cost": 50.0}})
    monkeypatch.setattr(cal, "FAMILIES", {"wear_aware+deadline": ("5", "50"),
                                          "lookahead+margin": ("2",)})  # fmt: skip
    out = tmp_path / "cal.json"
    cal.main(["--out", str(out), "--tune-episodes", "3"])
    doc = json.loads(out.read_text())
    assert set(doc["candidates"]) == {"a", "b"}
    assert doc["candidates"]["b"]["params"]["maintenance_cost"] == 50.0
    for c in doc["candidates"].values():
        grid = c["grid"]["wear_aware+deadline"]
        best = min(grid, key=lambda name: grid[name]["4"] + grid[name]["8"])
        assert c["picks"] == {"wear_aware+deadline": best, "lookahead+margin": "lookahead+margin2"}
        s8 = c["screening"]["8"]
        cost = {name: by_n["8"] for fam in c["grid"].values() for name, by_n in fam.items()}
        assert s8["planner"] == "lookahead+margin2"
        assert s8["gain"] == pytest.approx(1 - cost["lookahead+margin2"] / cost[s8["rule"]])
    gains = {k: c["screening"]["8"]["gain"] for k, c in doc["candidates"].items()}
    assert doc["chosen"] == max(gains, key=gains.__getitem__)
    assert doc["picks"] == doc["candidates"][doc["chosen"]]["picks"]
    with pytest.raises(SystemExit):  # never overwritten silently
        cal.main(["--out", str(out), "--tune-episodes", "3"])
    with pytest.raises(SystemExit):
        cal.main(["--out", str(tmp_path / "b.json"), "--tune-seed", "0"])
    monkeypatch.setattr(cal, "FAMILIES", {"wear_aware+deadlin": ("5",)})
    with pytest.raises(ValueError, match="unknown v1 policy"):  # a typo fails before the work
        cal.main(["--out", str(tmp_path / "c.json")])


def test_headroom_reads_the_paired_gain_and_the_bound(tmp_path, capsys):
    cal = load_script("calibrate_prescriptive")
    doc = {"results": [], "paired": []}
    rows = {"wear_aware+deadline5": (6000.0, False), "lookahead+margin2": (5000.0, False),
            "oracle+life10": (4800.0, True), "bound": (4000.0, True)}  # fmt: skip
    for name, (cost, privileged) in rows.items():
        doc["results"].append({"n_uavs": 8, "policy": name, "privileged": privileged,
                               "controllable_cost_mean": cost})  # fmt: skip
    doc["paired"].append({"n_uavs": 8, "policy": "lookahead+margin2", "vs": "wear_aware+deadline5",
                          "diff_mean": 1000.0, "diff_ci95": [800.0, 1200.0]})  # fmt: skip
    r = cal.headroom(doc)[8]
    assert (r["rule"], r["planner"]) == ("wear_aware+deadline5", "lookahead+margin2")
    assert r["gain"] == pytest.approx(1000 / 6000) and r["gain_ci95"] == pytest.approx(
        [0.8 / 6, 0.2]
    )
    assert r["planner_above_bound"] == pytest.approx(0.25)
    path = tmp_path / "doc.json"
    path.write_text(json.dumps(doc))
    cal.main(["--headroom", str(path)])
    printed = capsys.readouterr().out
    assert "| 8 | `wear_aware+deadline5` | 6000 | `lookahead+margin2` | 5000 |" in printed
    assert "goal" in printed and "met" in printed
    for bad in (tmp_path / "missing.json", tmp_path / "damaged.json", tmp_path / "other.json"):
        if bad.name == "damaged.json":
            bad.write_bytes(b"\xff{not json")
        elif bad.name == "other.json":
            bad.write_text(json.dumps({"results": [{"n_uavs": 8}]}))
        with pytest.raises(SystemExit):
            cal.main(["--headroom", str(bad)])
        assert bad.name in capsys.readouterr().err


# -- what a review found ------------------------------------------------------------------------
def test_deadline_with_several_slots_sends_no_healthy_uav():
    up = np.ones((1, 4), dtype=bool)
    left = np.array([[5.0, 200.0, 250.0, 300.0]])
    u = deadline_urgency(left, up, slots=2, visit=3, margin=10)
    assert u[0, 0] == 5.0 and np.isinf(u[0, 1:]).all()
    # several due: every one up to the last that cannot wait, in any index order
    left = np.array([[300.0, 12.0, 9.0, 250.0]])
    u = deadline_urgency(left, up, slots=1, visit=3, margin=10)
    assert np.array_equal(np.isfinite(u), [[False, True, True, False]])


def test_group_needs_its_second_knob_above_the_first():
    with pytest.raises(ValueError, match="b > a"):
        make_fleet_policy("wear_aware+group10/5")


def test_lookahead_needs_a_forecast_long_enough_to_plan():
    params = scenario_params("prescriptive", demand=DemandParams(forecast=4))
    with pytest.raises(ValueError, match="forecast of at least"):
        evaluate_availability(["lookahead+margin2"], 4, params, 2, 0)


def test_bound_prices_a_renewal_at_most_at_the_distance_it_buys():
    """A policy may fly less than the demand (the range cap lets it): where a renewal costs more
    than the distance a new UAV flies, the bound prices each at that distance, not its cost."""
    seeds = np.asarray(episode_seeds(1, 8), dtype=np.uint32)
    layout, degradation = ComponentLayout(4), DegradationParams()
    buys = min(new_uav_capacity(layout, degradation))
    dear = renewal_bound(4, scenario_params("prescriptive", maintenance_cost=4000.0,
                                            repair_cost=4000.0), seeds)  # fmt: skip
    assert buys < 4000 and np.allclose(dear.maintenance_costs, dear.maintenance * buys)
    cheap = renewal_bound(4, scenario_params("prescriptive"), seeds)
    assert np.allclose(cheap.maintenance_costs, cheap.maintenance * 100.0)
    assert np.array_equal(cheap.maintenance, dear.maintenance)  # the same renewals


def test_the_learner_is_paired_against_the_best_tuned_rule():
    from allocator.maintained import REFERENCE_POLICY, reference_policy

    cal = load_script("calibrate_prescriptive")
    doc = json.loads((RESULTS / "baselines-prescriptive.json").read_text())
    rows = cal.headroom(doc)
    assert {r["rule"] for r in rows.values()} == {reference_policy("prescriptive")}
    assert reference_policy("prescriptive") in TUNED_POLICIES["prescriptive"]
    assert reference_policy("maintenance") == REFERENCE_POLICY == "wear_aware+life10"
