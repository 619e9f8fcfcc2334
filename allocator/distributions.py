"""Policy distributions on the probability simplex.

One interface, three families (issue 4). Every distribution is batched: parameters have shape
``(*batch, P)``, actions have shape ``(*batch, K)`` with ``K >= 2`` entries that are non-negative
and sum to 1.

================== ============================ ===================== ===========================
name               parameters (raw net output)  ``log_prob`` measure  ``entropy()``
================== ============================ ===================== ===========================
``dirichlet``      K logits -> softplus + 1     Lebesgue on first K-1 analytic (torch's formula)
``gaussian-softmax`` K means + K log-stds       Gaussian on logits    analytic, of the *logits*
``logistic-normal`` K-1 means + K-1 log-stds    Lebesgue on first K-1 ``None`` (use
                                                                      ``entropy_mc``)
================== ============================ ===================== ===========================

* ``dirichlet`` is the paper's policy: concentration = softplus(logits) + 1 (paper section 4.1;
  concentrations >= 1 keep the density bounded and avoid PyTorch issue 76030, where tiny
  concentrations return degenerate samples). The deterministic action is the Dirichlet mean.
* ``gaussian-softmax`` is the baseline of the literature: logits x ~ N(mu, sigma), action
  softmax(x), log-probability = the Gaussian log-density of x. **This is not a density of the
  action**: softmax is invariant to x + c·1, so every action has a whole line of logits, and under
  the reparameterisation x = mu + sigma·eps the log-probability does not depend on mu at all
  (docs/allocator.md, implementation details). No tanh correction is applied (the authors' public
  code applies one, which is not a density either).
* ``logistic-normal``: u ~ N(mu, sigma) in R^(K-1), action softmax([u, 0]). This is a bijection
  between R^(K-1) and the open simplex, with the exact density
  ``log p(a) = log N(u) - sum_i log a_i`` w.r.t. Lebesgue measure on the first K-1 coordinates,
  i.e. the same measure as the Dirichlet's, so their entropies are directly comparable.

All sampling takes an explicit ``torch.Generator`` (no global RNG): the Dirichlet path uses
torch's own sampler and pathwise gradient (``torch._sample_dirichlet`` / ``_dirichlet_grad``,
exactly what ``torch.distributions.Dirichlet.rsample`` does, but with a generator argument).
"""

from __future__ import annotations

import math
from abc import ABC, abstractmethod
from collections.abc import Callable

import torch
from torch import Tensor
from torch.autograd.function import once_differentiable
from torch.nn import functional as F

# A replayed or user-given action is moved at least this far inside the simplex before its
# log-density is evaluated: float32 actions can contain exact zeros, where log a = -inf.
SIMPLEX_EPS = 1e-6
# Log-std bounds of the Gaussian families, squashed smoothly with tanh as in CleanRL's SAC
# (std in [0.0067, 7.4]; raw output 0 gives std 0.22). A hard clamp would have zero gradient
# outside the bounds: a log-std pushed past the maximum early (by the entropy bonus under Adam's
# sign-like steps) would stay there forever, with the softmax saturated.
LOG_STD_MIN = -5.0
LOG_STD_MAX = 2.0
# Concentration offset of the Dirichlet head (paper section 4.1): softplus(logits) + 1.
DIRICHLET_CONCENTRATION_OFFSET = 1.0
HALF_LOG_2PI = 0.5 * math.log(2.0 * math.pi)


def clamp_to_simplex(action: Tensor, eps: float = SIMPLEX_EPS) -> Tensor:
    """Return ``action`` (shape ``(..., K)``) moved strictly inside the simplex.

    Entries are clamped to ``[eps, 1]`` and renormalised, so every entry is > 0 and the sum is 1
    up to rounding. Used on replayed actions before evaluating a log-density.
    """
    clamped = action.clamp(min=eps, max=1.0)
    return clamped / clamped.sum(-1, keepdim=True)


class _DirichletRsample(torch.autograd.Function):
    """Pathwise-differentiable Dirichlet sample with an explicit generator.

    Same maths as ``torch.distributions.dirichlet._Dirichlet`` (implicit reparameterisation,
    Jankowiak & Obermeyer 2018), which does not accept a generator.
    """

    @staticmethod
    def forward(ctx, concentration: Tensor, generator: torch.Generator | None) -> Tensor:
        sample = torch._sample_dirichlet(concentration, generator=generator)
        ctx.save_for_backward(sample, concentration)
        return sample

    @staticmethod
    @once_differentiable
    def backward(ctx, grad_output: Tensor) -> tuple[Tensor, None]:
        sample, concentration = ctx.saved_tensors
        total = concentration.sum(-1, True).expand_as(concentration)
        grad = torch._dirichlet_grad(sample, concentration, total)
        return grad * (grad_output - (sample * grad_output).sum(-1, True)), None


class SimplexDistribution(ABC):
    """A batch of distributions over the K-simplex (the interface every policy implements)."""

    #: number of simplex entries K
    k: int

    @abstractmethod
    def rsample(self, generator: torch.Generator | None = None) -> Tensor:
        """A reparameterised sample, shape ``(*batch, K)``, on the simplex."""

    @abstractmethod
    def log_prob(self, action: Tensor) -> Tensor:
        """Log-density of ``action`` (shape ``(*batch, K)``), shape ``(*batch,)``.

        The action is first moved strictly inside the simplex (``clamp_to_simplex``).
        """

    def rsample_with_log_prob(
        self, generator: torch.Generator | None = None
    ) -> tuple[Tensor, Tensor]:
        """``(action, log_prob(action))`` computed together; the SAC hot path.

        Subclasses compute the log-probability from the sampling noise, which is both faster and
        more accurate than evaluating ``log_prob`` on the (rounded) action.
        """
        action = self.rsample(generator)
        return action, self.log_prob(action)

    @abstractmethod
    def entropy(self) -> Tensor | None:
        """Analytic entropy, shape ``(*batch,)``, or ``None`` when no closed form exists."""

    def entropy_mc(self, n_samples: int, generator: torch.Generator | None = None) -> Tensor:
        """Monte-Carlo entropy estimate ``-mean log_prob`` over ``n_samples`` draws, ``(*batch,)``.

        Uses the same measure as ``log_prob`` (for ``gaussian-softmax``: the logits).
        """
        total = None
        for _ in range(n_samples):
            _, logp = self.rsample_with_log_prob(generator)
            total = -logp if total is None else total - logp
        assert total is not None, "n_samples must be >= 1"
        return total / n_samples

    @property
    @abstractmethod
    def deterministic(self) -> Tensor:
        """The deterministic (evaluation) action, shape ``(*batch, K)``, on the simplex."""


class DirichletPolicy(SimplexDistribution):
    """Dirichlet with concentration ``softplus(params) + 1`` (the paper's policy).

    ``deterministic`` is the mean ``c / sum(c)``. Validation is off (``validate_args=False``
    semantics): construction and ``log_prob`` do no argument checks, which halves their cost.
    """

    def __init__(self, params: Tensor):
        self.concentration = F.softplus(params) + DIRICHLET_CONCENTRATION_OFFSET
        self.k = params.shape[-1]

    def rsample(self, generator: torch.Generator | None = None) -> Tensor:
        return _DirichletRsample.apply(self.concentration, generator)

    def _log_prob_inside(self, action: Tensor) -> Tensor:
        c = self.concentration
        log_norm = torch.lgamma(c.sum(-1)) - torch.lgamma(c).sum(-1)
        # xlogy gives 0 for (c - 1) == 0 at a == 0, as torch's Dirichlet does.
        return torch.xlogy(c - 1.0, action).sum(-1) + log_norm

    def log_prob(self, action: Tensor) -> Tensor:
        return self._log_prob_inside(clamp_to_simplex(action))

    def rsample_with_log_prob(
        self, generator: torch.Generator | None = None
    ) -> tuple[Tensor, Tensor]:
        # A fresh sample is used as-is: clamping would cut its gradient at the boundary.
        action = self.rsample(generator)
        return action, self._log_prob_inside(action)

    def entropy(self) -> Tensor:
        return self.entropy_of(self.concentration)

    @staticmethod
    def entropy_of(c: Tensor) -> Tensor:
        """Entropy of Dirichlet(c), c of shape ``(*batch, K)``."""
        c0, k = c.sum(-1), c.shape[-1]
        log_beta = torch.lgamma(c).sum(-1) - torch.lgamma(c0)
        return log_beta + (c0 - k) * torch.digamma(c0) - ((c - 1.0) * torch.digamma(c)).sum(-1)

    @property
    def deterministic(self) -> Tensor:
        return self.concentration / self.concentration.sum(-1, keepdim=True)


class _DiagonalGaussian:
    """Mean and std of a diagonal Gaussian from raw params ``(*batch, 2D)`` = [mean, log_std]."""

    def __init__(self, params: Tensor):
        self.mean, raw_log_std = params.chunk(2, dim=-1)
        half_range = 0.5 * (LOG_STD_MAX - LOG_STD_MIN)
        self.log_std = LOG_STD_MIN + half_range * (torch.tanh(raw_log_std) + 1.0)
        self.std = self.log_std.exp()

    def rsample_with_log_prob(self, generator: torch.Generator | None) -> tuple[Tensor, Tensor]:
        noise = torch.randn(
            self.mean.shape, generator=generator, dtype=self.mean.dtype, device=self.mean.device
        )
        sample = self.mean + self.std * noise
        # log N(x) with x = mean + std * noise, written in terms of the noise (exact, cheaper).
        log_prob = -(0.5 * noise.square() + self.log_std + HALF_LOG_2PI).sum(-1)
        return sample, log_prob

    def log_prob(self, x: Tensor) -> Tensor:
        z = (x - self.mean) / self.std
        return -(0.5 * z.square() + self.log_std + HALF_LOG_2PI).sum(-1)

    def entropy(self) -> Tensor:
        return (0.5 + HALF_LOG_2PI + self.log_std).sum(-1)


class GaussianSoftmaxPolicy(SimplexDistribution):
    """Gaussian logits through a softmax; log-prob = Gaussian log-density of the logits.

    Not a density of the action (see the module docstring): ``log_prob`` and ``entropy`` refer to
    the K-dimensional logits. ``log_prob(action)`` of a given simplex point evaluates the logit
    density at the most likely logit vector on the action's fibre ``log a + c·1`` (c chosen to
    maximise the Gaussian density), the best one can do without the sampled logits.
    ``deterministic`` is ``softmax(mean)``.
    """

    def __init__(self, params: Tensor):
        self._gauss = _DiagonalGaussian(params)
        self.k = self._gauss.mean.shape[-1]

    def rsample_with_log_prob(
        self, generator: torch.Generator | None = None
    ) -> tuple[Tensor, Tensor]:
        logits, log_prob = self._gauss.rsample_with_log_prob(generator)
        return torch.softmax(logits, -1), log_prob

    def rsample(self, generator: torch.Generator | None = None) -> Tensor:
        return self.rsample_with_log_prob(generator)[0]

    def log_prob(self, action: Tensor) -> Tensor:
        log_a = clamp_to_simplex(action).log()
        precision = self._gauss.std.pow(-2)
        shift = ((self._gauss.mean - log_a) * precision).sum(-1, keepdim=True) / precision.sum(
            -1, keepdim=True
        )
        return self._gauss.log_prob(log_a + shift)

    def entropy(self) -> Tensor:
        """Entropy of the Gaussian logits (not of the action)."""
        return self._gauss.entropy()

    @property
    def deterministic(self) -> Tensor:
        return torch.softmax(self._gauss.mean, -1)


class LogisticNormalPolicy(SimplexDistribution):
    """Additive logistic-normal: u ~ N(mu, sigma) in R^(K-1), action = softmax([u, 0]).

    Exact simplex density ``log p(a) = log N(u) - sum_{i=1..K} log a_i`` with
    ``u_i = log a_i - log a_K`` (Aitchison 1986), w.r.t. Lebesgue measure on the first K-1
    coordinates. No closed-form entropy: ``entropy()`` returns ``None``; use ``entropy_mc``.
    ``deterministic`` is ``softmax([mu, 0])``, the image of the Gaussian mode (not the mean of
    the action, which has no closed form).
    """

    def __init__(self, params: Tensor):
        self._gauss = _DiagonalGaussian(params)
        self.k = self._gauss.mean.shape[-1] + 1

    @staticmethod
    def _pad(u: Tensor) -> Tensor:
        return F.pad(u, (0, 1))  # last logit fixed at 0

    def rsample_with_log_prob(
        self, generator: torch.Generator | None = None
    ) -> tuple[Tensor, Tensor]:
        u, log_prob_u = self._gauss.rsample_with_log_prob(generator)
        log_action = torch.log_softmax(self._pad(u), -1)  # stable log a_i, no log(0)
        return log_action.exp(), log_prob_u - log_action.sum(-1)

    def rsample(self, generator: torch.Generator | None = None) -> Tensor:
        return self.rsample_with_log_prob(generator)[0]

    def log_prob(self, action: Tensor) -> Tensor:
        log_a = clamp_to_simplex(action).log()
        u = log_a[..., :-1] - log_a[..., -1:]
        return self._gauss.log_prob(u) - log_a.sum(-1)

    def entropy(self) -> None:
        return None

    @property
    def deterministic(self) -> Tensor:
        return torch.softmax(self._pad(self._gauss.mean), -1)


class PolicyFamily:
    """A named distribution family for K-entry actions: the actor head's size and constructor.

    Attributes:
        name: registry name.
        k: number of simplex entries.
        param_dim: raw network outputs per sample.
        max_entropy: supremum of the entropy (nats, the family's ``log_prob`` measure), or
            ``None`` if unbounded. Dirichlet and logistic-normal: ``-lgamma(K)``, the log-volume
            of the simplex (maximum of any density on it, reached by the flat Dirichlet).
        reference_entropy: the entropy the SAC target is measured from (``target = reference -
            gap·(K-1)``). For the simplex densities it is ``max_entropy``; for gaussian-softmax,
            whose logit entropy is unbounded, it is SAC's usual heuristic ``-dim(logits) = -K``
            (Haarnoja et al. 2018b), so the same per-dimension gap applies on top.
    """

    def __init__(self, name: str, k: int):
        if k < 2:
            raise ValueError(f"a simplex policy needs K >= 2 entries, got K={k}")
        if name not in POLICIES:
            raise ValueError(f"unknown policy {name!r}; valid policies: {sorted(POLICIES)}")
        self.name = name
        self.k = k
        self._cls, param_dim_of_k = POLICIES[name]
        self.param_dim = param_dim_of_k(k)
        simplex_log_volume = -math.lgamma(k)
        self.max_entropy: float | None = None if name == "gaussian-softmax" else simplex_log_volume
        self.reference_entropy = float(-k) if name == "gaussian-softmax" else simplex_log_volume

    def symmetric_params(self, entropy: float) -> Tensor:
        """Raw params ``(param_dim,)`` of the symmetric member (deterministic action: uniform)
        whose entropy is ``entropy`` (Dirichlet: the equal concentration, solved by bisection;
        gaussian-softmax: zero means and the matching std; logistic-normal, whose simplex
        entropy has no closed form: zero raw parameters, i.e. zero means and the log-std at the
        middle of its range, not at ``entropy``)."""
        if self.name == "dirichlet":
            c = symmetric_dirichlet_concentration(self.k, entropy)
            return torch.full((self.k,), math.log(math.expm1(c - DIRICHLET_CONCENTRATION_OFFSET)))
        params = torch.zeros(self.param_dim)
        if self.name == "gaussian-softmax":  # H = K (log std + log(2 pi e) / 2)
            log_std = entropy / self.k - 0.5 * math.log(2 * math.pi * math.e)
            half_range = 0.5 * (LOG_STD_MAX - LOG_STD_MIN)
            u = min(max((log_std - LOG_STD_MIN) / half_range - 1.0, -0.999999), 0.999999)
            params[self.k :] = math.atanh(u)  # the inverse of _DiagonalGaussian's squashing
        return params

    def __call__(self, params: Tensor) -> SimplexDistribution:
        """Distribution from raw network output ``params`` of shape ``(*batch, param_dim)``."""
        return self._cls(params)  # type: ignore[call-arg]  # concrete subclasses take params

    def __repr__(self) -> str:
        return f"PolicyFamily({self.name!r}, k={self.k})"


def symmetric_dirichlet_concentration(k: int, entropy: float) -> float:
    """The concentration ``c > 1`` of the symmetric K-entry Dirichlet with this entropy.

    The entropy falls monotonically from ``-lgamma(K)`` (flat, c = 1) as c grows; bisection on
    log(c - 1) to float precision. Raises ``ValueError`` outside ``(-inf, -lgamma(K))``.
    """
    if not entropy < -math.lgamma(k):
        raise ValueError(
            f"entropy {entropy} is not below the flat Dirichlet's maximum {-math.lgamma(k)}"
        )

    def h(c: float) -> float:
        t = torch.tensor([c] * k, dtype=torch.float64)
        return float(DirichletPolicy.entropy_of(t))

    lo, hi = -30.0, 30.0  # log(c - 1)
    for _ in range(200):
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if h(1.0 + math.exp(mid)) > entropy else (lo, mid)
    return 1.0 + math.exp(0.5 * (lo + hi))


#: name -> (distribution class, raw parameter count as a function of K)
POLICIES: dict[str, tuple[type[SimplexDistribution], Callable[[int], int]]] = {
    "dirichlet": (DirichletPolicy, lambda k: k),
    "gaussian-softmax": (GaussianSoftmaxPolicy, lambda k: 2 * k),
    "logistic-normal": (LogisticNormalPolicy, lambda k: 2 * (k - 1)),
}


def make_policy_family(name: str, k: int) -> PolicyFamily:
    """The policy family ``name`` (one of ``POLICIES``) for K-entry actions.

    Raises:
        ValueError: naming the unknown policy and listing the valid ones, or for K < 2.
    """
    return PolicyFamily(name, k)
