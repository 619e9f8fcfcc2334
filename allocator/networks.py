"""Actor and twin-Q critic networks (LeakyReLU MLPs, paper section 4.1).

Every hidden layer is followed by its own ``nn.LeakyReLU`` module; the layers are built as a list
(no named-module dict), so the bug of the public code, where a repeated module name silently
dropped the last hidden activation of 3-layer MLPs, cannot happen.

Initialisation follows ``nn.Linear``'s default scheme (weights and biases uniform in
``±1/sqrt(fan_in)``) but draws from an explicit ``torch.Generator``, so network weights are
reproducible without touching the global RNG.
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Sequence

import torch
from torch import Tensor, nn

from allocator.distributions import PolicyFamily, SimplexDistribution

# PyTorch's default LeakyReLU slope; named so that it is one decision, used everywhere.
LEAKY_RELU_SLOPE = 0.01


def mlp(
    in_dim: int,
    out_dim: int,
    hidden_sizes: Sequence[int],
    generator: torch.Generator | None = None,
) -> nn.Sequential:
    """``Linear -> LeakyReLU`` per hidden size, then a final ``Linear`` (no output activation).

    Args:
        in_dim: input features.
        out_dim: output features.
        hidden_sizes: widths of the hidden layers, e.g. ``(256, 256)`` or ``(256, 512, 256)``;
            empty gives a single linear layer.
        generator: source of the initial weights (``None``: the global RNG).
    """
    if in_dim < 1 or out_dim < 1 or any(h < 1 for h in hidden_sizes):
        raise ValueError(
            f"layer sizes must be positive: in_dim={in_dim}, out_dim={out_dim}, "
            f"hidden_sizes={list(hidden_sizes)}"
        )
    layers: list[nn.Module] = []
    widths = [in_dim, *hidden_sizes]
    for fan_in, fan_out in itertools.pairwise(widths):
        layers += [nn.Linear(fan_in, fan_out), nn.LeakyReLU(LEAKY_RELU_SLOPE)]
    layers.append(nn.Linear(widths[-1], out_dim))
    net = nn.Sequential(*layers)
    init_linear_(net, generator)
    return net


def mlp_parameters(in_dim: int, out_dim: int, hidden_sizes: Sequence[int]) -> int:
    """Weights and biases of ``mlp(in_dim, out_dim, hidden_sizes)``, without building it."""
    widths = [in_dim, *hidden_sizes, out_dim]
    return sum((fan_in + 1) * fan_out for fan_in, fan_out in itertools.pairwise(widths))


def init_linear_(module: nn.Module, generator: torch.Generator | None) -> None:
    """Re-initialise every ``nn.Linear`` in ``module`` in place, uniform in ±1/sqrt(fan_in)."""
    with torch.no_grad():
        for layer in module.modules():
            if isinstance(layer, nn.Linear):
                bound = 1.0 / math.sqrt(layer.in_features)
                layer.weight.uniform_(-bound, bound, generator=generator)
                if layer.bias is not None:
                    layer.bias.uniform_(-bound, bound, generator=generator)


class Actor(nn.Module):
    """Observation ``(B, obs_dim)`` -> a batch of simplex distributions over ``K`` entries.

    The policy head is the family: the MLP outputs ``family.param_dim`` raw values per sample
    (Dirichlet: K logits; gaussian-softmax: K means + K log-stds; logistic-normal: 2(K-1)), and
    ``family`` turns them into a ``SimplexDistribution``.
    """

    def __init__(
        self,
        obs_dim: int,
        family: PolicyFamily,
        hidden_sizes: Sequence[int],
        generator: torch.Generator | None = None,
    ):
        super().__init__()
        self.family = family
        self.net = mlp(obs_dim, family.param_dim, hidden_sizes, generator)

    def forward(self, obs: Tensor) -> SimplexDistribution:
        return self.family(self.net(obs))


class TwinQ(nn.Module):
    """Two independent Q networks ``Q_i(obs, action)``; inputs concatenated, output ``(B,)``."""

    def __init__(
        self,
        obs_dim: int,
        act_dim: int,
        hidden_sizes: Sequence[int],
        generator: torch.Generator | None = None,
    ):
        super().__init__()
        self.q1 = mlp(obs_dim + act_dim, 1, hidden_sizes, generator)
        self.q2 = mlp(obs_dim + act_dim, 1, hidden_sizes, generator)

    def forward(self, obs: Tensor, action: Tensor) -> tuple[Tensor, Tensor]:
        x = torch.cat([obs, action], dim=-1)
        return self.q1(x).squeeze(-1), self.q2(x).squeeze(-1)
