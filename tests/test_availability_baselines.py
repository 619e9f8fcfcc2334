"""uav_fleet_v1's baselines, ceilings and paired harness (baselines.availability)."""

from __future__ import annotations

import json

import numpy as np
import pytest

from baselines import evaluate as evaluate_cli
from baselines.availability import AvailabilityObservation, RenewingWearFilter
from baselines.harness import evaluate_availability, paired
from baselines.registry import FAMILIES, TUNED_KNOBS, UNTUNED, default_policies, make_fleet_policy
from uav_fleet_env.core.maintenance import UP, MaintainedFleets, scenario_params

PARAMS = scenario_params("maintenance", max_cycles=60)


@pytest.mark.parametrize(
    ("name", "match"),
    [
        ("wear_aware", "expected <allocation>"),
        ("greedy+life3", "unknown v1 policy"),
        ("equal+rtf3", "rtf takes no knob"),
        ("equal+life", "needs one"),
        ("equal+sometimes4", "unknown v1 policy"),
        ("equal+life.", "unknown v1 policy"),
        ("equal+lifenan", "unknown v1 policy"),
    ],
)
def test_bad_policy_names_are_refused(name, match):
    with pytest.raises(ValueError, match=match):
        make_fleet_policy(name)


def test_the_privileged_policies_are_the_oracle_ones():
    for name in [*UNTUNED, *(f"{f}{k[0]:g}" for f, (_, k) in FAMILIES.items())]:
        assert make_fleet_policy(name).privileged == name.startswith("oracle")


def test_policies_never_ask_for_a_down_uav_nor_beyond_the_hangar():
    """Requests only for UAVs that are up, at most as many as the free slots: the simulator
    never has to refuse one, whatever the policy."""
    for name in ("wear_aware+life30", "equal+health0.6", "equal+periodic20", "oracle+life30"):
        policy = make_fleet_policy(name)
        sim = MaintainedFleets(4, PARAMS)
        sim.reset(list(range(16)))
        policy.reset(16, 4)
        asked = 0
        while not sim.done.all():
            obs = AvailabilityObservation.of(sim)
            weights, maintain = policy.act(obs)
            assert not (maintain & ~obs.up).any(), name
            assert (maintain.sum(axis=1) <= obs.free_slots).all(), name
            assert np.isfinite(weights).all() and (weights >= 0).all(), name
            out = sim.step(weights, maintain)
            assert not out.maintenance_refused.any(), name
            asked += int(maintain.sum())
        assert asked > 0, f"{name} never asked for maintenance: the test checks nothing"


def test_the_harness_is_paired_and_deterministic():
    names = ["equal+rtf", "wear_aware+life10", "oracle+life10"]
    a = evaluate_availability(names, 4, PARAMS, episodes=12, seed=3, batch=5)
    b = evaluate_availability(names, 4, PARAMS, episodes=12, seed=3, batch=12)
    for name in names:  # batching does not change an episode: slots are independent
        np.testing.assert_array_equal(a[name].ret, b[name].ret)
        np.testing.assert_array_equal(a[name].failures, b[name].failures)
    parts = a["wear_aware+life10"]
    np.testing.assert_allclose(
        parts.ret, parts.mission_reward - parts.repair_costs - parts.maintenance_costs
    )
    d = paired(a["wear_aware+life10"], a["equal+rtf"])
    assert d.mean == pytest.approx(float((parts.ret - a["equal+rtf"].ret).mean()))
    c = evaluate_availability(names, 4, PARAMS, episodes=12, seed=4)
    assert not np.array_equal(a["equal+rtf"].ret, c["equal+rtf"].ret)  # another seed


def test_preventive_maintenance_pays_where_failures_are_costly():
    """The sanity bar of the scenario: maintaining before failure beats running to failure."""
    params = scenario_params("maintenance", max_cycles=150)
    res = evaluate_availability(["equal+rtf", "wear_aware+life10"], 4, params, 40, seed=1)
    d = paired(res["wear_aware+life10"], res["equal+rtf"])
    assert d.ci95[0] > 0


def test_the_filter_restarts_the_parts_a_renewal_replaced():
    """After a maintenance visit the UAV's parts are new: the filter's estimate for them is a
    fresh one's, and the other UAVs' estimates keep their history."""
    params = scenario_params("maintenance", max_cycles=200, maintenance_time=1)
    sim = MaintainedFleets(2, params)
    sim.reset([5])
    filt = RenewingWearFilter()
    maintain = np.zeros((1, 2), dtype=bool)
    for t in range(60):
        obs = AvailabilityObservation.of(sim)
        est = filt.remaining(obs)
        if t == 6:  # back from its one-mission visit (mission 5), renewed
            assert sim.status[0, 0] == UP and sim.renewals[0, 0] == 1
            fresh = RenewingWearFilter().remaining(obs)
            np.testing.assert_allclose(est[0, 0], fresh[0, 0])
            assert not np.allclose(est[0, 1], fresh[0, 1])
            return
        maintain[0, 0] = t == 5
        flew = obs.up & ~maintain
        share = flew / flew.sum()
        filt.record(share * (obs.hover + obs.cruise)[:, None], obs)
        sim.step(share, maintain)
    pytest.fail("the UAV never came back")


def test_default_sets():
    assert default_policies("repair", preventive=False) == list(UNTUNED)
    names = default_policies("maintenance", preventive=True)
    assert len(names) == len(UNTUNED) + len(FAMILIES)
    assert {n.rstrip("0123456789.") for n in names[len(UNTUNED) :]} == set(FAMILIES)
    assert set(TUNED_KNOBS["maintenance"]) == set(FAMILIES)
    with pytest.raises(ValueError, match="no tuned knobs"):
        default_policies("attrition", preventive=True)


def test_the_command_line_writes_the_v1_document(tmp_path, capsys):
    out = tmp_path / "v1.json"
    evaluate_cli.main(["--env", "uav_fleet_v1", "--scenario", "repair", "--n-uavs-list", "3",
                       "--episodes", "6", "--seed", "0", "--out", str(out),
                       "--no-progress"])  # fmt: skip
    doc = json.loads(out.read_text())
    assert doc["config"]["env"] == "uav_fleet_v1" and doc["config"]["scenario"] == "repair"
    assert {r["policy"] for r in doc["results"]} == set(UNTUNED)
    assert all(r["privileged"] == r["policy"].startswith("oracle") for r in doc["results"])
    assert len(doc["paired"]) == len(UNTUNED) * (len(UNTUNED) - 1)
    assert "| 3 | 200 |" in capsys.readouterr().out


@pytest.mark.parametrize(
    ("argv", "match"),
    [
        (["--scenario", "repair"], "--scenario is for --env uav_fleet_v1"),
        (["--env", "uav_fleet_v1", "--scenario", "maintenence"], "did you mean 'maintenance'"),
        (["--env", "uav_fleet_v1", "--policies", "equal+lifee3"], "unknown v1 policy"),
        (["--env", "uav_fleet_v1", "--plots", "p"], "--plots is for uav_fleet_v0"),
        (["--env", "uav_fleet_v1", "--max-cycles", "9"], "--max-cycles is for uav_fleet_v0"),
        (["--env", "uav_fleet_v1", "--policies", "equal+rtf", "equal+rtf"], "a name twice"),
    ],
)
def test_the_command_line_refuses_bad_v1_input(tmp_path, capsys, argv, match):
    with pytest.raises(SystemExit):
        evaluate_cli.main([*argv, "--out", str(tmp_path / "x.json")])
    assert match in capsys.readouterr().err
    assert not (tmp_path / "x.json").exists()


# -- the rollout planners -------------------------------------------------------------------
def test_a_copy_that_assumes_a_fleets_state_flies_on_exactly_like_it():
    """assume() copies the whole fleet and the upcoming mission: with the fleet's own
    streams the copy's future is the fleet's, step for step."""
    real = MaintainedFleets(4, PARAMS)
    real.reset([7, 8])
    twin = MaintainedFleets(4, PARAMS)
    twin.reset([7, 8])
    rng = np.random.default_rng(0)
    for _ in range(25):  # get somewhere (no renewal yet: the copy's renewal streams are its own)
        real.step(rng.random((2, 4)))
    assert not real.renewals.any()
    for _ in range(25):  # the twin's streams are now 25 missions behind: advance them alike
        twin.step(np.ones((2, 4)), np.zeros((2, 4), dtype=bool))
    twin.assume(real, np.arange(2))
    for _ in range(30):
        w, m = rng.random((2, 4)), rng.random((2, 4)) < 0.05
        a, b = real.step(w, m), twin.step(w, m)
        for name in ("reward", "failed", "maintenance_started", "flown"):
            np.testing.assert_array_equal(getattr(a, name), getattr(b, name), err_msg=name)
        np.testing.assert_array_equal(real.health, twin.health)


def test_the_belief_is_consistent_with_what_was_observed():
    from baselines.planner import belief_sample

    sim = MaintainedFleets(4, PARAMS)
    sim.reset([3, 4, 5])
    filt = RenewingWearFilter()
    for _ in range(30):
        obs = AvailabilityObservation.of(sim)
        filt.remaining(obs)
        share = np.full((3, 4), 0.25)
        filt.record(share * (obs.hover + obs.cruise)[:, None], obs)
        sim.step(share)
    obs = AvailabilityObservation.of(sim)
    filt.remaining(obs)
    drawn = belief_sample(filt, obs, np.array([0, 0, 2]), np.random.default_rng(1))
    d = sim.degradation
    h = np.clip(obs.health[[0, 0, 2]], 0, 1)
    assert all(v.shape == (3, 4, sim.n_components) for v in drawn.values())
    assert (drawn["threshold"] <= h + 1e-12).all()  # an onset not yet seen lies below today
    assert (drawn["threshold"] >= d.onset_threshold_range[0] - 1e-12).all()
    assert (drawn["factor"] > 0).all()
    assert not np.array_equal(drawn["threshold"][0], drawn["threshold"][1])  # two draws


@pytest.mark.parametrize("name", ["rollout+life10", "oracle_rollout+life10"])
def test_a_planner_plays_by_the_rules(name):
    policy = make_fleet_policy(name)
    assert policy.privileged == name.startswith("oracle")
    params = scenario_params("maintenance", max_cycles=70)
    sim = MaintainedFleets(4, params)
    sim.reset([11, 12, 13])
    policy.reset(3, 4)
    asked = 0
    while not sim.done.all():
        obs = AvailabilityObservation.of(sim)
        weights, maintain = policy.act(obs)
        assert not (maintain & ~obs.up).any()
        assert (maintain.sum(axis=1) <= obs.free_slots).all()
        out = sim.step(weights, maintain)
        assert not out.maintenance_refused.any()
        asked += int(maintain.sum())
    assert asked > 0, "the planner never decided anything: the test checks nothing"


def test_planner_names_are_checked():
    with pytest.raises(ValueError, match="rollout\\+life<k>"):
        make_fleet_policy("rollout+health0.5")
