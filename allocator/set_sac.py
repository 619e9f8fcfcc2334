"""Soft Actor-Critic with the set allocator: one policy for every fleet size (issue 17).

The agent of :mod:`allocator.sac` with its MLPs on a flat vector replaced by the
permutation-equivariant :class:`~allocator.set_policy.SetActor` (a masked Dirichlet over the UAVs
that are up) and the order-invariant :class:`~allocator.set_policy.SetCritic`. Observations are
``(B, N, F)``: one row per UAV (``allocator.features.uav_features``), its last entry the up flag;
rows of padding or of UAVs that are down have it 0 and get share 0. ``N`` may differ between calls
and a replay batch mixes fleets of different sizes (padded to the largest).

The target entropy is per sample, ``-log Gamma(K) - gap (K - 1)`` for the ``K`` UAVs up
(:func:`~allocator.set_policy.set_target_entropy`), with one gap for all and the temperature's
gradient the batch mean of ``-(log pi + target)``. The gap is annealed as for the MLP
(``allocator.entropy``), on the entropy per free dimension: the schedule sees the batch mean of
``(H - H_max(K)) / (K - 1)`` against the target ``-gap`` (rows with ``K = 1`` have no free
dimension and are left out).

Everything else is :class:`~allocator.sac.SACAgent`'s: twin critics with Polyak targets, the
temperature started at ``initial_alpha``, a slow actor (``actor_lr``), randomness from one seed,
and checkpoints that resume exactly.
"""

from __future__ import annotations

import os
from collections.abc import Mapping
from typing import Any

import numpy as np
import torch
from torch import Tensor
from torch.nn import functional as F

from allocator.distributions import make_policy_family
from allocator.entropy import TargetEntropySchedule
from allocator.replay import ReplayBuffer
from allocator.sac import (
    MAX_PARAMETERS,
    SACConfig,
    _torch_seed,
    learner_state,
    load_learner_state,
    optimisers,
)
from allocator.scaling import Scaling
from allocator.set_policy import (
    SET_FAMILIES,
    SetActor,
    SetCritic,
    SetDistribution,
    reference_entropy,
    set_target_entropy,
)

CHECKPOINT_FORMAT = "uav-fleet-rl/set-sac/1"
SET_POLICIES = SET_FAMILIES
"""Policy families of the set allocator (a masked Dirichlet is a Dirichlet over the up UAVs)."""
DEFAULT_SET_HIDDEN = (64, 64)
"""Widths of the set networks: they run once per UAV, so N times the rows of an MLP's."""


def split(obs: Tensor) -> tuple[Tensor, Tensor]:
    """(features (B, N, F - 1), up mask (B, N)) of set observations (B, N, F)."""
    return obs[..., :-1], obs[..., -1] > 0.5


class SetSACAgent:
    """Set SAC allocator: ``(B, N, uav_dim)`` per-UAV observations -> ``(B, N)`` shares.

    Args:
        uav_dim: features per UAV, the up flag included (``FeatureConfig.uav_dim``).
        n_max: the largest fleet the replay buffer holds (observations are padded to it).
        config: hyperparameters (``policy`` must be ``dirichlet``; ``hidden_sizes`` None:
            DEFAULT_SET_HIDDEN).
        seed: root seed of all randomness.
    """

    def __init__(
        self, uav_dim: int, n_max: int, config: SACConfig | None = None, seed: int | None = None
    ) -> None:
        self.config = config = config if config is not None else SACConfig()
        config.validate()
        if config.policy not in SET_POLICIES:
            raise ValueError(
                f"the set allocator has the policies {SET_POLICIES}, not {config.policy!r} "
                "(logistic-normal pins one UAV's logit at 0, which breaks the permutation "
                "symmetry: --arch mlp)"
            )
        for name, value in (("uav_dim", uav_dim), ("n_max", n_max)):
            if isinstance(value, bool) or not isinstance(value, int | np.integer) or value < 1:
                raise ValueError(f"{name} must be an integer >= 1, got {value!r}")
        self.uav_dim, self.n_max = int(uav_dim), int(n_max)
        self.device = torch.device(config.device)
        hidden = config.hidden_sizes if config.hidden_sizes is not None else DEFAULT_SET_HIDDEN
        self.hidden_sizes = hidden

        init_seq, sample_seq, buffer_seq, warmup_seq = np.random.SeedSequence(seed).spawn(4)
        init_gen = torch.Generator().manual_seed(_torch_seed(init_seq))
        self.generator = torch.Generator(self.device).manual_seed(_torch_seed(sample_seq))
        self.warmup_rng = np.random.default_rng(warmup_seq)

        f = uav_dim - 1
        self.actor = SetActor(f, hidden, init_gen, config.policy).to(self.device)
        self.critic = SetCritic(f, hidden, init_gen).to(self.device)
        self.critic_target = SetCritic(f, hidden).to(self.device)
        self.critic_target.load_state_dict(self.critic.state_dict())
        self.critic_target.requires_grad_(False)
        n_params = sum(p.numel() for p in self.actor.parameters()) + 2 * sum(
            p.numel() for p in self.critic.parameters()
        )
        if n_params > MAX_PARAMETERS:
            raise ValueError(
                f"set networks of hidden_sizes={list(hidden)} have {n_params:.3g} parameters, "
                f"more than the {MAX_PARAMETERS:.0e} allowed"
            )
        self.log_alpha, self.actor_opt, self.critic_opt, self.alpha_opt = optimisers(
            self.actor, self.critic, config, self.device
        )
        # One free dimension from a reference of 0: the schedule's target is -gap, which the
        # update compares with the entropy per free dimension below the maximum.
        self.entropy_schedule = TargetEntropySchedule(config.entropy, 2, 0.0)
        if config.symmetric_start:
            self._symmetric_start()
        self.buffer = ReplayBuffer(
            config.buffer_size, (self.n_max, uav_dim), self.n_max,
            np.random.default_rng(buffer_seq),
        )  # fmt: skip
        self.scaling = Scaling()
        self.n_updates = 0
        self._actor_params = list(self.actor.parameters())
        self._critic_params = list(self.critic.parameters())
        self._target_params = list(self.critic_target.parameters())

    def _symmetric_start(self) -> None:
        """Zero output weights and the bias of the symmetric member at the initial gap: the
        first policy is the same for every UAV of every fleet (Dirichlet: the concentration per
        UAV that meets the gap hardly depends on K, solved at K = 4; gaussian-softmax: zero
        means and the log-std whose entropy per UAV meets it, as ``PolicyFamily``'s)."""
        head = self.actor.head[-1]
        assert isinstance(head, torch.nn.Linear)
        gap = self.config.entropy.initial_gap
        family = make_policy_family(self.config.policy, 4)
        params = family.symmetric_params(family.reference_entropy - 3 * gap)
        with torch.no_grad():
            head.weight.zero_()
            # the first UAV's raw outputs: the Dirichlet's one, the Gaussian's mean and log-std
            head.bias.copy_(params.view(-1, 4)[:, 0])

    # ----------------------------------------------------------------------------------- acting
    @property
    def alpha(self) -> Tensor:
        return self.log_alpha.detach().exp()

    def _obs(self, obs: np.ndarray) -> Tensor:
        obs_t = torch.as_tensor(np.asarray(obs, np.float32), device=self.device)
        if obs_t.ndim != 3 or obs_t.shape[-1] != self.uav_dim:
            raise ValueError(
                f"set observations must have shape (B, N, {self.uav_dim}) (one row per UAV, "
                f"the last entry its up flag), got {tuple(obs_t.shape)}"
            )
        if not torch.isfinite(obs_t).all():
            raise ValueError("set observations contain NaN or inf")
        return obs_t

    def act(self, obs: np.ndarray, deterministic: bool = False) -> np.ndarray:
        """(B, N) shares for ``(B, N, uav_dim)`` observations: 0 for UAVs that are down, the
        others on their simplex. Deterministic: the Dirichlet's mean."""
        features, mask = split(self._obs(obs))
        with torch.inference_mode():
            dist = self.actor(features, mask)
            action = dist.mean if deterministic else self._rsample(dist)[0]
        return action.cpu().numpy()

    def _rsample(self, dist: SetDistribution) -> tuple[Tensor, Tensor]:
        """A reparameterised sample and its log-probability (the family's measure)."""
        # torch's Gamma sampler has no generator argument: fork the global RNG around it,
        # seeded from the agent's own generator, so no global state leaks in or out.
        seed = int(torch.randint(2**62, (), generator=self.generator))
        with torch.random.fork_rng(devices=[]):
            torch.manual_seed(seed)
            return dist.rsample_with_log_prob()

    def random_actions(self, obs: np.ndarray) -> np.ndarray:
        """Flat-Dirichlet shares over the up UAVs of each row, for warm-up."""
        up = np.asarray(obs)[..., -1] > 0.5
        g = self.warmup_rng.gamma(1.0, size=up.shape) * up
        return (g / g.sum(axis=1, keepdims=True)).astype(np.float32)

    # --------------------------------------------------------------------------------- learning
    def update(self, update_actor: bool = True) -> dict[str, Tensor]:
        """One SAC update from a replay minibatch (metrics as :meth:`SACAgent.update`'s)."""
        cfg = self.config
        if len(self.buffer) < cfg.batch_size:
            raise RuntimeError(
                f"replay buffer holds {len(self.buffer)} transitions, fewer than the batch size "
                f"{cfg.batch_size}; add warm-up transitions first"
            )
        batch = self.buffer.sample(cfg.batch_size)
        features, mask = split(batch.obs.to(self.device))
        action, reward = batch.action.to(self.device), batch.reward.to(self.device)
        alpha = self.alpha
        with torch.no_grad():
            if cfg.gamma > 0.0:
                next_features, next_mask = split(batch.next_obs.to(self.device))
                next_dist = self.actor(next_features, next_mask)
                next_action, next_logp = self._rsample(next_dist)
                q1_next, q2_next = self.critic_target(next_features, next_action, next_mask)
                soft_v = torch.minimum(q1_next, q2_next) - alpha * next_logp
                not_done = 1.0 - batch.terminated.to(self.device)
                target_q = reward + cfg.gamma * not_done * soft_v
            else:
                target_q = reward
        q1, q2 = self.critic(features, action, mask)
        critic_loss = F.mse_loss(q1, target_q) + F.mse_loss(q2, target_q)
        self.critic_opt.zero_grad(set_to_none=True)
        critic_loss.backward()
        self.critic_opt.step()

        k = mask.sum(dim=1)
        gap = self.entropy_schedule.gap
        target = set_target_entropy(k.to(q1.dtype), gap.to(q1.dtype), cfg.policy)
        with torch.set_grad_enabled(update_actor):
            dist = self.actor(features, mask)
            new_action, logp = self._rsample(dist)
            q1_pi, q2_pi = self.critic(features, new_action, mask)
            actor_loss = (alpha * logp - torch.minimum(q1_pi, q2_pi)).mean()
        logp_detached = logp.detach()
        if update_actor:
            grads = torch.autograd.grad(actor_loss, self._actor_params)
            for param, grad in zip(self._actor_params, grads, strict=True):
                param.grad = grad
            self.actor_opt.step()
            if cfg.learn_alpha:
                alpha_loss = -(self.log_alpha * (logp_detached + target).mean())
                self.alpha_opt.zero_grad(set_to_none=True)
                alpha_loss.backward()
                self.alpha_opt.step()
            with torch.no_grad():
                free = (k - 1).to(q1.dtype)
                below = dist.entropy() - reference_entropy(cfg.policy, k.to(q1.dtype))
                per_dim = below / free.clamp_min(1)
                rows = free > 0
                self.entropy_schedule.update((per_dim * rows).sum() / rows.sum().clamp_min(1))
        with torch.no_grad():
            torch._foreach_lerp_(self._target_params, self._critic_params, cfg.tau)  # type: ignore[arg-type]
        self.n_updates += 1
        return {
            "critic_loss": critic_loss.detach(),
            "actor_loss": actor_loss.detach(),
            "alpha": alpha,
            "entropy": -logp_detached.mean(),
            "target_entropy": target.detach().mean(),
            "q_mean": q1.detach().mean(),
        }

    # ---------------------------------------------------------------------------- checkpoints
    def state_dict(self, include_buffer: bool = True) -> dict[str, Any]:
        return {
            "format": CHECKPOINT_FORMAT,
            "uav_dim": self.uav_dim,
            "n_max": self.n_max,
            **learner_state(self, include_buffer),
        }

    def load_state_dict(self, state: Mapping[str, Any]) -> None:
        if state.get("format") != CHECKPOINT_FORMAT:
            raise ValueError(
                f"not a set SAC checkpoint of format {CHECKPOINT_FORMAT!r}: {state.get('format')!r}"
            )
        if state["uav_dim"] != self.uav_dim:
            raise ValueError(
                f"checkpoint has {state['uav_dim']} features per UAV, this agent {self.uav_dim}"
            )
        load_learner_state(self, state)

    def save(self, path: str | os.PathLike, include_buffer: bool = True) -> None:
        torch.save(self.state_dict(include_buffer), path)
