"""The permutation-equivariant allocator's parts (allocator.set_policy)."""

from __future__ import annotations

import math

import pytest
import torch

from allocator.set_policy import (
    SET_FAMILIES,
    MaskedDirichlet,
    MaskedGaussianSoftmax,
    SetActor,
    SetCritic,
    set_target_entropy,
)

F = 6


def nets(policy: str = "dirichlet") -> tuple[SetActor, SetCritic]:
    g = torch.Generator().manual_seed(0)
    return SetActor(F, (32, 32), g, policy), SetCritic(F, (32, 32), g)


@pytest.mark.parametrize("policy", SET_FAMILIES)
def test_permuting_the_uavs_permutes_the_policy_and_leaves_q_alone(policy):
    actor, critic = nets(policy)
    x = torch.randn(5, 7, F, generator=torch.Generator().manual_seed(1))
    mask = torch.rand(5, 7, generator=torch.Generator().manual_seed(2)) < 0.7
    mask[:, 0] = True
    perm = torch.randperm(7, generator=torch.Generator().manual_seed(3))
    d, dp = actor(x, mask), actor(x[:, perm], mask[:, perm])
    torch.testing.assert_close(d.mean[:, perm], dp.mean)
    torch.testing.assert_close(d.entropy(), dp.entropy())
    shares = d.mean
    q1, q2 = critic(x, shares, mask)
    p1, p2 = critic(x[:, perm], shares[:, perm], mask[:, perm])
    torch.testing.assert_close(q1, p1)
    torch.testing.assert_close(q2, p2)


@pytest.mark.parametrize("policy", SET_FAMILIES)
@pytest.mark.parametrize("n", [1, 2, 5, 32])
def test_one_network_for_any_n_uavs(n, policy):
    actor, critic = nets(policy)
    x, mask = torch.randn(3, n, F), torch.ones(3, n, dtype=torch.bool)
    a = actor(x, mask).rsample()
    assert a.shape == (3, n)
    torch.testing.assert_close(a.sum(dim=1), torch.ones(3))
    assert critic(x, a, mask)[0].shape == (3,)


def test_no_share_for_a_uav_that_is_down_and_mixed_k_densities_are_dirichlets():
    actor, _ = nets()
    torch.manual_seed(0)
    x = torch.randn(4, 5, F)
    mask = torch.tensor([[1, 1, 1, 1, 1], [1, 0, 1, 0, 1], [0, 0, 0, 1, 0], [1, 1, 0, 0, 0]]).bool()
    d = actor(x, mask)
    a = d.rsample()
    assert (a[~mask] == 0).all() and (d.mean[~mask] == 0).all()
    torch.testing.assert_close(a.sum(dim=1), torch.ones(4))
    for row in range(4):
        up = mask[row]
        if up.sum() < 2:  # a one-UAV simplex is a point: density and entropy 0
            assert d.log_prob(a)[row] == 0 and d.entropy()[row] == 0
            continue
        ref = torch.distributions.Dirichlet(d.concentration[row, up])
        torch.testing.assert_close(d.log_prob(a)[row], ref.log_prob(a[row, up]))
        torch.testing.assert_close(d.entropy()[row], ref.entropy())


def test_gaussian_softmax_shares_are_the_softmax_of_gaussian_logits_over_the_up_uavs():
    actor, _ = nets("gaussian-softmax")
    torch.manual_seed(0)
    x = torch.randn(3, 5, F)
    mask = torch.tensor([[1, 1, 1, 1, 1], [1, 0, 1, 0, 1], [0, 0, 0, 1, 0]]).bool()
    d = actor(x, mask)
    assert isinstance(d, MaskedGaussianSoftmax)
    torch.manual_seed(1)
    a, logp = d.rsample_with_log_prob()
    torch.manual_seed(1)
    logits = d.loc + d.log_std.exp() * torch.randn_like(d.loc)  # the same noise
    assert (a[~mask] == 0).all() and (d.mean[~mask] == 0).all()
    for row in range(3):
        up = mask[row]
        torch.testing.assert_close(a[row, up], torch.softmax(logits[row, up], 0))
        normal = torch.distributions.Normal(d.loc[row, up], d.log_std[row, up].exp())
        torch.testing.assert_close(logp[row], normal.log_prob(logits[row, up]).sum())
        torch.testing.assert_close(d.entropy()[row], normal.entropy().sum())
        torch.testing.assert_close(d.mean[row, up], torch.softmax(d.loc[row, up], 0))


def test_the_logistic_normal_has_no_set_form():
    with pytest.raises(ValueError, match="logistic-normal pins one UAV's logit"):
        SetActor(F, (8,), policy="logistic-normal")


@pytest.mark.parametrize("policy", SET_FAMILIES)
def test_samples_are_reparameterised(policy):
    actor, _ = nets(policy)
    x, mask = torch.randn(8, 4, F), torch.ones(8, 4, dtype=torch.bool)
    loss = actor(x, mask).rsample()[:, 0].sum()
    loss.backward()
    grads = [p.grad for p in actor.parameters()]
    assert all(g is not None for g in grads) and any(g.abs().sum() > 0 for g in grads)


def test_the_target_entropy_is_per_sample_and_always_feasible():
    k = torch.tensor([1, 2, 4, 8, 12, 4])
    t = set_target_entropy(k, 1.0)
    want = [-math.lgamma(v) - 1.0 * (v - 1) for v in k.tolist()]
    torch.testing.assert_close(t, torch.tensor(want, dtype=torch.float64))
    # the symmetric Dirichlet's maximum (concentration 1 = uniform) is -log Gamma(K): above it
    uniform = MaskedDirichlet(torch.ones(6, 12), torch.arange(12)[None] < k[:, None])
    assert (t <= uniform.entropy().double() + 1e-9).all()
    assert (t[k > 1] < uniform.entropy().double()[k > 1]).all()
    with pytest.raises(ValueError, match="K >= 1"):
        set_target_entropy(torch.tensor([0, 3]), 1.0)
    # gaussian-softmax's logit entropy is unbounded: measured from SAC's -K, as the MLP's
    torch.testing.assert_close(
        set_target_entropy(k, 0.5, "gaussian-softmax"), -k.double() - 0.5 * (k.double() - 1)
    )
    with pytest.raises(ValueError, match="unknown set policy family 'logistic-normal'"):
        set_target_entropy(k, 0.5, "logistic-normal")


@pytest.mark.parametrize(
    ("shape", "mask", "match"),
    [
        ((2, 0, F), torch.zeros(2, 0, dtype=torch.bool), "n_uavs = 0"),
        ((2, 3, F), torch.ones(2, 4, dtype=torch.bool), "mask must be a bool tensor of shape"),
        ((2, 3, F), torch.ones(2, 3), "mask must be a bool tensor"),
        ((2, 3, F), torch.tensor([[1, 0, 0], [0, 0, 0]]).bool(), "no UAV is up in row"),
        ((3, F), torch.ones(3, dtype=torch.bool), "features must be"),
    ],
)
def test_bad_input_is_named(shape, mask, match):
    actor, critic = nets()
    with pytest.raises(ValueError, match=match):
        actor(torch.randn(*shape), mask)
    if len(shape) == 3 and shape[1] > 0 and mask.ndim == 2:
        with pytest.raises(ValueError, match=match):
            critic(torch.randn(*shape), torch.rand(shape[:2]), mask)
