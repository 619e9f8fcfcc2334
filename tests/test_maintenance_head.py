"""The set allocator's maintenance head on uav_fleet_v1 (issue 17): the Bernoulli requests, the
hybrid SAC agent, the v1 rows and training env, train.py --env uav_fleet_v1, and flying a
v1 checkpoint (and refusing it where its features do not exist)."""

from __future__ import annotations

import io
import json
import math
import shutil
from pathlib import Path

import numpy as np
import pytest
import torch

import allocator.train as train_mod
from allocator.checkpoint import load_policy
from allocator.features import MAINTENANCE_COLUMNS, FeatureConfig
from allocator.maintained import (
    MaintainedSetAllocatorEnv,
    MaintenanceHeadPolicy,
    accepted_requests,
    act_on_up,
)
from allocator.policy import AllocatorPolicy, FleetController
from allocator.sac import SACConfig
from allocator.set_policy import MaskedBernoulli, SetActor, SetCritic, request_advantages
from allocator.set_sac import SetSACAgent, check_maintenance
from baselines.availability import AvailabilityObservation
from baselines.harness import run_fleet_policy
from uav_fleet_env import uav_fleet_v0, uav_fleet_v1
from uav_fleet_env.core.maintenance import MaintainedFleets, scenario_params

HYBRID = {"target_entropy": 0.05}
DIM = FeatureConfig(action="direct").uav_dim + MAINTENANCE_COLUMNS  # a v1 row
V1_TINY = [
    "--env", "uav_fleet_v1", "--arch", "set", "--n-uavs-list", "2", "3", "--num-envs", "4",
    "--warmup-steps", "40", "--sac.batch-size", "32", "--eval-every", "300",
    "--eval-episodes", "4", "--checkpoint-every", "300", "--log-every", "100",
    "--sac.hidden-sizes", "16", "16", "--sac.buffer-size", "5000", "--actor-delay", "10",
    "--features.action", "direct", "--warmup-policy", "random", "--updates-per-step", "1",
]  # fmt: skip


def seeds(root: int = 0):
    seq = np.random.SeedSequence(root)
    return lambda n: seq.spawn(n)


def v1_env(sizes=(2, 3), num_envs=4, root=0, **overrides) -> MaintainedSetAllocatorEnv:
    params = scenario_params("maintenance", **overrides)
    return MaintainedSetAllocatorEnv(FeatureConfig(action="direct"), sizes, num_envs, params,
                                     seeds(root))  # fmt: skip


def hybrid_agent(uav_dim: int, n_max: int, seed: int = 0) -> SetSACAgent:
    cfg = SACConfig(hidden_sizes=(16, 16), batch_size=32, buffer_size=4000)
    return SetSACAgent(uav_dim, n_max, cfg, seed, maintenance=HYBRID)


# -- the requests' distribution ---------------------------------------------------------------
def test_masked_bernoulli_matches_torch_on_the_up_uavs_and_asks_nothing_of_the_others():
    g = torch.Generator().manual_seed(0)
    logits = torch.randn(64, 5, generator=g)
    mask = torch.rand(64, 5, generator=g) > 0.3
    mask[:, 0] = True
    dist = MaskedBernoulli(logits, mask)
    ref = torch.distributions.Bernoulli(logits=logits)
    x = ref.sample()
    want_lp = torch.where(mask, ref.log_prob(x), 0.0).sum(1)
    torch.testing.assert_close(dist.log_prob(x), want_lp)
    torch.testing.assert_close(dist.entropy(), torch.where(mask, ref.entropy(), 0.0).sum(1))
    draws = torch.stack([dist.sample(torch.rand(64, 5, generator=g)) for _ in range(400)])
    assert set(draws.unique().tolist()) <= {0.0, 1.0}
    assert (draws[:, ~mask] == 0).all()
    freq = draws.mean(0)[mask]
    np.testing.assert_allclose(freq.numpy(), torch.sigmoid(logits)[mask].numpy(), atol=0.1)


def test_request_advantages_flip_one_uav_against_the_twin_minimum():
    g = torch.Generator().manual_seed(3)
    critic = SetCritic(7, (16, 16), g, requests=True)
    x, mask = torch.randn(4, 5, 7, generator=g), torch.ones(4, 5, dtype=torch.bool)
    x[..., -1] = 5.0  # the free slots (a v1 row's last feature): every request accepted
    mask[2, 4] = False
    shares = torch.softmax(torch.randn(4, 5, generator=g).masked_fill(~mask, -torch.inf), 1)
    asks = ((torch.rand(4, 5, generator=g) > 0.6) & mask).float()
    uav = torch.tensor([0, 3, 1, 4])
    delta = request_advantages(critic, x, shares, mask, asks, uav)
    for row, i in enumerate(uav.tolist()):
        on, off = asks[row : row + 1].clone(), asks[row : row + 1].clone()
        on[0, i], off[0, i] = 1.0, 0.0
        args = (x[row : row + 1], shares[row : row + 1], mask[row : row + 1])
        want = torch.minimum(*critic(*args, on)) - torch.minimum(*critic(*args, off))
        torch.testing.assert_close(delta[row : row + 1], want)


def test_the_request_head_is_equivariant_and_the_critic_invariant_to_the_uav_order():
    g = torch.Generator().manual_seed(1)
    actor = SetActor(7, (16, 16), g, "dirichlet", requests=True)
    critic = SetCritic(7, (16, 16), g, requests=True)
    x, mask = torch.randn(3, 6, 7, generator=g), torch.ones(3, 6, dtype=torch.bool)
    mask[1, 2] = False
    perm = torch.randperm(6, generator=g)
    _, req = actor.with_requests(x, mask)
    _, req_p = actor.with_requests(x[:, perm], mask[:, perm])
    torch.testing.assert_close(req_p.logits, req.logits[:, perm])
    shares, asks = torch.rand(3, 6, generator=g), (torch.rand(3, 6, generator=g) > 0.5).float()
    q = critic(x, shares, mask, asks)
    q_p = critic(x[:, perm], shares[:, perm], mask[:, perm], asks[:, perm])
    for a, b in zip(q, q_p, strict=True):
        torch.testing.assert_close(a, b)
    with pytest.raises(ValueError, match="pass requests"):
        critic(x, shares, mask)
    with pytest.raises(ValueError, match="no maintenance head"):
        SetActor(7, (16,)).with_requests(x, mask)


@pytest.mark.parametrize(
    "bad", [{"target_entropy": 0.0}, {"target_entropy": 0.7}, {"target_entropy": "0.1"},
            {"target_entropy": 0.1, "x": 1}, 0.1],
)  # fmt: skip
def test_bad_maintenance_settings_are_named(bad):
    with pytest.raises(ValueError, match="maintenance"):
        check_maintenance(bad)


# -- the hybrid agent -------------------------------------------------------------------------
def test_the_hybrid_agent_acts_shares_and_requests_for_the_up_uavs_only():
    agent = hybrid_agent(8, 5)
    obs = np.random.default_rng(0).random((6, 5, 8)).astype(np.float32)
    obs[..., -1] = 1.0
    obs[2, 3:, -1] = 0.0  # two UAVs down in one fleet
    for deterministic in (False, True):
        action = agent.act(obs, deterministic)
        assert action.shape == (6, 10)
        shares, asks = action[:, :5], action[:, 5:]
        np.testing.assert_allclose(shares.sum(1), 1.0, rtol=1e-5)
        assert (shares[2, 3:] == 0).all() and (asks[2, 3:] == 0).all()
        assert set(np.unique(asks)) <= {0.0, 1.0}
    warm = agent.random_actions(obs)
    assert warm.shape == (6, 10) and (warm[2, 8:] == 0).all()


def fill(agent: SetSACAgent, n_steps: int = 3, root: int = 0) -> None:
    env = v1_env(root=root)
    obs = env.reset()
    for _ in range(n_steps):
        action = act_on_up(agent.random_actions, obs, 2 * env.n_max)
        t = env.step(action)
        o, a, r, nxt, term, trunc, k = env.ready
        agent.buffer.add(o, a, r * 0.01, nxt, term, trunc, k)
        obs = t.obs


def test_hybrid_updates_are_finite_seeded_and_resume_exactly():
    a, b = hybrid_agent(DIM, 3, seed=5), hybrid_agent(DIM, 3, seed=5)
    for agent in (a, b):
        fill(agent, 10)
    for _ in range(3):
        ma, mb = a.update(), b.update()
    for k in ma:
        assert torch.isfinite(ma[k]) and torch.equal(ma[k], mb[k]), k
    assert {"alpha_requests", "request_entropy", "request_rate"} <= set(ma)
    c = hybrid_agent(DIM, 3, seed=99)
    checkpoint = io.BytesIO()  # through a file, as a resume reads it (no tensors shared with a)
    torch.save(a.state_dict(), checkpoint)
    checkpoint.seek(0)
    c.load_state_dict(torch.load(checkpoint, weights_only=True))
    ma, mc = a.update(), c.update()
    for k in ma:
        assert torch.equal(ma[k], mc[k]), k
    plain = SetSACAgent(DIM, 3, SACConfig(hidden_sizes=(16, 16), batch_size=32, buffer_size=4000))
    with pytest.raises(ValueError, match="maintenance head"):
        plain.load_state_dict(a.state_dict())


def test_the_requests_temperature_rises_when_their_entropy_is_below_target():
    agent = hybrid_agent(DIM, 3, seed=2)
    fill(agent, 10)
    start = float(agent.log_alpha_requests.detach())
    for _ in range(20):
        m = agent.update()
    # the initial head asks with p = 1.8 %: entropy ~0.09 per UAV, above the target of 0.05
    assert float(m["request_entropy"]) > HYBRID["target_entropy"]
    assert float(agent.log_alpha_requests.detach()) < start
    agent.maintenance = {"target_entropy": 0.6}
    start = float(agent.log_alpha_requests.detach())
    for _ in range(20):
        agent.update()
    assert float(agent.log_alpha_requests.detach()) > start


# -- the v1 rows and env ----------------------------------------------------------------------
@pytest.mark.parametrize("scenario", ["maintenance", "repair"])
def test_the_simulator_accepts_the_requests_accepted_requests_predicts(scenario):
    sim = MaintainedFleets(5, scenario_params(scenario, max_cycles=60))
    sim.reset(list(range(8)))
    rng = np.random.default_rng(0)
    checked = 0
    while not sim.done.all():
        obs = AvailabilityObservation.of(sim)
        asks = rng.random(obs.up.shape) < 0.3
        want = accepted_requests(asks, obs)
        out = sim.step(np.ones(obs.up.shape), asks)
        np.testing.assert_array_equal(out.maintenance_started, want)
        np.testing.assert_array_equal(out.flew, obs.up & ~want)
        checked += int(want.sum())
    # repair has no preventive maintenance: every request is ignored and the UAV flies
    assert checked > 0 if scenario == "maintenance" else checked == 0


def test_v1_rows_carry_the_maintenance_columns_before_the_up_flag():
    env = v1_env(sizes=(3,), num_envs=2)
    rows = env.reset()
    f = FeatureConfig(action="direct").for_fleet(3).uav_dim
    assert rows.shape == (2, 3, f + MAINTENANCE_COLUMNS)
    time_left, free = rows[..., -3], rows[..., -2]
    np.testing.assert_array_equal(time_left, 1.0)
    np.testing.assert_array_equal(free, 1.0)  # one slot, free
    assert (rows[..., -4] > 0).all()  # missions left of new UAVs
    t = env.step(np.tile(np.r_[np.full(3, 1 / 3), np.zeros(3)], (2, 1)))
    np.testing.assert_allclose(t.obs[..., -3], 1.0 - 1 / 300, rtol=1e-6)


def test_the_env_never_stores_a_fleet_without_a_uav_up_and_ends_every_fleet_at_the_horizon():
    # no range cap: a UAV flies all it is given and wears fast; failures queue for one slot
    env = v1_env(sizes=(2, 3), num_envs=6, max_cycles=100, uav_range=math.inf)
    env.reset()
    rng = np.random.default_rng(0)
    stored, all_down, ends, spanned = 0, 0, 0, []
    paid, kept = 0.0, 0.0
    for _ in range(300):
        action = np.zeros((6, 6), np.float32)
        action[:, :3] = rng.random((6, 3))
        t = env.step(action)
        o, _, r, nxt, term, _, k = env.ready
        assert (o[..., -1].max(axis=1) > 0.5).all() and (nxt[..., -1].max(axis=1) > 0.5).all()
        stored += len(r)
        spanned.extend(k.tolist())
        paid += float(t.reward.sum())
        kept += float(r.sum())
        all_down += int((t.final_obs[..., -1].max(axis=1) < 0.5).sum())
        if t.ended.size:
            ends += 1
            assert term.all() and len(t.ended) == 6 and (t.missions == 100).all()
    assert ends == 3 and all_down > 0 and stored < 6 * 300
    # every reward lands in exactly one stored transition, the waits' too
    assert kept == pytest.approx(paid, rel=1e-5)
    # and every mission in exactly one: a wait's transition spans its missions (discounted
    # as many times by the target)
    assert sum(spanned) == 6 * 300 and max(spanned) > 1 and min(spanned) == 1


def v1_scenario_env(scenario, sizes=(2, 3), num_envs=4, root=0, **overrides):
    params = scenario_params(scenario, **overrides)
    source = np.random.SeedSequence(root)
    env = MaintainedSetAllocatorEnv(FeatureConfig(action="direct"), sizes, num_envs, params,
                                    source.spawn)  # fmt: skip
    env.source = source  # type: ignore[attr-defined]
    return env


def busy_actions(env, rng) -> np.ndarray:
    """Random shares and some maintenance requests, zero past each size."""
    a = rng.random((env.num_envs, 2 * env.n_max)).astype(np.float32)
    a[:, env.n_max :] = (a[:, env.n_max :] > 0.9).astype(np.float32)
    return a


@pytest.mark.parametrize("scenario", ["maintenance", "attrition"])
def test_the_env_resumes_exactly_from_a_state_at_an_episode_start_or_mid_episode(scenario):
    kw = {"max_cycles": 12}
    for cut in (0, 5):  # at the start (the seeds alone), mid-episode (the whole state)
        a = v1_scenario_env(scenario, **kw)
        a.reset()
        rng = np.random.default_rng(3)
        for _ in range(cut):
            a.step(busy_actions(a, rng))
        state = a.state_dict()
        assert ("fleets" in state) == (cut > 0)
        b = v1_scenario_env(scenario, root=7, **kw)
        b.reset()
        b.load_state_dict(state)
        np.testing.assert_array_equal(b.observe(), a.observe())
        # the seed source is the trainer's own state: b's continues where a's is
        spawned = a.source.n_children_spawned
        source = np.random.SeedSequence(0, n_children_spawned=spawned)
        b._next_seeds = source.spawn
        for _ in range(20):  # across episode ends
            act = busy_actions(a, rng)
            ta, tb = a.step(act), b.step(act)
            np.testing.assert_array_equal(ta.obs, tb.obs)
            np.testing.assert_array_equal(ta.reward, tb.reward)
            np.testing.assert_array_equal(ta.ended, tb.ended)
            for x, y in zip(a.ready, b.ready, strict=True):
                np.testing.assert_array_equal(x, y)


def test_attrition_fleets_restart_each_at_its_own_end_and_the_others_fly_on():
    """Partial resets: a fleet whose UAVs are all lost starts its next episode at once, as a
    whole reset would start it; the others' rows are what they would have been without it."""
    env = v1_scenario_env("attrition", sizes=(2,), num_envs=6, max_cycles=400)
    twin = v1_scenario_env("attrition", sizes=(2,), num_envs=6, max_cycles=400)
    env.reset()
    twin.reset()
    rng = np.random.default_rng(0)
    restarted = set()
    for _ in range(400):
        act = busy_actions(env, rng)
        t = env.step(act)
        u = twin.step(act)
        if t.ended.size and t.ended.size < env.num_envs:
            restarted.update(t.ended.tolist())
            ended = np.zeros(env.num_envs, bool)
            ended[t.ended] = True
            # the fleets flying on see exactly their twin's rows; the restarted ones a fresh
            # episode (its first rows: every UAV up, no mission flown)
            np.testing.assert_array_equal(t.obs[~ended], u.final_obs[~ended])
            assert (t.obs[ended][..., -1][:, :2] == 1.0).all()
            assert (env.sims[0].missions_elapsed[ended] == 0).all()
            break
    assert restarted, "no fleet ended before the others: the test tests nothing"


def test_bad_v1_actions_are_named():
    env = v1_env()
    with pytest.raises(RuntimeError, match=r"reset\(\) first"):
        env.step(np.zeros((4, 6), np.float32))
    env.reset()
    with pytest.raises(ValueError, match=r"shape \(4, 6\)"):
        env.step(np.zeros((4, 3)))
    action = np.full((4, 6), 0.5, np.float32)
    action[2, 1] = np.nan
    with pytest.raises(ValueError, match=r"slot\(s\) \[2\] are NaN"):
        env.step(action)
    action[2, 1], action[3, 0] = 0.5, -0.1
    with pytest.raises(ValueError, match=r"\[3\] are NaN, inf or negative"):
        env.step(action)


# -- train.py --env uav_fleet_v1 --------------------------------------------------------------
def v1_run(out: Path, steps: int, *extra: str) -> Path:
    train_mod.main([*V1_TINY, "--total-steps", str(steps), "--out", str(out), *extra])
    return out


@pytest.fixture(scope="module")
def v1_trained(tmp_path_factory) -> Path:
    return v1_run(tmp_path_factory.mktemp("v1") / "run", 300)


def test_a_v1_run_logs_its_requests_and_evaluates_against_the_tuned_rule(v1_trained):
    rows = (v1_trained / "eval.csv").read_text().splitlines()
    header = rows[0].split(",")
    assert {"allocator_return_mean", "n2_diff_mean", "n3_maintenance_mean"} <= set(header)
    metrics = (v1_trained / "metrics.csv").read_text().splitlines()
    assert "request_rate" in metrics[0]
    agent, features, cfg = load_policy(v1_trained / "best.pt")
    assert isinstance(agent, SetSACAgent) and agent.maintenance == HYBRID
    assert cfg["env"] == "uav_fleet_v1" and agent.uav_dim == features.uav_dim + MAINTENANCE_COLUMNS


@pytest.mark.slow
def test_two_seeded_v1_runs_are_identical_and_a_resume_continues_exactly(tmp_path):
    whole = v1_run(tmp_path / "whole", 600)
    part = v1_run(tmp_path / "part", 300)
    train_mod.main(["--resume", str(part), "--total-steps", "600"])
    a = torch.load(whole / "last.pt", weights_only=True)["agent"]["actor"]
    b = torch.load(part / "last.pt", weights_only=True)["agent"]["actor"]
    for k in a:
        assert torch.equal(a[k], b[k]), k
    assert (whole / "eval.csv").read_text() == (part / "eval.csv").read_text()
    assert (whole / "episodes.csv").read_text() == (part / "episodes.csv").read_text()


def test_an_attrition_run_resumes_exactly_from_a_checkpoint_mid_episode(tmp_path):
    """attrition's fleets end each at its own mission and start again while the others fly on
    (partial resets); a checkpoint between two of those ends holds the whole state."""
    args = ("--scenario", "attrition", "--checkpoint-every", "125", "--eval-every", "250")
    whole = v1_run(tmp_path / "whole", 250, *args)
    part = v1_run(tmp_path / "part", 125, *args)
    assert "fleets" in torch.load(part / "last.pt", weights_only=True)["envs"]  # mid-episode
    train_mod.main(["--resume", str(part), "--total-steps", "250"])
    a = torch.load(whole / "last.pt", weights_only=True)["agent"]["actor"]
    b = torch.load(part / "last.pt", weights_only=True)["agent"]["actor"]
    for k in a:
        assert torch.equal(a[k], b[k]), k
    episodes = (whole / "episodes.csv").read_text()
    assert episodes == (part / "episodes.csv").read_text()
    ends = {row.split(",")[0] for row in episodes.splitlines()[1:]}
    missions = {row.split(",")[3] for row in episodes.splitlines()[1:]}
    assert len(ends) > 1 and len(missions) > 1, "the fleets did not end at their own missions"


@pytest.mark.parametrize(
    ("args", "match"),
    [
        (["--env", "uav_fleet_v1"], "needs arch 'set'"),
        (["--env", "uav_fleet_v2", "--arch", "set"], "env 'uav_fleet_v2' is not one of"),
        (["--env", "uav_fleet_v1", "--arch", "set", "--scenario", "attrit"],
         "scenario 'attrit' is not one of"),
        (["--env", "uav_fleet_v1", "--arch", "set", "--features.action", "direct",
          "--request-entropy", "0.9"], "request_entropy must be in"),
        (["--env", "uav_fleet_v1", "--arch", "set", "--features.action", "residual",
          "--features.prior", "wear_aware"], "leave it at its default"),
        (["--env", "uav_fleet_v1", "--arch", "set", "--features.action", "residual",
          "--scenario", "attrition"], "fleets that end together"),
        (["--env", "uav_fleet_v1", "--arch", "set", "--features.action", "direct",
          "--max-distance", "300"], "max_distance=300 is not supported there"),
    ],
)  # fmt: skip
def test_bad_v1_settings_are_named(tmp_path, capsys, args, match):
    with pytest.raises(SystemExit):
        steps = [] if "--total-steps" in args else ["--total-steps", "3000"]
        train_mod.main([*args, *steps, "--checkpoint-every", "3000", "--out", str(tmp_path / "r")])
    assert match in capsys.readouterr().err
    assert not (tmp_path / "r").exists()


# -- flying a v1 checkpoint -------------------------------------------------------------------
class Watched(MaintenanceHeadPolicy):
    decisions = 0
    saw_down = 0

    def act(self, obs):
        shares, asks = super().act(obs)
        assert (shares[~obs.up] == 0).all()
        some = obs.up.any(axis=1)
        np.testing.assert_allclose(shares[some].sum(axis=1), 1.0, rtol=1e-5)
        Watched.decisions += 1
        Watched.saw_down += int((~obs.up).sum())
        return shares, asks


@pytest.mark.parametrize("n", [2, 5])
def test_a_v1_checkpoint_never_allocates_to_a_uav_that_is_down(v1_trained, n):
    agent, features, _ = load_policy(v1_trained / "best.pt")
    assert isinstance(agent, SetSACAgent)
    policy = Watched(agent, features.for_fleet(n))
    Watched.decisions = Watched.saw_down = 0
    metrics = run_fleet_policy(policy, n, scenario_params("maintenance", max_cycles=120),
                               np.arange(6, dtype=np.uint32))  # fmt: skip
    assert Watched.decisions == 120 and Watched.saw_down > 0
    assert np.isfinite(metrics.ret).all()


def test_the_controller_flies_a_v1_checkpoint_with_its_own_requests(v1_trained):
    # its own scenario's horizon: the policy reads the time left (another horizon is refused)
    env = uav_fleet_v1.parallel_env(n_uavs=4, scenario="maintenance", agent_death="remove")
    controller = FleetController(v1_trained / "best.pt", env)
    assert isinstance(controller.fleet_policy, MaintenanceHeadPolicy)
    env.reset(seed=1)
    while env.agents and env.unwrapped.num_moves < 60:  # 60 of its 300 missions
        actions = controller(env)
        assert set(actions) == set(env.agents)
        env.step(actions)
    assert env.agents and env.unwrapped.num_moves >= 60  # (a step skips missions all spend down)


def test_a_v1_checkpoint_is_refused_on_v0_by_name(v1_trained):
    with pytest.raises(ValueError, match="trained on uav_fleet_v1"):
        FleetController(v1_trained / "best.pt", uav_fleet_v0.parallel_env(n_uavs=3))
    policy = AllocatorPolicy.from_checkpoint(v1_trained / "best.pt", n_uavs=3)
    env = uav_fleet_v0.parallel_env(n_uavs=3)
    env.reset(seed=0)
    obs = policy_observation(env)
    with pytest.raises(ValueError, match="trained on uav_fleet_v1"):
        policy.act(obs)
    agent, features, _ = load_policy(v1_trained / "best.pt")
    assert isinstance(agent, SetSACAgent)
    with pytest.raises(ValueError, match="no maintenance head"):
        MaintenanceHeadPolicy(SetSACAgent(features.uav_dim, 3), features)
    assert math.isclose(agent.maintenance["target_entropy"], 0.05)  # type: ignore[index]


def test_evaluate_cli_scores_a_v1_checkpoint_on_its_scenario_next_to_every_baseline(
    v1_trained, tmp_path, capsys
):
    from allocator import evaluate as evaluate_mod
    from baselines.registry import default_policies

    out = tmp_path / "e.json"
    args = [str(v1_trained / "best.pt"), "--n-uavs", "3", "--episodes", "4", "--out", str(out)]
    assert evaluate_mod.main(args) == 0
    doc = json.loads(out.read_text())
    assert doc["config"]["scenario"] == "maintenance" and doc["config"]["n_uavs_list"] == [3]
    rows = {r["policy"]: r for r in doc["results"]}
    assert {"allocator", "bound", *default_policies("maintenance", True)} == set(rows)
    assert rows["allocator"]["privileged"] is False and rows["bound"]["privileged"] is True
    pair = next(p for p in doc["paired"] if (p["policy"], p["vs"]) == ("allocator", "bound"))
    assert pair["diff_mean"] == pytest.approx(
        rows["allocator"]["ret_mean"] - rows["bound"]["ret_mean"]
    )
    assert "| fleet | max distance | allocator |" in capsys.readouterr().out
    with pytest.raises(SystemExit):  # a v0 and a v1 checkpoint are not one comparison
        evaluate_mod.main([str(v1_trained / "best.pt"), "uav_fleet_v0-n4", "--names", "a", "b",
                           "--episodes", "2", "--out", str(tmp_path / "mixed.json")])  # fmt: skip
    assert "evaluate them apart" in capsys.readouterr().err


def policy_observation(env):
    from uav_fleet_env.observation import FleetObservation

    sim = env.unwrapped.sim
    return FleetObservation(
        health=np.clip(sim.health, 0, 1), hover=sim.mission_hover, cruise=sim.mission_cruise,
        active=np.ones(1, bool), layout=sim.layout, degradation=sim.degradation,
        mission=sim.mission_params,
    )  # fmt: skip


@pytest.mark.slow
def test_the_v1_table_pairs_each_seed_with_the_tuned_rule_and_the_ceiling(v1_trained, tmp_path,
                                                                          capsys):  # fmt: skip
    from script_modules import load_script

    table = load_script("v1_allocator_table")
    runs = tmp_path / "runs"
    for seed in (0, 1):  # two "seeds" (the same run): a t interval over seeds exists
        (runs / f"v1-s{seed}").mkdir(parents=True)
        shutil.copy(v1_trained / "best.pt", runs / f"v1-s{seed}" / "best.pt")
    out = tmp_path / "v1.json"
    args = [str(runs), "--out", str(out), "--episodes", "3", "--sizes", "3"]
    assert table.main(args) == 0
    (row,) = json.loads(out.read_text())["rows"]
    p = row["policies"]
    assert {"learned0", "learned1", "shares0", "wear_aware+life10", "oracle+life10",
            "set+life10"} <= set(p)  # fmt: skip
    shares = p["shares0"]["return"] - p["wear_aware+life10"]["return"]
    assert row["shares_vs_best"][0] == pytest.approx(shares)
    want = (p["learned0"]["return"] - p["equal+rtf"]["return"]) / (
        p["oracle+life10"]["return"] - p["equal+rtf"]["return"]
    )
    assert row["score"][0] == pytest.approx(want) and row["score"][0] == row["score"][1]
    diff = p["learned0"]["return"] - p["wear_aware+life10"]["return"]
    assert row["diff_vs_best"][0]["mean"] == pytest.approx(diff)
    assert "| 3 |" in capsys.readouterr().out
    with pytest.raises(SystemExit):  # a written result is never replaced silently
        table.main(args)
    assert "exists" in capsys.readouterr().err
    with pytest.raises(SystemExit):
        table.main([str(tmp_path / "nothing"), "--out", str(tmp_path / "x.json")])
    assert "no uav_fleet_v1 run" in capsys.readouterr().err


def test_the_request_head_moves_towards_the_critics_advantage(monkeypatch):
    """Where the critic says a request pays (advantage > 0), its probability rises; where it
    says it costs, it falls: the Boltzmann fit's direction."""
    import allocator.set_sac as set_sac_mod

    for sign in (+1.0, -1.0):
        agent = hybrid_agent(DIM, 3, seed=4)
        fill(agent, 10)

        def advantage(critic, features, shares, mask, requests, uav, sign=sign):
            return torch.full((features.shape[0],), sign)

        monkeypatch.setattr(set_sac_mod, "request_advantages", advantage)
        start = float(agent.update()["request_rate"])
        for _ in range(30):
            end = float(agent.update()["request_rate"])
        assert (end > start) if sign > 0 else (end < start), (sign, start, end)


def test_a_checkpoint_of_an_earlier_agent_format_is_named_as_such(tmp_path):
    from allocator.pretrained import checkpoint

    with checkpoint("uav_fleet_v0-set") as path:
        state = torch.load(path, weights_only=True)
    state["agent"]["format"] = "uav-fleet-rl/set-sac/1"
    old = tmp_path / "old.pt"
    torch.save(state, old)
    with pytest.raises(ValueError, match="written by an earlier version"):
        load_policy(old)
    state["agent"]["format"] = "something/else"
    torch.save(state, old)
    with pytest.raises(ValueError, match="malformed"):
        load_policy(old)
