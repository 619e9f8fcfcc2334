"""Maths of the simplex policy distributions (issue 4)."""

from __future__ import annotations

import math

import pytest
import torch

from allocator.distributions import (
    POLICIES,
    DirichletPolicy,
    clamp_to_simplex,
    make_policy_family,
)

torch.set_num_threads(1)

KS = (2, 4, 8)
N_MC = 20_000  # Monte-Carlo samples: standard error of -mean log_prob ~ 0.01 nats at these sizes


def _family_params(name: str, k: int, batch: int = 3, seed: int = 0):
    family = make_policy_family(name, k)
    gen = torch.Generator().manual_seed(seed)
    params = torch.randn(batch, family.param_dim, generator=gen, dtype=torch.float64)
    return family, params


@pytest.mark.parametrize("name", sorted(POLICIES))
@pytest.mark.parametrize("k", KS)
def test_samples_and_deterministic_action_lie_on_the_simplex(name, k):
    family, params = _family_params(name, k)
    dist = family(params)
    gen = torch.Generator().manual_seed(1)
    actions, logp = dist.rsample_with_log_prob(gen)
    for a in (actions, dist.rsample(gen), dist.deterministic):
        assert a.shape == (3, k)
        assert torch.all(a >= 0)
        torch.testing.assert_close(a.sum(-1), torch.ones(3, dtype=a.dtype))
    assert logp.shape == (3,)
    assert torch.all(torch.isfinite(logp))


@pytest.mark.parametrize("name", sorted(POLICIES))
def test_rsample_is_differentiable_and_seeded(name):
    family, params = _family_params(name, 4)
    params.requires_grad_(True)
    a1 = family(params).rsample(torch.Generator().manual_seed(5))
    a2 = family(params).rsample(torch.Generator().manual_seed(5))
    torch.testing.assert_close(a1, a2, rtol=0, atol=0)
    (a1[:, 0] * torch.arange(3.0, dtype=a1.dtype)).sum().backward()
    assert params.grad is not None and params.grad.abs().sum() > 0


@pytest.mark.parametrize("name", sorted(POLICIES))
def test_log_prob_of_sample_matches_log_prob_of_action(name):
    """The hot-path log-prob (from the noise) equals log_prob evaluated on the action.

    For gaussian-softmax they agree only up to the fibre shift, so that family is checked against
    the Gaussian density of the logits it was sampled from instead (same numbers by construction).
    """
    family, params = _family_params(name, 4)
    dist = family(params)
    actions, logp = dist.rsample_with_log_prob(torch.Generator().manual_seed(2))
    if name == "gaussian-softmax":
        # log_prob(action) is the max over the fibre, hence >= the sampled logits' density.
        assert torch.all(dist.log_prob(actions) >= logp - 1e-9)
    else:
        torch.testing.assert_close(dist.log_prob(actions), logp, rtol=1e-6, atol=1e-6)


@pytest.mark.parametrize("k", KS)
def test_dirichlet_log_prob_and_entropy_equal_torch(k):
    family, params = _family_params("dirichlet", k)
    dist = family(params)
    assert isinstance(dist, DirichletPolicy)
    ref = torch.distributions.Dirichlet(torch.nn.functional.softplus(params) + 1.0)
    x = ref.sample((5,))
    torch.testing.assert_close(dist.log_prob(x), ref.log_prob(x))
    torch.testing.assert_close(dist.entropy(), ref.entropy())
    torch.testing.assert_close(dist.deterministic, ref.mean)


@pytest.mark.parametrize("k", KS)
def test_flat_dirichlet_entropy_is_minus_lgamma_k(k):
    """softplus(x) + 1 -> 1 as x -> -inf: the flat Dirichlet, entropy -lgamma(K) (paper eq. 6)."""
    dist = DirichletPolicy(torch.full((1, k), -40.0, dtype=torch.float64))
    assert dist.entropy().item() == pytest.approx(-math.lgamma(k), abs=1e-9)
    assert make_policy_family("dirichlet", k).max_entropy == pytest.approx(-math.lgamma(k))


@pytest.mark.parametrize("name", ["dirichlet", "gaussian-softmax"])
@pytest.mark.parametrize("k", (2, 4))
def test_analytic_entropy_matches_monte_carlo(name, k):
    family, params = _family_params(name, k, batch=2)
    dist = family(params)
    mc = dist.entropy_mc(N_MC, torch.Generator().manual_seed(3))
    torch.testing.assert_close(mc, dist.entropy(), rtol=0, atol=0.05)


def test_logistic_normal_has_no_analytic_entropy_but_a_consistent_mc_one():
    family, params = _family_params("logistic-normal", 4, batch=2)
    dist = family(params)
    assert dist.entropy() is None
    a = dist.entropy_mc(N_MC, torch.Generator().manual_seed(4))
    b = dist.entropy_mc(N_MC, torch.Generator().manual_seed(5))
    torch.testing.assert_close(a, b, rtol=0, atol=0.05)
    # No density on the simplex has more entropy than the flat one.
    assert torch.all(a <= -math.lgamma(4) + 0.05)


def _simplex_grid_integral(log_density, n: int = 800) -> float:
    """Midpoint rule over the 2-simplex {(a1, a2): a1, a2 > 0, a1 + a2 < 1} on an n x n grid."""
    h = 1.0 / n
    centers = (torch.arange(n, dtype=torch.float64) + 0.5) * h
    a1, a2 = torch.meshgrid(centers, centers, indexing="ij")
    inside = a1 + a2 < 1.0 - h  # cells entirely inside (the boundary cells hold ~no mass)
    pts = torch.stack([a1[inside], a2[inside], 1.0 - a1[inside] - a2[inside]], -1)
    return float(log_density(pts).exp().sum() * h * h)


def test_logistic_normal_density_integrates_to_one_for_k3():
    family = make_policy_family("logistic-normal", 3)
    # Moderate spread so that almost no mass sits in the excluded boundary cells.
    params = torch.tensor([[0.3, -0.2, math.log(0.6), math.log(0.5)]], dtype=torch.float64)
    dist = family(params)
    total = _simplex_grid_integral(lambda a: dist.log_prob(a.unsqueeze(1)).squeeze(1))
    assert total == pytest.approx(1.0, abs=0.01)


def test_dirichlet_density_integrates_to_one_for_k3_as_a_control():
    dist = make_policy_family("dirichlet", 3)(torch.tensor([[0.5, 1.0, 2.0]], dtype=torch.float64))
    total = _simplex_grid_integral(lambda a: dist.log_prob(a.unsqueeze(1)).squeeze(1))
    assert total == pytest.approx(1.0, abs=0.01)


def test_gaussian_softmax_log_prob_does_not_depend_on_the_mean():
    """The documented defect: under reparameterisation the log-prob ignores the mean."""
    family = make_policy_family("gaussian-softmax", 4)
    base = torch.tensor([[0.0, 0.0, 0.0, 0.0, -1.0, -1.0, -1.0, -1.0]])
    shifted = base.clone()
    shifted[0, :4] = torch.tensor([3.0, -2.0, 1.0, 0.5])
    _, lp1 = family(base).rsample_with_log_prob(torch.Generator().manual_seed(0))
    _, lp2 = family(shifted).rsample_with_log_prob(torch.Generator().manual_seed(0))
    torch.testing.assert_close(lp1, lp2)


def test_clamp_to_simplex_moves_boundary_points_inside():
    a = torch.tensor([[1.0, 0.0, 0.0], [0.5, 0.5, 0.0]])
    c = clamp_to_simplex(a)
    assert torch.all(c > 0)
    torch.testing.assert_close(c.sum(-1), torch.ones(2))
    lp = make_policy_family("dirichlet", 3)(torch.zeros(2, 3)).log_prob(a)
    assert torch.all(torch.isfinite(lp))


def test_unknown_policy_names_the_bad_name_and_the_valid_ones():
    with pytest.raises(ValueError, match=r"'gauss'.*dirichlet.*gaussian-softmax.*logistic-normal"):
        make_policy_family("gauss", 4)
    with pytest.raises(ValueError, match="K >= 2"):
        make_policy_family("dirichlet", 1)


@pytest.mark.parametrize("name,param_dim", [("dirichlet", 5), ("gaussian-softmax", 10),
                                            ("logistic-normal", 8)])  # fmt: skip
def test_param_dims(name, param_dim):
    assert make_policy_family(name, 5).param_dim == param_dim
