"""The permutation-equivariant allocator's parts (allocator.set_policy)."""

from __future__ import annotations

import math

import pytest
import torch

from allocator.set_policy import MaskedDirichlet, SetActor, SetCritic, set_target_entropy

F = 6


def nets() -> tuple[SetActor, SetCritic]:
    g = torch.Generator().manual_seed(0)
    return SetActor(F, (32, 32), g), SetCritic(F, (32, 32), g)


def test_permuting_the_uavs_permutes_the_policy_and_leaves_q_alone():
    actor, critic = nets()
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


@pytest.mark.parametrize("n", [1, 2, 5, 32])
def test_one_network_for_any_fleet_size(n):
    actor, critic = nets()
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


def test_samples_are_reparameterised():
    actor, _ = nets()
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
