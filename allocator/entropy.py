"""SAC target entropy: a per-dimension gap below a reference, optionally annealed (Xu et al. 2021).

The target is ``reference - gap · (K - 1)``, where ``reference`` is the family's
``reference_entropy`` (for the Dirichlet and logistic-normal: the maximum ``-lgamma(K)``, paper eq.
6; its Table 1's "-Gamma(4)" is -log Gamma(4)) and ``gap > 0`` nats per free simplex dimension. A
fixed gap maps to nearly the same symmetric Dirichlet concentration for every K (0.25 -> c ≈ 2.9,
0.5 -> 5.4, 1.0 -> 16; docs/allocator.md), which is why the gap, not the target, is the tuned
quantity.
SAC's usual ``-dim(A)`` would be above the Dirichlet maximum for K >= 8 (infeasible: alpha would
grow without bound).

Scheduling (``mode="anneal"``), after Xu et al. (2021), "Target Entropy Annealing for Discrete Soft
Actor-Critic": exponential moving mean and variance of the policy-entropy estimate across updates
(``lambda`` ≈ 0.999). Once ``|mean - target| < mean_tol`` and ``std < std_tol`` have held for
``patience`` consecutive updates, or ``timeout`` updates have passed since the last step, the gap
grows by ``gap_step`` (capped at ``gap_max``). Increasing the gap only ever moves the target *down*
and keeps it strictly below the maximum entropy, i.e. feasible. (Multiplying a negative target by
0.9, as done for discrete entropies, would move it *up*, past the maximum.)
The tolerances are per free dimension and multiplied by ``K - 1``, since the entropy of a K-entry
policy is roughly a sum over its K - 1 free dimensions. Defaults reproduce Xu et al.'s 0.01 and 0.05
at K = 4.

The entropy observed by the schedule is the batch mean of the analytic entropy where the family
has one (Dirichlet; gaussian-softmax's logits), else the batch estimate ``-mean log pi``
(logistic-normal): the estimate's sampling noise alone (~0.1 nats at batch 256, K = 4) would exceed
the std tolerance and leave only the timeout.

All state lives in 0-d tensors and ``update`` uses only tensor ops: no host synchronisation in the
SAC update path.
"""

from __future__ import annotations

from dataclasses import dataclass

import torch
from torch import Tensor

ENTROPY_MODES = ("fixed", "anneal")


@dataclass
class EntropyScheduleConfig:
    """Target entropy settings (the per-dimension gap and its annealing)."""

    mode: str = "anneal"
    """``"fixed"`` (the target never moves) or ``"anneal"`` (Xu et al. 2021 scheduling)."""
    initial_gap: float = 1.0
    """Target entropy = reference - gap * (K - 1): the starting gap in nats per free dimension
    (> 0; 1.0 ~ a symmetric Dirichlet of concentration 16 at K = 4; 0.25 ~ 2.9 gave noisier
    training)."""
    gap_step: float = 0.5
    """Gap increase per annealing step (nats per free dimension, > 0)."""
    gap_max: float = 3.0
    """The gap never exceeds this (symmetric Dirichlet concentration of a few hundred)."""
    ema_lambda: float = 0.999
    """EMA factor of the entropy mean and variance across updates, in (0, 1)."""
    mean_tol_per_dim: float = 0.01 / 3
    """|EMA mean - target| tolerance per free dimension (Xu et al.'s 0.01 at K = 4)."""
    std_tol_per_dim: float = 0.05 / 3
    """EMA std tolerance per free dimension (Xu et al.'s 0.05 at K = 4)."""
    patience: int = 1000
    """Consecutive updates the two conditions must hold before a step (Xu et al.: ~1000-2000)."""
    timeout: int = 20_000
    """A forced annealing step after this many updates without one."""

    def validate(self) -> None:
        """Raise ``ValueError`` naming the first invalid field."""
        if self.mode not in ENTROPY_MODES:
            raise ValueError(f"entropy mode must be one of {ENTROPY_MODES}, got {self.mode!r}")
        for name in ("initial_gap", "gap_step", "mean_tol_per_dim", "std_tol_per_dim"):
            if not getattr(self, name) > 0:
                raise ValueError(f"entropy {name} must be > 0, got {getattr(self, name)}")
        if self.gap_max < self.initial_gap:
            raise ValueError(
                f"entropy gap_max ({self.gap_max}) must be >= initial_gap ({self.initial_gap})"
            )
        if not 0.0 < self.ema_lambda < 1.0:
            raise ValueError(f"entropy ema_lambda must be in (0, 1), got {self.ema_lambda}")
        for name in ("patience", "timeout"):
            if getattr(self, name) < 1:
                raise ValueError(f"entropy {name} must be >= 1, got {getattr(self, name)}")


class TargetEntropySchedule:
    """The target entropy of a K-entry policy and its annealing state.

    Args:
        config: the settings.
        k: simplex entries K.
        reference_entropy: entropy the gap is measured from (``PolicyFamily.reference_entropy``).
        max_entropy: the family's maximum entropy or ``None`` (only used in the docs/checks).
    """

    def __init__(
        self,
        config: EntropyScheduleConfig,
        k: int,
        reference_entropy: float,
        max_entropy: float | None = None,
    ):
        config.validate()
        self.config = config
        self.free_dims = k - 1
        self.reference_entropy = reference_entropy
        self.max_entropy = max_entropy
        self.mean_tol = config.mean_tol_per_dim * self.free_dims
        self.std_tol = config.std_tol_per_dim * self.free_dims
        self.gap = torch.tensor(config.initial_gap)
        self.ema_mean = torch.tensor(0.0)
        self.ema_var = torch.tensor(0.0)
        self.n_seen = torch.tensor(0)  # updates observed
        self.n_ok = torch.tensor(0)  # consecutive updates meeting both conditions
        self.since_step = torch.tensor(0)  # updates since the last annealing step
        self.n_steps = torch.tensor(0)  # annealing steps taken

    @property
    def target(self) -> Tensor:
        """Current target entropy (0-d tensor, nats)."""
        return self.reference_entropy - self.gap * self.free_dims

    def update(self, entropy: Tensor) -> None:
        """Observe one update's entropy estimate (0-d tensor, detached) and maybe anneal."""
        if self.config.mode == "fixed":
            return
        lam = self.config.ema_lambda
        entropy = entropy.detach().to(self.ema_mean.dtype)
        first = self.n_seen == 0
        delta = entropy - self.ema_mean
        new_mean = torch.where(first, entropy, self.ema_mean + (1.0 - lam) * delta)
        # West's incremental EMA variance: var <- lam * (var + (1 - lam) * delta^2).
        new_var = torch.where(first, 0.0, lam * (self.ema_var + (1.0 - lam) * delta.square()))
        self.ema_mean, self.ema_var = new_mean, new_var
        self.n_seen = self.n_seen + 1

        ok = ((new_mean - self.target).abs() < self.mean_tol) & (new_var.sqrt() < self.std_tol)
        self.n_ok = torch.where(ok, self.n_ok + 1, 0)
        self.since_step = self.since_step + 1
        room = self.gap < self.config.gap_max
        step = room & (
            (self.n_ok >= self.config.patience) | (self.since_step >= self.config.timeout)
        )
        self.gap = torch.where(
            step, (self.gap + self.config.gap_step).clamp(max=self.config.gap_max), self.gap
        )
        self.n_ok = torch.where(step, 0, self.n_ok)
        self.since_step = torch.where(step, 0, self.since_step)
        self.n_steps = self.n_steps + step.long()

    _STATE = ("gap", "ema_mean", "ema_var", "n_seen", "n_ok", "since_step", "n_steps")

    def state_dict(self) -> dict[str, Tensor]:
        return {name: getattr(self, name).clone() for name in self._STATE}

    def load_state_dict(self, state: dict[str, Tensor]) -> None:
        for name in self._STATE:
            setattr(self, name, state[name].clone())
