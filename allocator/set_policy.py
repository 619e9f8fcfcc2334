"""Building blocks of a permutation-equivariant allocator over the UAVs that are up (issue 17).

One network for every fleet size and availability: a shared per-UAV encoder of each UAV's own
features, a context pooled over the UAVs that are up (Deep Sets: the masked mean), and a shared
head that turns (UAV encoding, context) into that UAV's Dirichlet concentration; the policy is a
Dirichlet over the up UAVs only (EIIE, Jiang et al. 2017, use the same shared-evaluator pattern
for portfolio weights). Permuting the UAVs permutes the concentrations, and the network is
defined for any ``N >= 1``. :class:`SetCritic` is the twin Q over the set of (UAV features, its
share) pairs, invariant to the order. :func:`set_target_entropy` is the target entropy per
sample, ``-log Gamma(K) - gap (K - 1)`` with ``K`` the sample's number of UAVs up (the
Dirichlet's maximum entropy minus the gap per free dimension), so a batch that mixes fleet sizes
or availabilities has a feasible target in every row.

``allocator.set_sac.SetSACAgent`` trains them (``allocator/train.py --arch set``).
"""

from __future__ import annotations

from collections.abc import Sequence

import torch
from torch import Tensor, nn
from torch.nn import functional as F

from allocator.distributions import (
    DIRICHLET_CONCENTRATION_OFFSET,
    HALF_LOG_2PI,
    LOG_STD_MAX,
    LOG_STD_MIN,
)
from allocator.networks import mlp

MIN_CONCENTRATION = DIRICHLET_CONCENTRATION_OFFSET
"""Concentrations are ``softplus(head) + MIN_CONCENTRATION``, as the MLP's Dirichlet: at least 1,
so the density is bounded and its samples never pile into a corner of the simplex."""


def check_mask(features: Tensor, mask: Tensor) -> None:
    """Shapes ``(B, N, F)`` and ``(B, N)``, ``N >= 1``, at least one UAV up per row; else a
    ``ValueError`` that says which."""
    if features.ndim != 3:
        raise ValueError(f"features must be (batch, n_uavs, features), got {tuple(features.shape)}")
    b, n, _ = features.shape
    if n < 1:
        raise ValueError("a fleet needs at least one UAV (n_uavs = 0)")
    if tuple(mask.shape) != (b, n) or mask.dtype != torch.bool:
        raise ValueError(
            f"mask must be a bool tensor of shape {(b, n)} (batch, n_uavs), got "
            f"{mask.dtype} {tuple(mask.shape)}"
        )
    empty = (~mask.any(dim=1)).nonzero().flatten()
    if empty.numel():
        raise ValueError(
            f"no UAV is up in row(s) {empty.tolist()[:5]} of the batch: there is nothing to "
            "allocate (skip the decision, as the env does: nothing flies)"
        )


def masked_mean(x: Tensor, mask: Tensor) -> Tensor:
    """(B, H) mean of ``x`` (B, N, H) over the UAVs with ``mask`` (B, N)."""
    w = mask.to(x.dtype).unsqueeze(-1)
    return (x * w).sum(dim=1) / w.sum(dim=1).clamp_min(1.0)


def masked_max(x: Tensor, mask: Tensor) -> Tensor:
    """(B, H) maximum of ``x`` (B, N, H) over the UAVs with ``mask`` (B, N)."""
    return torch.where(mask.unsqueeze(-1), x, torch.finfo(x.dtype).min).amax(dim=1)


def set_target_entropy(k: Tensor, gap: float | Tensor, policy: str = "dirichlet") -> Tensor:
    """Target entropy per sample: ``-log Gamma(K) - gap (K - 1)`` for ``K`` UAVs up (>= 1);
    gaussian-softmax: ``-K - gap (K - 1)`` (:func:`reference_entropy`)."""
    k = k.to(torch.float64) if not torch.is_floating_point(k) else k
    if (k < 1).any():
        raise ValueError("every sample needs K >= 1 UAVs up")
    return reference_entropy(policy, k) - gap * (k - 1)


class MaskedDirichlet:
    """A Dirichlet over the UAVs with ``mask`` of each row (the others get share 0)."""

    def __init__(self, concentration: Tensor, mask: Tensor) -> None:
        self.concentration = concentration  # (B, N); entries of down UAVs are ignored
        self.mask = mask
        self._alpha = torch.where(mask, concentration, torch.ones_like(concentration))

    @property
    def k(self) -> Tensor:
        """(B,) UAVs up per row."""
        return self.mask.sum(dim=1)

    def rsample(self) -> Tensor:
        """(B, N) reparameterised sample (Gamma draws normalised over the up UAVs; torch's
        global generator, as torch.distributions samples)."""
        g = torch.distributions.Gamma(self._alpha, torch.ones_like(self._alpha)).rsample()
        g = torch.where(self.mask, g.clamp_min(torch.finfo(g.dtype).tiny), torch.zeros_like(g))
        return g / g.sum(dim=1, keepdim=True)

    @property
    def mean(self) -> Tensor:
        a = torch.where(self.mask, self._alpha, torch.zeros_like(self._alpha))
        return a / a.sum(dim=1, keepdim=True)

    def rsample_with_log_prob(self) -> tuple[Tensor, Tensor]:
        x = self.rsample()
        return x, self.log_prob(x)

    def log_prob(self, x: Tensor) -> Tensor:
        """(B,) log density of shares ``x`` (B, N) on the up UAVs' simplex."""
        a, m = self._alpha, self.mask
        a0 = torch.where(m, a, torch.zeros_like(a)).sum(dim=1)
        log_x = torch.where(m, x.clamp_min(torch.finfo(x.dtype).tiny).log(), torch.zeros_like(x))
        terms = torch.where(m, (a - 1) * log_x - torch.lgamma(a), torch.zeros_like(a))
        return torch.lgamma(a0) + terms.sum(dim=1)

    def entropy(self) -> Tensor:
        """(B,) differential entropy over each row's up UAVs."""
        a, m = self._alpha, self.mask
        k = m.sum(dim=1).to(a.dtype)
        a0 = torch.where(m, a, torch.zeros_like(a)).sum(dim=1)
        log_b = torch.where(m, torch.lgamma(a), torch.zeros_like(a)).sum(dim=1) - torch.lgamma(a0)
        inner = torch.where(m, (a - 1) * torch.digamma(a), torch.zeros_like(a)).sum(dim=1)
        return log_b + (a0 - k) * torch.digamma(a0) - inner


class MaskedGaussianSoftmax:
    """Gaussian logits per UAV, softmax over the UAVs with ``mask`` (the others get share 0).

    As the MLP's gaussian-softmax (:class:`allocator.distributions.GaussianSoftmaxPolicy`),
    ``log_prob`` and ``entropy`` are of the up UAVs' logits, not a density of the shares (softmax
    ignores a common shift); a shared per-UAV mean and log-std keep it equivariant. The additive
    logistic-normal has no set counterpart: it pins one UAV's logit at 0, a reference UAV that
    breaks the permutation symmetry."""

    def __init__(self, mean: Tensor, raw_log_std: Tensor, mask: Tensor) -> None:
        self.mask = mask
        self.loc = mean
        half_range = 0.5 * (LOG_STD_MAX - LOG_STD_MIN)  # the MLP family's smooth bounds
        self.log_std = LOG_STD_MIN + half_range * (torch.tanh(raw_log_std) + 1.0)

    @property
    def k(self) -> Tensor:
        return self.mask.sum(dim=1)

    def _shares(self, logits: Tensor) -> Tensor:
        return torch.softmax(logits.masked_fill(~self.mask, -torch.inf), dim=1)

    def rsample_with_log_prob(self) -> tuple[Tensor, Tensor]:
        """(B, N) shares and (B,) log-density of their logits (torch's global generator)."""
        noise = torch.randn_like(self.loc)
        per_uav = -(0.5 * noise.square() + self.log_std + HALF_LOG_2PI)
        log_prob = torch.where(self.mask, per_uav, torch.zeros_like(per_uav)).sum(dim=1)
        return self._shares(self.loc + self.log_std.exp() * noise), log_prob

    def rsample(self) -> Tensor:
        return self.rsample_with_log_prob()[0]

    @property
    def mean(self) -> Tensor:
        """The deterministic action: softmax of the mean logits (not the shares' mean)."""
        return self._shares(self.loc)

    def entropy(self) -> Tensor:
        per_uav = 0.5 + HALF_LOG_2PI + self.log_std
        return torch.where(self.mask, per_uav, torch.zeros_like(per_uav)).sum(dim=1)


class MaskedBernoulli:
    """Maintenance requests: an independent Bernoulli per UAV up, of ``logits`` (B, N); a UAV
    that is down, or a row of padding, requests nothing."""

    def __init__(self, logits: Tensor, mask: Tensor) -> None:
        self.logits = logits
        self.mask = mask

    @property
    def probs(self) -> Tensor:
        return torch.where(self.mask, torch.sigmoid(self.logits), torch.zeros_like(self.logits))

    @property
    def mode(self) -> Tensor:
        """(B, N) the deterministic requests: probability above 1/2."""
        return ((self.logits > 0) & self.mask).to(self.logits.dtype)

    def sample(self, uniform: Tensor) -> Tensor:
        """(B, N) 0/1 requests from ``uniform`` noise in [0, 1) of the same shape (the
        caller's generator)."""
        asks = (uniform < torch.sigmoid(self.logits)) & self.mask
        return asks.to(self.logits.dtype)

    def log_prob(self, requests: Tensor) -> Tensor:
        """(B,) log-probability of 0/1 ``requests`` over each row's up UAVs."""
        x, lg = requests, self.logits
        per_uav = -(x * F.softplus(-lg) + (1.0 - x) * F.softplus(lg))
        return torch.where(self.mask, per_uav, torch.zeros_like(per_uav)).sum(dim=1)

    def entropy(self) -> Tensor:
        """(B,) entropy of the requests over each row's up UAVs (nats)."""
        p, lg = torch.sigmoid(self.logits), self.logits
        per_uav = p * F.softplus(-lg) + (1.0 - p) * F.softplus(lg)
        return torch.where(self.mask, per_uav, torch.zeros_like(per_uav)).sum(dim=1)


INITIAL_REQUEST_LOGIT = -4.0
"""The request head's starting bias: a request probability of 1.8 % per UAV and mission, so the
first policies send a UAV of 4 to the hangar about every 14 missions (``wear_aware+life10``
sends one every 15 on ``maintenance``), not half of the fleet every mission."""


SET_FAMILIES = ("dirichlet", "gaussian-softmax")
"""Policy families with a set form (outputs per UAV: 1 concentration; mean and log-std)."""
SetDistribution = MaskedDirichlet | MaskedGaussianSoftmax


def reference_entropy(policy: str, k: Tensor) -> Tensor:
    """Per sample, the entropy the target is measured from (as ``PolicyFamily``'s): the flat
    Dirichlet's ``-log Gamma(K)``; for gaussian-softmax, whose logit entropy is unbounded, SAC's
    heuristic ``-K``."""
    if policy not in SET_FAMILIES:
        raise ValueError(f"unknown set policy family {policy!r}; choose one of {SET_FAMILIES}")
    k = k.to(torch.float64) if not torch.is_floating_point(k) else k
    return -k if policy == "gaussian-softmax" else -torch.lgamma(k)


class SetActor(nn.Module):
    """Per-UAV features ``(B, N, F)`` and the up mask ``(B, N)`` -> a masked distribution of
    the family ``policy`` (:data:`SET_FAMILIES`); with ``requests``, also a maintenance request
    per UAV (:meth:`with_requests`: one more output of the same shared head)."""

    def __init__(
        self, feature_dim: int, hidden_sizes: Sequence[int] = (128, 128),
        generator: torch.Generator | None = None, policy: str = "dirichlet",
        requests: bool = False,
    ) -> None:  # fmt: skip
        super().__init__()
        if policy not in SET_FAMILIES:
            raise ValueError(
                f"the set actor has the policy families {SET_FAMILIES}, not {policy!r} "
                "(logistic-normal pins one UAV's logit at 0, which breaks the symmetry)"
            )
        self.policy = policy
        width = hidden_sizes[-1] if hidden_sizes else feature_dim
        self.encoder = mlp(feature_dim, width, hidden_sizes[:-1], generator)
        self.share_outputs = 1 if policy == "dirichlet" else 2
        self.requests = requests
        self.head = mlp(2 * width, self.share_outputs + requests, hidden_sizes[:-1], generator)
        if requests:
            last = self.head[-1]
            assert isinstance(last, nn.Linear)
            with torch.no_grad():
                last.bias[-1] = INITIAL_REQUEST_LOGIT

    def _raw(self, features: Tensor, mask: Tensor) -> Tensor:
        check_mask(features, mask)
        h = self.encoder(features)  # (B, N, H), shared by every UAV
        context = masked_mean(h, mask).unsqueeze(1).expand_as(h)  # the fleet, order-free
        return self.head(torch.cat([h, context], dim=-1))

    def forward(self, features: Tensor, mask: Tensor) -> SetDistribution:
        return self._shares(self._raw(features, mask), mask)

    def with_requests(
        self, features: Tensor, mask: Tensor
    ) -> tuple[SetDistribution, MaskedBernoulli]:
        """The shares' distribution and the maintenance requests' (an actor with ``requests``)."""
        if not self.requests:
            raise ValueError("this set actor has no maintenance head (built without requests)")
        raw = self._raw(features, mask)
        return self._shares(raw, mask), MaskedBernoulli(raw[..., -1], request_mask(features, mask))

    def _shares(self, raw: Tensor, mask: Tensor) -> SetDistribution:
        if self.policy == "gaussian-softmax":
            return MaskedGaussianSoftmax(raw[..., 0], raw[..., 1], mask)
        return MaskedDirichlet(nn.functional.softplus(raw[..., 0]) + MIN_CONCENTRATION, mask)


class SetCritic(nn.Module):
    """Twin Q over the set of (UAV features, its share) of the up UAVs: order-invariant.

    Each UAV's (features, share x K) is encoded by a shared network and pooled over the up
    UAVs by mean and by max: the mean carries the fleet's average, the max its weakest UAV (a
    mission fails when any one component does), which a mean alone resolves poorly. The share
    enters times K so that it is about 1 at any fleet size. The head also sees log K: a fleet's
    value grows with its size (twice the UAVs fly about twice the missions), which neither
    pooled statistic carries; without it one critic cannot tell a 4-UAV fleet's value from a
    12-UAV one's (measured: the mixed-size policy then degrades after some 4000 steps).
    With ``requests``, each UAV's maintenance request (0/1) is one more entry of its pair."""

    def __init__(
        self, feature_dim: int, hidden_sizes: Sequence[int] = (128, 128),
        generator: torch.Generator | None = None, requests: bool = False,
    ) -> None:  # fmt: skip
        super().__init__()
        self.requests = requests
        inputs = feature_dim + 1 + requests
        width = hidden_sizes[-1] if hidden_sizes else inputs
        self.encoders = nn.ModuleList(
            mlp(inputs, width, hidden_sizes[:-1], generator) for _ in range(2)
        )
        self.heads = nn.ModuleList(
            mlp(2 * width + 1, 1, hidden_sizes[:-1], generator) for _ in range(2)
        )

    def forward(
        self, features: Tensor, shares: Tensor, mask: Tensor, requests: Tensor | None = None
    ) -> tuple[Tensor, Tensor]:
        check_mask(features, mask)
        if (requests is not None) != self.requests:
            raise ValueError(
                "this critic scores (shares, requests) pairs: pass requests"
                if self.requests
                else "this critic has no maintenance requests: pass shares only"
            )
        k = mask.sum(dim=1, keepdim=True).to(shares.dtype)
        pair = [(shares * k).unsqueeze(-1)] + (
            [requests.unsqueeze(-1)] if requests is not None else []
        )
        x = torch.cat([features, *pair], dim=-1)
        size = k.log()
        q = []
        for enc, head in zip(self.encoders, self.heads, strict=True):
            h = enc(x)
            pooled = torch.cat([masked_mean(h, mask), masked_max(h, mask), size], dim=-1)
            q.append(head(pooled).squeeze(-1))
        return q[0], q[1]


def free_slots(features: Tensor) -> Tensor:
    """(B,) the hangar's free slots of each fleet: the last feature of a ``uav_fleet_v1`` row
    (``allocator.features.maintenance_rows``; 0 where the scenario has no preventive
    maintenance), the same in every row of a fleet and 0 in padding."""
    return features[..., -1].amax(dim=1)


def request_mask(features: Tensor, mask: Tensor) -> Tensor:
    """(B, N) the UAVs a request could send to the hangar: up, with a slot free. The others'
    requests would be refused; they neither train the head nor count in its entropy."""
    return mask & (free_slots(features) > 0)[:, None]


def accepted(requests: Tensor, features: Tensor) -> Tensor:
    """(B, N) the 0/1 ``requests`` the simulator accepts: in index order up to the free slots
    (``allocator.maintained.accepted_requests``), what the critic is trained on."""
    return requests * (requests.cumsum(dim=1) <= free_slots(features)[:, None])


def request_advantages(
    critic: SetCritic, features: Tensor, shares: Tensor, mask: Tensor, requests: Tensor,
    uav: Tensor,
) -> Tensor:  # fmt: skip
    """(B,) for UAV ``uav[b]`` (up) of each row, the twin-minimum Q with its request on minus
    with it off, the other UAVs' requests as given and both accepted as the simulator would
    (:func:`accepted`): the critic's advantage of sending that UAV to the hangar now. Exact,
    two critic rows per row: a gradient of Q along a 0/1 input would read the critic between
    the points it was trained on."""
    rows = torch.arange(features.shape[0], device=features.device)
    on, off = requests.clone(), requests.clone()
    on[rows, uav], off[rows, uav] = 1.0, 0.0
    on, off = accepted(on, features), accepted(off, features)
    twice = [torch.cat([x, x]) for x in (features, shares, mask)]
    q = torch.minimum(*critic(*twice, torch.cat([on, off])))
    return q[: len(rows)] - q[len(rows) :]
