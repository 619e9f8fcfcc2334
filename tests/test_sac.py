"""SAC agent: determinism, checkpoints, validation, the target-entropy schedule (issue 4)."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch
from torch import nn

from allocator.entropy import EntropyScheduleConfig, TargetEntropySchedule
from allocator.networks import LEAKY_RELU_SLOPE, mlp
from allocator.replay import ReplayBuffer
from allocator.sac import SACAgent, SACConfig, metrics_to_floats

torch.set_num_threads(1)

OBS_DIM, K = 5, 4
SMALL = {"hidden_sizes": (16, 16), "batch_size": 32, "buffer_size": 512}


def _fill(agent: SACAgent, n: int = 64, seed: int = 0) -> None:
    rng = np.random.default_rng(seed)
    obs = rng.random((n, OBS_DIM), dtype=np.float32)
    agent.buffer.add(
        obs,
        agent.random_actions(n),
        rng.random(n),
        rng.random((n, OBS_DIM), dtype=np.float32),
        rng.random(n) < 0.1,
        rng.random(n) < 0.1,
    )


def _train(agent: SACAgent, steps: int, seed: int = 1) -> list[dict]:
    """Interleave acting, storing and updating, as a trainer would."""
    rng = np.random.default_rng(seed + agent.n_updates)
    history = []
    for _ in range(steps):
        obs = rng.random((2, OBS_DIM), dtype=np.float32)
        actions = agent.act(obs, deterministic=False)
        agent.buffer.add(obs, actions, actions[:, 0], obs, [False, True], [True, False])
        history.append(metrics_to_floats(agent.update()))
    return history


def _params(agent: SACAgent) -> list[torch.Tensor]:
    modules = (agent.actor, agent.critic, agent.critic_target)
    return [p.detach().clone() for m in modules for p in m.parameters()] + [agent.log_alpha]


def _assert_same(a: SACAgent, b: SACAgent) -> None:
    for p, q in zip(_params(a), _params(b), strict=True):
        torch.testing.assert_close(p, q, rtol=0, atol=0)


@pytest.mark.parametrize("policy", ["dirichlet", "gaussian-softmax", "logistic-normal"])
def test_two_seeded_runs_are_identical_and_other_seeds_differ(policy):
    cfg = SACConfig(policy=policy, **SMALL)
    runs = []
    for seed in (3, 3, 4):
        agent = SACAgent(OBS_DIM, K, cfg, seed=seed)
        _fill(agent)
        runs.append((agent, _train(agent, 10)))
    (a, ha), (b, hb), (_, hc) = runs
    assert ha == hb
    _assert_same(a, b)
    assert ha != hc


def test_resume_from_checkpoint_equals_uninterrupted_run(tmp_path):
    cfg = SACConfig(**SMALL, entropy=EntropyScheduleConfig(patience=2, timeout=5))
    straight = SACAgent(OBS_DIM, K, cfg, seed=7)
    _fill(straight)
    _train(straight, 6)
    tail_straight = _train(straight, 6, seed=99)

    first = SACAgent(OBS_DIM, K, cfg, seed=7)
    _fill(first)
    _train(first, 6)
    path = tmp_path / "agent.pt"
    first.save(path)
    state = torch.load(path, weights_only=True)  # only safe types inside
    assert state["n_updates"] == 6
    resumed = SACAgent.load(path, seed=12345)  # the seed is irrelevant: state is restored
    tail_resumed = _train(resumed, 6, seed=99)
    assert tail_resumed == tail_straight
    _assert_same(resumed, straight)
    np.testing.assert_array_equal(resumed.act(np.ones((3, OBS_DIM))), straight.act(np.ones((3, 5))))


def test_checkpoint_without_buffer_keeps_networks_and_scaling(tmp_path):
    agent = SACAgent(OBS_DIM, K, SACConfig(**SMALL), seed=0)
    _fill(agent)
    _train(agent, 2)
    from allocator.scaling import Scaling

    agent.scaling = Scaling(obs_scale=[2.0] * OBS_DIM, reward_scale=0.01)
    agent.save(tmp_path / "small.pt", include_buffer=False)
    loaded = SACAgent.load(tmp_path / "small.pt")
    assert len(loaded.buffer) == 0
    assert loaded.scaling == agent.scaling
    obs = np.full((1, OBS_DIM), 0.5, np.float32)
    np.testing.assert_array_equal(loaded.act(obs, True), agent.act(obs, True))


def test_loading_a_mismatched_or_corrupt_checkpoint_raises(tmp_path):
    agent = SACAgent(OBS_DIM, K, SACConfig(**SMALL), seed=0)
    state = agent.state_dict(include_buffer=False)
    with pytest.raises(ValueError, match="act_dim"):
        SACAgent(OBS_DIM, K + 1, SACConfig(**SMALL)).load_state_dict(state)
    with pytest.raises(ValueError, match="policy"):
        SACAgent(OBS_DIM, K, SACConfig(policy="logistic-normal", **SMALL)).load_state_dict(state)
    bad = tmp_path / "bad.pt"
    bad.write_bytes(b"not a checkpoint")
    with pytest.raises(ValueError, match="cannot read"):
        SACAgent.load(bad)
    with pytest.raises(FileNotFoundError):
        SACAgent.load(tmp_path / "missing.pt")


@pytest.mark.parametrize(
    "kwargs,match",
    [
        ({"batch_size": 600, "buffer_size": 512}, "batch_size"),
        ({"tau": 0.0}, "tau"),
        ({"tau": 1.5}, "tau"),
        ({"lr": -1e-3}, "lr"),
        ({"lr": 0.0}, "lr"),
        ({"lr": float("nan")}, "lr"),
        ({"actor_lr": -1e-5}, "actor_lr"),
        ({"policy": "beta"}, "unknown policy 'beta'"),
        ({"gamma": 1.2}, "gamma"),
        ({"initial_alpha": 0.0}, "initial_alpha"),
        ({"hidden_sizes": (16, 0)}, "hidden_sizes"),
        ({"entropy": {"mode": "linear"}}, "entropy mode"),
        ({"entropy": {"initial_gap": 0.0}}, "initial_gap"),
    ],
)
def test_bad_hyperparameters_raise(kwargs, match):
    with pytest.raises(ValueError, match=match):
        SACAgent(OBS_DIM, K, SACConfig(**{**SMALL, **kwargs}))


@pytest.mark.parametrize("policy", ["dirichlet", "gaussian-softmax", "logistic-normal"])
def test_symmetric_start_is_uniform_for_every_observation_at_the_target_entropy(policy):
    agent = SACAgent(OBS_DIM, K, SACConfig(**SMALL, policy=policy, symmetric_start=True), 0)
    obs = np.random.default_rng(0).normal(size=(16, OBS_DIM)).astype(np.float32)
    np.testing.assert_allclose(agent.act(obs, deterministic=True), 1.0 / K, rtol=1e-6)
    assert np.ptp(agent.act(obs), axis=0).min() > 0  # still a stochastic policy
    entropy = agent.actor(torch.as_tensor(obs)).entropy()
    if entropy is not None:  # logistic-normal has no analytic entropy
        target = float(agent.entropy_schedule.target)
        np.testing.assert_allclose(entropy.detach().numpy(), target, rtol=1e-4)


def test_critic_burn_in_leaves_actor_and_temperature_alone():
    agent = SACAgent(OBS_DIM, K, SACConfig(**SMALL), seed=0)
    _fill(agent)
    actor = [p.clone() for p in agent.actor.parameters()]
    critic = [p.clone() for p in agent.critic.parameters()]
    alpha = float(agent.alpha)
    metrics = agent.update(update_actor=False)
    assert all(torch.equal(a, b) for a, b in zip(actor, agent.actor.parameters(), strict=True))
    assert not all(
        torch.equal(a, b) for a, b in zip(critic, agent.critic.parameters(), strict=True)
    )
    assert float(agent.alpha) == alpha and torch.isfinite(metrics["entropy"])
    agent.update()
    assert not all(torch.equal(a, b) for a, b in zip(actor, agent.actor.parameters(), strict=True))


def test_unknown_config_field_raises():
    with pytest.raises(ValueError, match="batchsize"):
        SACConfig.from_dict({"batchsize": 3})


def test_update_before_warmup_raises_clearly():
    agent = SACAgent(OBS_DIM, K, SACConfig(**SMALL))
    with pytest.raises(RuntimeError, match="batch size"):
        agent.update()


def test_update_metrics_are_tensors_and_actions_on_simplex():
    agent = SACAgent(OBS_DIM, K, SACConfig(**SMALL), seed=0)
    _fill(agent)
    metrics = agent.update()
    assert all(isinstance(v, torch.Tensor) and v.ndim == 0 for v in metrics.values())
    gap = agent.config.entropy.initial_gap
    assert metrics["target_entropy"].item() == pytest.approx(-math.lgamma(K) - gap * (K - 1))
    for det in (False, True):
        a = agent.act(np.zeros((7, OBS_DIM)), deterministic=det)
        assert a.shape == (7, K) and np.all(a >= 0)
        np.testing.assert_allclose(a.sum(-1), 1.0, atol=1e-5)
    assert agent.act(np.zeros(OBS_DIM)).shape == (K,)


def test_critic_target_respects_termination_but_not_truncation():
    """With r = 0 everywhere, only bootstrapped transitions can have a nonzero target."""
    cfg = SACConfig(**{**SMALL, "batch_size": 8, "buffer_size": 8}, tau=1.0, lr=1e-9)
    agent = SACAgent(OBS_DIM, K, cfg, seed=0)
    obs = np.ones((8, OBS_DIM), np.float32)
    agent.buffer.add(obs, agent.random_actions(8), np.zeros(8), obs, np.ones(8), np.zeros(8))
    with torch.no_grad():  # make Q' large, so a bootstrap would show
        agent.critic_target.q1[-1].bias.fill_(100.0)
        agent.critic_target.q2[-1].bias.fill_(100.0)
    terminated_loss = agent.update()["critic_loss"].item()
    agent.buffer.truncated[:] = 1.0
    agent.buffer.terminated[:] = 0.0
    with torch.no_grad():
        agent.critic_target.q1[-1].bias.fill_(100.0)
        agent.critic_target.q2[-1].bias.fill_(100.0)
    truncated_loss = agent.update()["critic_loss"].item()
    assert terminated_loss < 10.0 < truncated_loss


def test_mlp_has_an_activation_after_every_hidden_layer():
    for hidden in ((8,), (8, 8), (8, 16, 8), (4, 4, 4, 4)):
        net = mlp(3, 2, hidden)
        kinds = [type(m) for m in net]
        assert kinds == [nn.Linear, nn.LeakyReLU] * len(hidden) + [nn.Linear]
        assert all(m.negative_slope == LEAKY_RELU_SLOPE for m in net if isinstance(m, nn.LeakyReLU))


def test_replay_buffer_wraps_and_checks_shapes():
    buf = ReplayBuffer(4, 2, 3, np.random.default_rng(0))
    for i in range(3):
        buf.add(
            np.full((2, 2), i), np.full((2, 3), 1 / 3), [i, i], np.zeros((2, 2)), [0, 1], [1, 0]
        )
    assert len(buf) == 4 and buf.pos == 2
    assert sorted(buf.reward.tolist()) == [1.0, 1.0, 2.0, 2.0]
    buf.add(np.zeros(2), np.full(3, 1 / 3), 5.0, np.zeros(2), True, False)  # a single transition
    assert buf.reward[2] == 5.0 and buf.terminated[2] == 1.0
    with pytest.raises(ValueError, match="action has shape"):
        buf.add(np.zeros((2, 2)), np.zeros((2, 4)), [0, 0], np.zeros((2, 2)), [0, 0], [0, 0])
    with pytest.raises(ValueError, match="NaN"):
        buf.add(np.zeros(2), np.full(3, np.nan), 0.0, np.zeros(2), False, False)
    batch = buf.sample(16)
    assert batch.obs.shape == (16, 2) and batch.obs.dtype == torch.float32


# ------------------------------------------------------------------ target-entropy schedule
def _schedule(k: int, **kw) -> TargetEntropySchedule:
    cfg = EntropyScheduleConfig(**{"patience": 5, "timeout": 40, "ema_lambda": 0.5, **kw})
    return TargetEntropySchedule(cfg, k, -math.lgamma(k), -math.lgamma(k))


@pytest.mark.parametrize("k", (2, 4, 8, 12))
def test_schedule_only_moves_down_and_stays_feasible(k):
    sched = _schedule(k)
    rng = np.random.default_rng(k)
    targets = [sched.target.item()]
    for _ in range(400):
        # A policy that tracks its target (sometimes noisily): the schedule should anneal.
        noise = rng.normal(0, 0.2 if rng.random() < 0.3 else 1e-4)
        sched.update(torch.tensor(targets[-1] + noise))
        targets.append(sched.target.item())
    diffs = np.diff(targets)
    assert np.all(diffs <= 0), "the target must never move up"
    assert targets[-1] < targets[0], "the target should have annealed"
    assert max(targets) < -math.lgamma(k), "the target must stay below the maximum entropy"
    assert sched.gap.item() <= sched.config.gap_max


def test_schedule_waits_for_patience_then_forced_step_after_timeout():
    k = 4
    sched = _schedule(k, patience=10, timeout=25)
    start = sched.target.item()
    for _ in range(9):  # converged, but not yet for `patience` updates
        sched.update(torch.tensor(start))
    assert sched.target.item() == start
    sched.update(torch.tensor(start))
    assert sched.target.item() == pytest.approx(start - sched.config.gap_step * (k - 1))
    # Far from the target (and noisy): only the timeout moves it.
    sched2 = _schedule(k, patience=10, timeout=25)
    for i in range(24):
        sched2.update(torch.tensor(0.0 if i % 2 else -5.0))
    assert sched2.n_steps.item() == 0
    sched2.update(torch.tensor(0.0))
    assert sched2.n_steps.item() == 1


def test_schedule_thresholds_scale_with_k():
    assert _schedule(8).mean_tol == pytest.approx(_schedule(4).mean_tol * 7 / 3)
    assert _schedule(4).mean_tol == pytest.approx(0.01)
    assert _schedule(4).std_tol == pytest.approx(0.05)


def test_fixed_mode_never_moves():
    sched = _schedule(4, mode="fixed")
    start = sched.target.item()
    for _ in range(100):
        sched.update(torch.tensor(start))
    assert sched.target.item() == start


def test_gaussian_softmax_target_is_minus_k_minus_gap():
    agent = SACAgent(OBS_DIM, K, SACConfig(policy="gaussian-softmax", **SMALL))
    gap = agent.config.entropy.initial_gap
    assert agent.entropy_schedule.target.item() == pytest.approx(-K - gap * (K - 1))
