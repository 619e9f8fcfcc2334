"""What the hybrid set SAC learns from on ``uav_fleet_v1`` (issue 30's three defects, and the
forecast in the rows): the requests the simulator accepted, a head that only asks where a slot
is free, a wait's transition discounted once per mission, and the demand forecast in the rows
of ``prescriptive``."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch

from allocator.features import (
    FORECAST_COLUMNS,
    FORECAST_WINDOWS,
    MAINTENANCE_COLUMNS,
    FeatureConfig,
    forecast_columns,
    scenario_columns,
)
from allocator.maintained import MaintainedSetAllocatorEnv, check_scenario
from allocator.replay import Batch
from allocator.sac import SACConfig
from allocator.set_policy import SetActor, accepted, request_mask
from allocator.set_sac import SetSACAgent
from uav_fleet_env.core.demand import DemandParams
from uav_fleet_env.core.maintenance import scenario_params

HYBRID = {"target_entropy": 0.05}
RULE = "wear_aware+deadline10"


def v1_env(scenario="maintenance", sizes=(3,), num_envs=2, **overrides):
    params = scenario_params(scenario, **overrides)
    seq = np.random.SeedSequence(0)
    features = FeatureConfig(action="direct")
    return MaintainedSetAllocatorEnv(features, sizes, num_envs, params, seq.spawn)


# -- (1) the stored requests are the accepted ones ---------------------------------------------
def test_the_env_stores_the_requests_the_simulator_accepted_not_the_ones_made():
    env = v1_env()  # one hangar slot, free at the start
    env.reset()
    action = np.zeros((2, 6), np.float32)
    action[:, :3] = 1 / 3
    action[:, 3:] = [1, 1, 0]  # two requests for one slot: the lower index goes
    env.step(action)
    _, stored, *_ = env.ready
    np.testing.assert_array_equal(stored[:, 3:], [[1, 0, 0], [1, 0, 0]])
    np.testing.assert_array_equal(stored[:, :3], action[:, :3])
    assert action[0, 4] == 1.0  # the caller's array is not changed


def test_the_critic_scores_accepted_requests_in_index_order_up_to_the_free_slots():
    features = torch.zeros(3, 4, 5)
    features[0, :, -1], features[1, :, -1], features[2, :, -1] = 1.0, 2.0, 0.0
    asks = torch.tensor([[0.0, 1, 1, 0], [1, 1, 1, 0], [1, 0, 0, 0]])
    want = torch.tensor([[0.0, 1, 0, 0], [1, 1, 0, 0], [0, 0, 0, 0]])
    torch.testing.assert_close(accepted(asks, features), want)


# -- (2) the head asks only where a slot is free -----------------------------------------------
def test_the_request_head_is_masked_to_uavs_up_with_a_slot_free():
    g = torch.Generator().manual_seed(0)
    actor = SetActor(6, (16, 16), g, "dirichlet", requests=True)
    with torch.no_grad():
        actor.head[-1].bias[-1] = 5.0  # would ask almost surely
    x = torch.rand(2, 4, 6, generator=g)
    x[0, :, -1], x[1, :, -1] = 1.0, 0.0  # one slot free; none
    mask = torch.ones(2, 4, dtype=torch.bool)
    mask[0, 3] = False
    _, req = actor.with_requests(x, mask)
    torch.testing.assert_close(req.mask, request_mask(x, mask))
    assert req.mask[0].tolist() == [True, True, True, False] and not req.mask[1].any()
    assert (req.probs[1] == 0).all() and req.entropy()[1] == 0 and (req.mode[1] == 0).all()
    assert (req.mode[0, :3] == 1).all()


def test_rows_with_no_slot_free_neither_train_the_head_nor_count_in_its_entropy():
    agent = SetSACAgent(7, 3, SACConfig(hidden_sizes=(16, 16), batch_size=16), 0, HYBRID)
    obs = np.random.default_rng(0).random((32, 3, 7)).astype(np.float32)
    obs[..., -1] = 1.0  # all up
    obs[..., -2] = 0.0  # no slot free anywhere
    action = agent.random_actions(obs)
    agent.buffer.add(obs, action, np.zeros(32), obs, np.zeros(32), np.zeros(32))
    before = agent.log_alpha_requests.detach().clone()
    m = agent.update()
    assert m["request_entropy"] == 0 and m["request_rate"] == 0
    # no UAV could ask: the temperature's gap is 0 (want and entropy both 0), it stays
    torch.testing.assert_close(agent.log_alpha_requests.detach(), before)


# -- (3) a wait's transition is discounted once per mission --------------------------------------
def test_the_target_discounts_a_transition_of_k_missions_by_gamma_to_the_k():
    gamma = 0.9
    cfg = SACConfig(hidden_sizes=(16, 16), batch_size=4, gamma=gamma)
    agent = SetSACAgent(7, 3, cfg, 0, HYBRID)
    obs = torch.rand(4, 3, 7)
    obs[..., -1] = 1.0
    reward = torch.tensor([1.0, -2.0, 0.5, 0.0])

    def target(missions):
        batch = Batch(obs, torch.zeros(4, 6), reward, obs, torch.zeros(4), torch.zeros(4),
                      missions)  # fmt: skip
        state = agent.generator.get_state()
        out = agent.soft_target(batch, agent.alpha, agent.alpha)
        agent.generator.set_state(state)  # the same next actions for both
        return out

    one, k = target(torch.ones(4)), torch.tensor([1.0, 2.0, 3.0, 5.0])
    torch.testing.assert_close(target(k), reward + gamma ** (k - 1) * (one - reward))


def test_the_replay_buffer_keeps_the_missions_and_refuses_fewer_than_one():
    agent = SetSACAgent(7, 3, SACConfig(hidden_sizes=(16,), batch_size=4), 0, HYBRID)
    obs = np.ones((4, 3, 7), np.float32)
    agent.buffer.add(
        obs, np.zeros((4, 6)), np.zeros(4), obs, np.zeros(4), np.zeros(4), [1, 2, 3, 4]
    )
    assert sorted(agent.buffer.missions[:4].tolist()) == [1, 2, 3, 4]
    with pytest.raises(ValueError, match="missions must be >= 1"):
        agent.buffer.add(
            obs, np.zeros((4, 6)), np.zeros(4), obs, np.zeros(4), np.zeros(4), np.zeros(4)
        )
    state = agent.buffer.state_dict()
    del state["missions"]
    with pytest.raises(ValueError, match="older version"):
        agent.buffer.load_state_dict(state)


# -- the forecast in the rows ------------------------------------------------------------------
def test_prescriptive_rows_carry_the_forecast_before_the_time_and_slot_columns():
    env = v1_env("prescriptive", sizes=(4,), num_envs=3)
    rows = env.reset()
    f = FeatureConfig(action="direct").for_fleet(4).uav_dim
    assert scenario_columns("prescriptive") == MAINTENANCE_COLUMNS + FORECAST_COLUMNS
    assert scenario_columns("maintenance") == MAINTENANCE_COLUMNS
    assert rows.shape == (3, 4, f + MAINTENANCE_COLUMNS + FORECAST_COLUMNS)
    np.testing.assert_array_equal(rows[..., -2], 1.0)  # one slot, free: still the last feature
    np.testing.assert_array_equal(rows[..., -3], 1.0)  # the whole episode left
    windows = rows[..., -3 - FORECAST_WINDOWS : -3]
    sim = env.sims[0]
    fleet_range = sim.params.demand.fleet_range
    want = np.stack([w.mean(axis=1) for w in np.array_split(sim.forecast(), 6, axis=1)], 1)
    np.testing.assert_allclose(windows[:, 0], want / fleet_range, rtol=1e-6)
    assert (windows == windows[:, :1]).all()  # the fleet's, in every row
    dead = rows[..., -4 - FORECAST_WINDOWS]
    assert (dead > 0).all()  # new UAVs outlast the upcoming mission


def test_forecast_columns_of_a_short_forecast_leave_the_empty_windows_at_zero():
    out = forecast_columns(np.array([[3.0, 0.0]]), np.array([[100.0, 200.0]]), 200.0)
    assert out.shape == (1, 2, FORECAST_COLUMNS)
    np.testing.assert_allclose(out[0, 0, 1:], [0.5, 1.0, 0, 0, 0, 0])
    assert out[0, 1, 0] == 0.0 and out[0, 0, 0] == pytest.approx(np.log1p(3.0) / 2.0)


def test_a_head_trained_with_a_forecast_is_refused_where_it_differs():
    with pytest.raises(ValueError, match="demand"):
        check_scenario("prescriptive", scenario_params("prescriptive", demand=None))
    with pytest.raises(ValueError, match="demand"):
        check_scenario(
            "prescriptive", scenario_params("prescriptive", demand=DemandParams(forecast=10))
        )
    with pytest.raises(ValueError, match="demand"):
        check_scenario("maintenance", scenario_params("maintenance", demand=DemandParams()))
    with pytest.warns(UserWarning, match="demand"):  # the noise is not read: it flies
        check_scenario(
            "prescriptive", scenario_params("prescriptive", demand=DemandParams(forecast_noise=0.1))
        )


# -- demonstrations: the tuned rule through the trainer's env ----------------------------------
def test_the_rule_flown_through_the_trainer_env_earns_what_the_harness_measures():
    from baselines.harness import run_fleet_policy
    from baselines.registry import make_fleet_policy

    params = scenario_params("prescriptive", max_cycles=60)
    env = MaintainedSetAllocatorEnv(FeatureConfig(action="direct"), (4,), 3, params,
                                    lambda n: list(range(n)))  # fmt: skip
    env.reset()
    total = np.zeros(3)
    for _ in range(60):
        t = env.step(env.rule_actions("wear_aware+deadline10"))
        total += t.reward
    want = run_fleet_policy(make_fleet_policy("wear_aware+deadline10"), 4, params, np.arange(3))
    # the same but for the trainer's float32 actions
    np.testing.assert_allclose(total, want.ret, rtol=1e-6)


def test_the_rule_must_follow_the_fleets_from_the_episodes_start():
    env = v1_env()
    env.reset()
    env.step(np.tile(np.r_[np.full(3, 1 / 3), np.zeros(3)], (2, 1)).astype(np.float32))
    with pytest.raises(RuntimeError, match="every step from the episodes' start"):
        env.rule_actions("wear_aware+life10")
    with pytest.raises(ValueError, match="end together"):
        env = v1_env("attrition", max_cycles=20)
        env.reset()
        env.rule_actions("wear_aware+rtf")


def test_cloning_the_rule_brings_the_residual_head_to_its_requests_at_the_target_entropy():
    from allocator.set_sac import bernoulli_of_entropy, split

    params = scenario_params("prescriptive", max_cycles=60)
    seeds = np.random.SeedSequence(0).spawn
    env = MaintainedSetAllocatorEnv(FeatureConfig(action="residual"), (4,), 8, params, seeds, RULE)
    cfg = SACConfig(hidden_sizes=(32, 32), batch_size=128, buffer_size=5000, actor_lr=3e-3)
    agent = SetSACAgent(env.reset().shape[-1], 4, cfg, 0, HYBRID)
    for _ in range(60):
        env.step(env.rule_actions(RULE))
        o, a, r, nxt, term, trunc, k = env.ready
        agent.buffer.add(o, a, r, nxt, term, trunc, k)
    for _ in range(400):
        agent.clone_step()
    n = len(agent.buffer)
    features, mask = split(torch.from_numpy(agent.buffer.obs[:n]))
    with torch.no_grad():
        _, bern = agent.actor.with_requests(features, mask)
    asked = torch.from_numpy(agent.buffer.action[:n, 4:]) > 0.5
    assert asked.any()
    torch.testing.assert_close(bern.mode.bool(), asked & bern.mask, rtol=0, atol=0)
    p = bernoulli_of_entropy(HYBRID["target_entropy"])  # not certainty: the critic must see
    quiet = bern.probs[bern.mask & ~asked]
    assert 0.3 * p < float(quiet.median()) < 3 * p


# -- residual actions on the scenario's tuned rule ---------------------------------------------


def test_the_uniform_residual_action_flies_the_rule_and_its_request_is_in_the_row():
    from baselines.harness import run_fleet_policy
    from baselines.registry import make_fleet_policy

    params = scenario_params("prescriptive", max_cycles=60)
    features = FeatureConfig(action="residual")
    env = MaintainedSetAllocatorEnv(features, (4,), 3, params, lambda n: list(range(n)), RULE)
    rows = env.reset()
    f = features.for_fleet(4).uav_dim
    assert rows.shape[-1] == f + scenario_columns("prescriptive", residual=True)
    total, asked = np.zeros(3), 0
    for _ in range(60):
        demo = env.rule_actions(RULE)  # the rule's requests; uniform residual shares
        rule_asks = rows[..., -5 - FORECAST_COLUMNS + 1]  # after the missions left
        np.testing.assert_array_equal(rule_asks, demo[:, 4:])
        asked += int(demo[:, 4:].sum())
        t = env.step(demo)
        total += t.reward
        rows = t.obs
    want = run_fleet_policy(make_fleet_policy(RULE), 4, params, np.arange(3))
    np.testing.assert_allclose(total, want.ret, rtol=1e-6)
    assert asked == int(want.maintenance.sum())


def test_residual_actions_on_the_planner_fly_the_planner_with_the_uniform_action():
    from allocator.maintained import PLANNERS, residual_prior
    from baselines.harness import run_fleet_policy
    from baselines.registry import make_fleet_policy

    features = FeatureConfig(action="residual", v1_prior="planner")
    planner = residual_prior(features, "prescriptive")
    assert planner == PLANNERS["prescriptive"] == "lookahead+margin2"
    params = scenario_params("prescriptive", max_cycles=60)
    env = MaintainedSetAllocatorEnv(features, (4,), 3, params, lambda n: list(range(n)), planner)
    env.reset()
    total = np.zeros(3)
    for _ in range(60):
        total += env.step(env.rule_actions(planner)).reward
    want = run_fleet_policy(make_fleet_policy(planner), 4, params, np.arange(3))
    np.testing.assert_allclose(total, want.ret, rtol=1e-6)
    rule = run_fleet_policy(make_fleet_policy(RULE), 4, params, np.arange(3))
    assert not np.allclose(want.ret, rule.ret)  # the planner is not the rule on these episodes


def test_a_checkpoint_whose_features_lack_v1_prior_is_refused_by_name(tmp_path):
    from allocator.checkpoint import load_policy
    from allocator.pretrained import checkpoint

    with checkpoint("uav_fleet_v1-prescriptive") as path:
        state = torch.load(path, weights_only=True)
    assert state["features"]["v1_prior"] == "planner"  # the shipped one corrects the planner
    old = dict(state, format="uav-fleet-rl/policy/4")
    for features in (old["features"], old["train_config"]["features"]):
        del features["v1_prior"]
    torch.save(old, tmp_path / "old.pt")
    with pytest.raises(ValueError, match="'uav-fleet-rl/policy/4' checkpoint of an earlier"):
        load_policy(tmp_path / "old.pt")


def test_a_planner_prior_is_refused_where_there_is_none_or_nothing_reads_it():
    from allocator.maintained import residual_prior
    from allocator.train import TrainConfig

    with pytest.raises(ValueError, match="v1_prior 'plan' is not one of"):
        FeatureConfig(v1_prior="plan")
    with pytest.raises(ValueError, match="scenario 'maintenance' has no planner"):
        residual_prior(FeatureConfig(action="residual", v1_prior="planner"), "maintenance")
    planner = FeatureConfig(v1_prior="planner")
    unread = "needs --env uav_fleet_v1 and --features.action residual"
    with pytest.raises(ValueError, match=unread):
        TrainConfig(features=planner).validate()  # v0 reads features.prior
    direct = FeatureConfig(action="direct", v1_prior="planner")
    with pytest.raises(ValueError, match=unread):
        TrainConfig(env="uav_fleet_v1", scenario="prescriptive", arch="set", n_uavs_list=[4],
                    features=direct).validate()  # fmt: skip
    with pytest.raises(ValueError, match="scenario 'maintenance' has no planner"):
        TrainConfig(env="uav_fleet_v1", scenario="maintenance", arch="set", n_uavs_list=[4],
                    features=planner).validate()  # fmt: skip


def test_a_rule_margin_is_refused_where_it_is_bad_or_nothing_reads_it():
    from allocator.train import TrainConfig, request_settings

    residual = FeatureConfig(action="residual", v1_prior="planner")
    v1 = dict(env="uav_fleet_v1", scenario="prescriptive", arch="set", n_uavs_list=[4])
    cfg = TrainConfig(**v1, features=residual, rule_margin=0.5)
    cfg.validate()
    assert request_settings(cfg)["rule_margin"] == 0.5  # what the head must beat
    for bad in (-1.0, math.nan, math.inf, "2"):
        with pytest.raises(ValueError, match=r"rule_margin(=.2.: expected float| must be)"):
            TrainConfig(**v1, features=residual, rule_margin=bad).validate()
    unread = "rule_margin is what residual actions on uav_fleet_v1 must beat"
    with pytest.raises(ValueError, match=unread):
        TrainConfig(rule_margin=0.5).validate()  # v0
    with pytest.raises(ValueError, match=unread):
        TrainConfig(**v1, features=FeatureConfig(action="direct"), rule_margin=0.5).validate()


def test_residual_shares_fly_the_rules_weights_times_the_action_where_enabled(monkeypatch):
    import allocator.maintained as maintained_mod
    from allocator.maintained import MaintainedRows
    from baselines.availability import AvailabilityObservation
    from uav_fleet_env.core.maintenance import MaintainedFleets

    sim = MaintainedFleets(4, scenario_params("prescriptive", max_cycles=40))
    sim.reset([0, 1])
    rows = MaintainedRows(FeatureConfig(action="residual").for_fleet(4), RULE)
    rows.reset(4)
    obs = AvailabilityObservation.of(sim)
    rows.rows(obs)
    asks = np.zeros((2, 4), bool)
    a = np.array([[0.7, 0.1, 0.1, 0.1], [0.25, 0.25, 0.25, 0.25]])
    rule = rows.shares(np.full((2, 4), 0.25), asks, obs)
    np.testing.assert_allclose(rule / rule.sum(1, keepdims=True), rows.prior)  # no visit due
    np.testing.assert_array_equal(rows.shares(a, asks, obs), rule)  # the rule's shares fly
    monkeypatch.setattr(maintained_mod, "RESIDUAL_SHARES", True)
    np.testing.assert_allclose(rows.shares(a, asks, obs), rule * a)
    with pytest.raises(ValueError, match="name it"):
        MaintainedRows(FeatureConfig(action="residual"))
    with pytest.raises(ValueError, match="non-privileged rule"):
        MaintainedRows(FeatureConfig(action="residual"), "oracle+life10")
    attrition = scenario_params("attrition")
    with pytest.raises(ValueError, match="end together"):
        MaintainedSetAllocatorEnv(FeatureConfig(action="residual"), (3,), 2, attrition,
                                  np.random.SeedSequence(0).spawn, RULE)  # fmt: skip


def test_the_request_head_fits_each_uavs_request_alone_against_none(monkeypatch):
    """With the others' requests as sampled, a lower index that asked takes the one slot: the
    advantage reads 0 and its Boltzmann target 1/2, which feeds rising requests on themselves.
    The head is fitted to one UAV's request alone against none."""
    import allocator.set_sac as set_sac_mod

    seen = []

    def advantage(critic, features, shares, mask, requests, uav):
        seen.append(requests.clone())
        return torch.zeros(features.shape[0])

    monkeypatch.setattr(set_sac_mod, "request_advantages", advantage)
    agent = SetSACAgent(7, 3, SACConfig(hidden_sizes=(16, 16), batch_size=16), 0, HYBRID)
    with torch.no_grad():
        agent.actor.head[-1].bias[-1] = 3.0  # most UAVs ask: the others' would take the slot
    obs = np.random.default_rng(0).random((32, 3, 7)).astype(np.float32)
    obs[..., -1], obs[..., -2] = 1.0, 1.0  # all up, one slot free
    agent.buffer.add(obs, agent.random_actions(obs), np.zeros(32), obs, np.zeros(32), np.zeros(32))
    agent.update()
    assert seen and all((r == 0).all() for r in seen)


def test_the_rule_warm_up_runs_some_slots_to_failure_and_clones_only_the_rules_decisions(tmp_path):
    from allocator import train as train_mod
    from allocator.run_directory import RunDirectory
    from allocator.train import TrainConfig

    cfg = TrainConfig(
        env="uav_fleet_v1", scenario="prescriptive", arch="set", n_uavs_list=(3,), num_envs=8,
        warmup_steps=40, bc_updates=5, warmup_policy="rule", total_steps=40, eval_episodes=2,
        checkpoint_every=1000, features=FeatureConfig(action="residual"),
        sac=SACConfig(batch_size=32, hidden_sizes=(16, 16), buffer_size=2000),
    ).resolved()  # fmt: skip
    trainer = train_mod.Trainer(cfg, RunDirectory.create(tmp_path / "r", cfg.to_dict(), "test"))
    trainer.start()
    trainer.run_loop()  # the warm-up only: 40 steps
    failing = trainer._run_to_failure
    assert failing.sum() == 2  # a quarter of the slots
    buffer, demos = trainer.agent.buffer, trainer.demos
    assert demos is not None and len(buffer) == 8 * 40 and len(demos) == 6 * 40
    # the demonstrations hold the rule's requests; the failing slots' asked nothing
    assert demos.action[: len(demos), 3:].sum() > 0
    asked = buffer.action[: len(buffer), 3:].sum()
    assert asked == demos.action[: len(demos), 3:].sum()
    trainer._behaviour_cloning()
    assert trainer.demos is None


def test_the_rule_margin_keeps_the_head_on_the_rule_where_the_critic_is_unsure(monkeypatch):
    """A residual head overrules the rule's request only where the critic's advantage exceeds
    the margin: with an advantage of 0 everywhere its requests go where the rule's do."""
    import allocator.set_sac as set_sac_mod
    from allocator.set_sac import check_maintenance, split

    monkeypatch.setattr(set_sac_mod, "request_advantages",
                        lambda critic, features, *_: torch.zeros(features.shape[0]))  # fmt: skip
    settings = {**HYBRID, "rule_column": -3, "rule_margin": 1.0}
    cfg = SACConfig(hidden_sizes=(16, 16), batch_size=64, lr=1e-2, actor_lr=1e-2)
    agent = SetSACAgent(8, 3, cfg, 0, settings)
    obs = np.random.default_rng(0).random((64, 3, 8)).astype(np.float32)
    obs[..., -1], obs[..., -2] = 1.0, 1.0  # all up, one slot free
    obs[..., -4] = 0.0
    obs[:, 0, -4] = 1.0  # the rule asks for UAV 0 (the column 3 from the features' end)
    agent.buffer.add(obs, agent.random_actions(obs), np.zeros(64), obs, np.zeros(64), np.zeros(64))
    features, mask = split(torch.from_numpy(obs))
    for _ in range(150):
        agent.update()
    with torch.no_grad():
        probs = agent.actor.with_requests(features, mask)[1].probs
    assert float(probs[:, 0].mean()) > 0.9 and float(probs[:, 1:].mean()) < 0.1
    for bad in ({**settings, "rule_column": 2}, {**settings, "rule_margin": -1.0},
                {**HYBRID, "rule_column": -3}):  # fmt: skip
        with pytest.raises(ValueError, match="rule_"):
            check_maintenance(bad)


@pytest.mark.parametrize("scenario", ["maintenance", "prescriptive"])
def test_a_residual_env_resumes_exactly_mid_episode(scenario):
    """The rule's weights, shares and estimate of the decision under way are in the state: the
    first step after a resume flies what the uninterrupted env flies."""
    rule = "wear_aware+life10" if scenario == "maintenance" else RULE
    params = scenario_params(scenario, max_cycles=40)

    def make(root):
        source = np.random.SeedSequence(root)
        env = MaintainedSetAllocatorEnv(FeatureConfig(action="residual"), (3, 4), 4, params,
                                        source.spawn, rule)  # fmt: skip
        return env, source

    a, source = make(0)
    a.reset()
    rng = np.random.default_rng(3)

    def busy():
        act = rng.random((4, 8)).astype(np.float32)
        act[:, 4:] = (act[:, 4:] > 0.8).astype(np.float32)
        return act

    for _ in range(7):
        a.step(busy())
    state = a.state_dict()
    b, _ = make(7)
    b.reset()
    b.load_state_dict(state)
    b._next_seeds = np.random.SeedSequence(0, n_children_spawned=source.n_children_spawned).spawn
    np.testing.assert_array_equal(b.observe(), a.observe())
    for _ in range(45):  # across the episodes' end
        act = busy()
        ta, tb = a.step(act), b.step(act)
        np.testing.assert_array_equal(ta.reward, tb.reward)
        np.testing.assert_array_equal(ta.obs, tb.obs)
    with pytest.raises(RuntimeError, match="restored mid-episode"):
        c, _ = make(7)
        c.reset()
        c.load_state_dict(state)
        c.rule_actions(rule)


def test_deferring_the_rules_visit_keeps_the_uav_flying():
    """On residual actions a UAV the rule sends to the hangar but the policy does not flies its
    weight (the rule's shares given the requests made): deferring a visit is not parking."""
    params = scenario_params("prescriptive", max_cycles=300)
    env = MaintainedSetAllocatorEnv(FeatureConfig(action="residual"), (4,), 4, params,
                                    lambda n: list(range(n)), RULE)  # fmt: skip
    env.reset()
    rows_of = env.rows[0]
    for _ in range(300):
        demo = env.rule_actions(RULE)
        asked = demo[:, 4:] > 0.5
        if asked.any():
            break
        env.step(demo)
    assert asked.any(), "the rule sends a UAV within an episode"
    seen = env._obs[0]
    f, u = np.argwhere(asked)[0]
    assert rows_of.prior[f, u] == 0  # the rule's own shares: it is in the hangar
    deferred = rows_of.shares(demo[:, :4], np.zeros_like(asked), seen)
    assert deferred[f, u] > 0  # the policy keeps it: it flies


def test_the_shipped_prescriptive_allocator_flies_its_scenario_and_refuses_another():
    from allocator.policy import FleetController
    from uav_fleet_env import uav_fleet_v1

    env = uav_fleet_v1.parallel_env(n_uavs=5, scenario="prescriptive", max_cycles=300,
                                    agent_death="remove")  # fmt: skip
    env.reset(seed=0)
    controller = FleetController.from_pretrained("uav_fleet_v1-prescriptive", env)
    for _ in range(40):
        actions = controller(env)
        assert set(actions) == set(env.agents)
        env.step(actions)
    other = uav_fleet_v1.parallel_env(n_uavs=5, scenario="maintenance")
    other.reset(seed=0)
    with pytest.raises(ValueError, match="demand"):
        FleetController.from_pretrained("uav_fleet_v1-prescriptive", other)


def test_the_learner_table_reads_the_committed_evaluation(capsys):
    import json
    from pathlib import Path

    from script_modules import load_script

    table = load_script("prescriptive_learner_table")
    path = Path(__file__).resolve().parents[1] / "results" / "prescriptive-learner-n8.json"
    doc = json.loads(path.read_text())
    rows = table.seed_rows(doc)
    assert [r["policy"] for r in rows] == [f"learned{i}" for i in range(5)]
    pair = {(p["policy"], p["vs"]): p["diff_mean"] for p in doc["paired"]}
    for r in rows:
        assert r["vs_rule"] == pair[r["policy"], "wear_aware+deadline10"]
        assert r["vs_planner"] == pair[r["policy"], "lookahead+margin2"]
    assert table.main([str(path)]) == 0
    assert "**5 seeds**" in capsys.readouterr().out
    with pytest.raises(SystemExit):  # a baselines document has no checkpoints
        table.main([str(path.parent / "baselines-prescriptive.json")])
