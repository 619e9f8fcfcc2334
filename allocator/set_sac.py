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

With ``maintenance`` (``uav_fleet_v1``), the agent is a hybrid SAC (Delalleau et al. 2019): the
shared head also gives each UAV a maintenance request (a Bernoulli, :class:`~allocator.
set_policy.MaskedBernoulli`), the critic scores (shares, requests), the joint log-probability is
the sum of the two parts', and each part has its own temperature and target: the shares' as
above, the requests' a fixed entropy per UAV that could ask (``maintenance["target_entropy"]``,
nats). The head asks only for UAVs up with a hangar slot free
(:func:`~allocator.set_policy.request_mask`), and the critic scores the requests the simulator
accepts (:func:`~allocator.set_policy.accepted`: in index order up to the free slots), in the
replay as in its targets. The shares learn as above, through Q at the requests sampled. The
requests learn by the discrete part's soft policy improvement, one UAV that could ask drawn
per row: the critic's exact advantage ``Delta_i`` of that UAV's request alone over none (who
goes to the hangar now; :func:`~allocator.set_policy.request_advantages`), on residual actions
plus ``rule_margin`` where the rule asks and minus it where it does not, gives the Boltzmann
target
``sigmoid(Delta_i / alpha_r)``, and its logit is fitted to it by cross-entropy (one UAV per
row, not all N: two critic rows per row instead of 2 N). The reverse KL of SAC's actor loss
has the same minimiser, but its gradient carries a factor ``p (1 - p)`` that all but
vanishes at the rare requests a good maintenance policy makes (measured: a run with it never
learned to request). Actions are then ``(B, 2 N)``: the shares, then the 0/1 requests.

Everything else is :class:`~allocator.sac.SACAgent`'s: twin critics with Polyak targets, the
temperature started at ``initial_alpha``, a slow actor (``actor_lr``), randomness from one seed,
and checkpoints that resume exactly.
"""

from __future__ import annotations

import math
import os
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np
import torch
from torch import Tensor
from torch.nn import functional as F

from allocator.distributions import make_policy_family
from allocator.entropy import TargetEntropySchedule
from allocator.networks import mlp_parameters
from allocator.replay import Batch, ReplayBuffer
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
    INITIAL_REQUEST_LOGIT,
    SET_FAMILIES,
    MaskedBernoulli,
    SetActor,
    SetCritic,
    SetDistribution,
    accepted,
    reference_entropy,
    request_advantages,
    set_target_entropy,
)
from baselines.results_io import write_file

CHECKPOINT_FORMAT = "uav-fleet-rl/set-sac/2"
SET_POLICIES = SET_FAMILIES
"""Policy families of the set allocator (a masked Dirichlet is a Dirichlet over the up UAVs)."""
DEFAULT_SET_HIDDEN = (64, 64)
"""Widths of the set networks: they run once per UAV, so N times the rows of an MLP's."""


DEFAULT_REQUEST_ENTROPY = 0.05
"""Target entropy of the maintenance requests per UAV up (nats): a request probability of
about 1 % where the policy is undecided; ``log 2`` would be a coin flip for every UAV."""


def check_maintenance(maintenance: Mapping[str, Any] | None) -> dict[str, float] | None:
    """The maintenance head's settings or None, validated; a ``ValueError`` names what is
    wrong. ``{"target_entropy": nats per UAV up}``, and for a head on residual actions
    (``allocator.maintained``) also ``"rule_column"`` (the feature holding the rule's 0/1
    request, counted from the end: negative) and ``"rule_margin"`` (>= 0, scaled reward: the
    advantage the critic must give a request for the head to overrule the rule)."""
    if maintenance is None:
        return None
    keys = set(maintenance) if isinstance(maintenance, Mapping) else set()
    if keys not in ({"target_entropy"}, {"target_entropy", "rule_column", "rule_margin"}):
        raise ValueError(
            "maintenance must be None, {'target_entropy': float} or with 'rule_column' and "
            f"'rule_margin' too, got {maintenance!r}"
        )
    h = maintenance["target_entropy"]
    if isinstance(h, bool) or not isinstance(h, int | float) or not 0.0 < h < float(np.log(2)):
        raise ValueError(
            f"maintenance target_entropy must be in (0, log 2) nats per UAV (a Bernoulli's "
            f"entropy is at most log 2), got {h!r}"
        )
    out = {"target_entropy": float(h)}
    if "rule_column" in keys:
        col, margin = maintenance["rule_column"], maintenance["rule_margin"]
        if isinstance(col, bool) or not isinstance(col, int | np.integer) or col >= 0:
            raise ValueError(f"maintenance rule_column must be a negative integer, got {col!r}")
        if isinstance(margin, bool) or not isinstance(margin, int | float) or not margin >= 0:
            raise ValueError(f"maintenance rule_margin must be a number >= 0, got {margin!r}")
        out.update(rule_column=int(col), rule_margin=float(margin))
    return out


def bernoulli_of_entropy(h: float) -> float:
    """The probability ``p < 1/2`` whose Bernoulli has entropy ``h`` nats (0 < h < log 2)."""
    lo, hi = 0.0, 0.5
    for _ in range(60):  # the entropy rises on [0, 1/2]: bisection to float precision
        mid = 0.5 * (lo + hi)
        if -(mid * math.log(mid) + (1 - mid) * math.log1p(-mid)) < h:
            lo = mid
        else:
            hi = mid
    return 0.5 * (lo + hi)


def split(obs: Tensor) -> tuple[Tensor, Tensor]:
    """(features (B, N, F - 1), up mask (B, N)) of set observations (B, N, F)."""
    return obs[..., :-1], obs[..., -1] > 0.5


def set_obs(obs: np.ndarray, uav_dim: int, device: torch.device) -> Tensor:
    """Scaled set observations ``(B, N, uav_dim)`` as a float32 tensor, or the ``ValueError``
    that names the shape wanted (or the NaN)."""
    obs_t = torch.as_tensor(np.asarray(obs, np.float32), device=device)
    if obs_t.ndim != 3 or obs_t.shape[-1] != uav_dim:
        raise ValueError(
            f"set observations must have shape (B, N, {uav_dim}) (one row per UAV, "
            f"the last entry its up flag), got {tuple(obs_t.shape)}"
        )
    if not torch.isfinite(obs_t).all():
        raise ValueError("set observations contain NaN or inf")
    return obs_t


def evaluation_action(actor: SetActor, features: Tensor, mask: Tensor, hybrid: bool) -> Tensor:
    """The deterministic action of a set actor: the shares' mean (the Dirichlet's), then with
    a maintenance head the requests whose probability is above 1/2."""
    if not hybrid:
        return actor(features, mask).mean
    dist, requests = actor.with_requests(features, mask)
    return torch.cat([dist.mean, requests.mode], dim=1)


def set_parameter_count(
    feature_dim: int, hidden_sizes: Sequence[int], policy: str, requests: bool
) -> int:
    """Parameters of a set agent's actor, twin critics and target critics, without building
    them (:class:`~allocator.set_policy.SetActor` and :class:`~allocator.set_policy.SetCritic`:
    an encoder per UAV to the last hidden width, a head on its features and the pooled ones;
    their size does not depend on the fleet's)."""
    inner = hidden_sizes[:-1]
    width = hidden_sizes[-1] if hidden_sizes else feature_dim
    outputs = (1 if policy == "dirichlet" else 2) + requests
    actor = mlp_parameters(feature_dim, width, inner) + mlp_parameters(2 * width, outputs, inner)
    inputs = feature_dim + 1 + requests
    width = hidden_sizes[-1] if hidden_sizes else inputs
    critic = 2 * (mlp_parameters(inputs, width, inner) + mlp_parameters(2 * width + 1, 1, inner))
    return actor + 2 * critic


class SetSACAgent:
    """Set SAC allocator: ``(B, N, uav_dim)`` per-UAV observations -> ``(B, N)`` shares.

    Args:
        uav_dim: features per UAV, the up flag included (``FeatureConfig.uav_dim``).
        n_max: the largest fleet the replay buffer holds (observations are padded to it).
        config: hyperparameters (``policy`` must be ``dirichlet``; ``hidden_sizes`` None:
            DEFAULT_SET_HIDDEN).
        seed: root seed of all randomness.
        maintenance: None (v0: shares only), or the maintenance head's settings
            (``{"target_entropy": nats per UAV up}``, module docstring): actions are then
            ``(B, 2 N)``, the shares and the requests.
    """

    kind = "set"

    def __init__(
        self, uav_dim: int, n_max: int, config: SACConfig | None = None, seed: int | None = None,
        maintenance: Mapping[str, Any] | None = None,
    ) -> None:  # fmt: skip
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
        self.maintenance = check_maintenance(maintenance)
        hybrid = self.maintenance is not None
        self.device = torch.device(config.device)
        hidden = config.hidden_sizes if config.hidden_sizes is not None else DEFAULT_SET_HIDDEN
        self.hidden_sizes = hidden
        f = uav_dim - 1
        # sizes from a config or a checkpoint are checked before anything is allocated
        n_params = set_parameter_count(f, hidden, config.policy, hybrid)
        if n_params > MAX_PARAMETERS:
            raise ValueError(
                f"set networks of hidden_sizes={list(hidden)} would have {n_params:.3g} "
                f"parameters, more than the {MAX_PARAMETERS:.0e} allowed "
                "(allocator.sac.MAX_PARAMETERS)"
            )

        init_seq, sample_seq, buffer_seq, warmup_seq = np.random.SeedSequence(seed).spawn(4)
        # the buffer before the networks: its size grows with n_max, theirs does not
        try:
            self.buffer = ReplayBuffer(
                config.buffer_size, (self.n_max, uav_dim), self.act_entries(self.n_max),
                np.random.default_rng(buffer_seq),
            )  # fmt: skip
        except (MemoryError, ValueError) as err:  # ValueError: the buffer's own memory check
            raise ValueError(
                f"a replay buffer of buffer_size={config.buffer_size} transitions of "
                f"n_max={self.n_max} UAVs with uav_dim={uav_dim} does not fit in memory ({err})"
            ) from None
        init_gen = torch.Generator().manual_seed(_torch_seed(init_seq))
        self.generator = torch.Generator(self.device).manual_seed(_torch_seed(sample_seq))
        self.warmup_rng = np.random.default_rng(warmup_seq)

        self.actor = SetActor(f, hidden, init_gen, config.policy, hybrid).to(self.device)
        self.critic = SetCritic(f, hidden, init_gen, hybrid).to(self.device)
        self.critic_target = SetCritic(f, hidden, requests=hybrid).to(self.device)
        self.critic_target.load_state_dict(self.critic.state_dict())
        self.critic_target.requires_grad_(False)
        self.log_alpha, self.actor_opt, self.critic_opt, self.alpha_opt = optimisers(
            self.actor, self.critic, config, self.device
        )
        # One free dimension from a reference of 0: the schedule's target is -gap, which the
        # update compares with the entropy per free dimension below the maximum.
        self.entropy_schedule = TargetEntropySchedule(config.entropy, 2, 0.0)
        # the requests' own temperature (hybrid SAC), started and learned as the shares'
        self.log_alpha_requests = torch.tensor(
            float(np.log(config.initial_alpha)), device=self.device, requires_grad=True
        )
        alpha_lr = config.alpha_lr if config.alpha_lr is not None else config.lr
        self.alpha_requests_opt = torch.optim.Adam([self.log_alpha_requests], lr=alpha_lr)
        if config.symmetric_start:
            self._symmetric_start()
        self.scaling = Scaling()
        self.n_updates = 0
        self._actor_params = list(self.actor.parameters())
        self._critic_params = list(self.critic.parameters())
        self._target_params = list(self.critic_target.parameters())

    def act_entries(self, n: int) -> int:
        """Action entries of a fleet of ``n``: the shares, and with maintenance the requests."""
        return 2 * n if self.maintenance is not None else n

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
            head.bias[: self.actor.share_outputs] = params.view(-1, 4)[:, 0]

    # ----------------------------------------------------------------------------------- acting
    @property
    def alpha(self) -> Tensor:
        return self.log_alpha.detach().exp()

    def _obs(self, obs: np.ndarray) -> Tensor:
        return set_obs(obs, self.uav_dim, self.device)

    def act(self, obs: np.ndarray, deterministic: bool = False) -> np.ndarray:
        """(B, N) shares for ``(B, N, uav_dim)`` observations: 0 for UAVs that are down, the
        others on their simplex. Deterministic: the Dirichlet's mean. With maintenance,
        ``(B, 2 N)``: the shares, then the 0/1 requests (deterministic: probability > 1/2)."""
        features, mask = split(self._obs(obs))
        with torch.inference_mode():
            if deterministic:
                hybrid = self.maintenance is not None
                return evaluation_action(self.actor, features, mask, hybrid).cpu().numpy()
            if self.maintenance is None:
                return self._rsample(self.actor(features, mask))[0].cpu().numpy()
            dist, requests = self.actor.with_requests(features, mask)
            shares = self._rsample(dist)[0]
            asks = requests.sample(self._uniform(mask))
        return torch.cat([shares, asks], dim=1).cpu().numpy()

    def _uniform(self, like: Tensor) -> Tensor:
        return torch.rand(like.shape, generator=self.generator, device=self.device)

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
        shares = (g / g.sum(axis=1, keepdims=True)).astype(np.float32)
        if self.maintenance is None:
            return shares
        # requests at the initial head's rate: a coin per UAV would keep the hangar full
        p = 1.0 / (1.0 + np.exp(-INITIAL_REQUEST_LOGIT))
        asks = (self.warmup_rng.random(up.shape) < p) & up
        return np.concatenate([shares, asks.astype(np.float32)], axis=1)

    # --------------------------------------------------------------------------------- learning
    def soft_target(self, batch: Batch, alpha: Tensor, alpha_r: Tensor) -> Tensor:
        """(B,) the critic's target of ``batch``: its reward plus, unless it terminated, the
        discounted soft value of its next rows, requests as the simulator accepts them
        (:func:`~allocator.set_policy.accepted`) and a transition of k missions (a wait with
        every UAV down) discounted by ``gamma ** k``."""
        cfg = self.config
        reward = batch.reward.to(self.device)
        hybrid = self.maintenance is not None
        with torch.no_grad():
            if cfg.gamma > 0.0:
                next_features, next_mask = split(batch.next_obs.to(self.device))
                next_req: Tensor | None = None
                if hybrid:
                    next_dist, next_bern = self.actor.with_requests(next_features, next_mask)
                    next_req = next_bern.sample(self._uniform(next_mask))
                else:
                    next_dist = self.actor(next_features, next_mask)
                next_action, next_logp = self._rsample(next_dist)
                q1_next, q2_next = self.critic_target(
                    next_features, next_action, next_mask,
                    None if next_req is None else accepted(next_req, next_features),
                )  # fmt: skip
                soft_v = torch.minimum(q1_next, q2_next) - alpha * next_logp
                if next_req is not None:
                    soft_v = soft_v - alpha_r * next_bern.log_prob(next_req)
                not_done = 1.0 - batch.terminated.to(self.device)
                # a transition over a wait with every UAV down spans several missions
                discount = cfg.gamma ** batch.missions.to(self.device)
                target_q = reward + discount * not_done * soft_v
            else:
                target_q = reward
        return target_q

    def clone_step(self, demos: ReplayBuffer | None = None) -> Tensor:
        """One behaviour-cloning update of the actor on a replay minibatch (a demonstrator's
        transitions): its deterministic shares regressed on the stored ones over the UAVs up,
        and with maintenance its request logits fitted by cross-entropy, over the UAVs a request
        could send, to the stored (accepted) requests smoothed to the probability whose entropy
        is the requests' target (``p`` where the demonstrator did not ask, ``1 - p`` where it
        did). ``demos``: the demonstrations' own buffer (default: the replay's). Returns the
        loss.

        Not to 0 and 1: a head cloned to certainty never asks off the demonstrator's states
        while the critic burns in, so the critic never sees what a request costs there, its
        advantage reads 0, and the soft improvement ``sigmoid(0 / alpha)`` then drives every
        request to a coin flip (measured: 0.7 % of UAVs asked, then 48 %)."""
        batch = (demos if demos is not None else self.buffer).sample(self.config.batch_size)
        features, mask = split(batch.obs.to(self.device))
        action = batch.action.to(self.device)
        n = features.shape[1]
        if self.maintenance is None:
            dist, bern = self.actor(features, mask), None
        else:
            dist, bern = self.actor.with_requests(features, mask)
        loss = ((dist.mean - action[:, :n]).square() * mask).sum(dim=1).mean()
        if bern is not None:
            assert self.maintenance is not None
            p = bernoulli_of_entropy(self.maintenance["target_entropy"])
            target = p + (1.0 - 2.0 * p) * action[:, n:]
            fit = F.binary_cross_entropy_with_logits(bern.logits, target, reduction="none")
            loss = loss + (fit * bern.mask).sum() / bern.mask.sum().clamp_min(1)
        self.actor_opt.zero_grad(set_to_none=True)
        loss.backward()
        self.actor_opt.step()
        return loss.detach()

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
        action = batch.action.to(self.device)
        hybrid = self.maintenance is not None
        n = features.shape[1]
        action, asked = (action[:, :n], action[:, n:]) if hybrid else (action, None)
        alpha, alpha_r = self.alpha, self.log_alpha_requests.detach().exp()
        target_q = self.soft_target(batch, alpha, alpha_r)
        q1, q2 = self.critic(features, action, mask, asked)
        critic_loss = F.mse_loss(q1, target_q) + F.mse_loss(q2, target_q)
        self.critic_opt.zero_grad(set_to_none=True)
        critic_loss.backward()
        self.critic_opt.step()

        k = mask.sum(dim=1)
        gap = self.entropy_schedule.gap
        target = set_target_entropy(k.to(q1.dtype), gap.to(q1.dtype), cfg.policy)
        with torch.set_grad_enabled(update_actor):
            bern: MaskedBernoulli | None = None
            if hybrid:
                dist, bern = self.actor.with_requests(features, mask)
            else:
                dist = self.actor(features, mask)
            new_action, logp = self._rsample(dist)
            new_req = bern.sample(self._uniform(mask)) if bern is not None else None
            q1_pi, q2_pi = self.critic(
                features, new_action, mask, None if new_req is None else accepted(new_req, features)
            )
            actor_loss = (alpha * logp - torch.minimum(q1_pi, q2_pi)).mean()
            if bern is not None and new_req is not None:
                req_entropy = bern.entropy()
                with torch.no_grad():
                    # one UAV per row that a request could send, uniformly (the generator's
                    # noise ranks them); rows with no slot free have none and do not fit.
                    # Its request alone against none (who goes to the hangar now): with the
                    # others' as sampled, a lower index that asked takes the slot, the advantage
                    # reads 0 and its target sigmoid(0) = 1/2, and requests that rise feed on
                    # themselves (measured: 2 % of UAVs asking, then 48 % within 500 updates);
                    # leaving those rows out leaves the higher indices no signal at all
                    uav = self._uniform(mask).masked_fill(~bern.mask, -1.0).argmax(dim=1)
                    rows = torch.arange(len(uav), device=uav.device)
                    alone = torch.zeros_like(new_req)
                    delta = request_advantages(
                        self.critic, features, new_action.detach(), mask, alone, uav
                    )
                    settings = self.maintenance
                    assert settings is not None, "a request head has its settings"
                    if "rule_column" in settings:
                        # the rule's request, overruled only where the critic says so by more
                        # than the margin (a prior on the head: its critic is least sure where
                        # the rule never went)
                        rule = features[rows, uav, int(settings["rule_column"])]
                        delta = delta + settings["rule_margin"] * (2.0 * rule - 1.0)
                    boltzmann = torch.sigmoid(delta / alpha_r)
                    can = bern.mask.any(dim=1).to(q1.dtype)
                fit = F.binary_cross_entropy_with_logits(
                    bern.logits[rows, uav], boltzmann, reduction="none"
                )
                actor_loss = actor_loss + (fit * can).sum() / can.sum().clamp_min(1)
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
                if bern is not None and self.maintenance is not None:
                    want = self.maintenance["target_entropy"] * bern.mask.sum(dim=1).to(q1.dtype)
                    gap_r = (req_entropy.detach() - want).mean()
                    alpha_r_loss = self.log_alpha_requests * gap_r
                    self.alpha_requests_opt.zero_grad(set_to_none=True)
                    alpha_r_loss.backward()
                    self.alpha_requests_opt.step()
            with torch.no_grad():
                free = (k - 1).to(q1.dtype)
                below = dist.entropy() - reference_entropy(cfg.policy, k.to(q1.dtype))
                per_dim = below / free.clamp_min(1)
                rows = free > 0
                self.entropy_schedule.update((per_dim * rows).sum() / rows.sum().clamp_min(1))
        with torch.no_grad():
            torch._foreach_lerp_(self._target_params, self._critic_params, cfg.tau)  # type: ignore[arg-type]
        self.n_updates += 1
        metrics = {
            "critic_loss": critic_loss.detach(),
            "actor_loss": actor_loss.detach(),
            "alpha": alpha,
            "entropy": -logp_detached.mean(),
            "target_entropy": target.detach().mean(),
            "q_mean": q1.detach().mean(),
        }
        if bern is not None:
            up = bern.mask.sum().clamp_min(1)
            metrics["alpha_requests"] = alpha_r
            metrics["request_entropy"] = bern.entropy().detach().sum() / up
            metrics["request_rate"] = bern.probs.detach().sum() / up
        return metrics

    # ---------------------------------------------------------------------------- checkpoints
    def state_dict(self, include_buffer: bool = True) -> dict[str, Any]:
        return {
            "format": CHECKPOINT_FORMAT,
            "uav_dim": self.uav_dim,
            "n_max": self.n_max,
            "maintenance": self.maintenance,
            **learner_state(self, include_buffer),
            "log_alpha_requests": self.log_alpha_requests.detach().clone(),
            "alpha_requests_opt": self.alpha_requests_opt.state_dict(),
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
        if state["maintenance"] != self.maintenance:
            raise ValueError(
                f"checkpoint's maintenance head is {state['maintenance']!r}, this agent's "
                f"{self.maintenance!r}"
            )
        load_learner_state(self, state)
        with torch.no_grad():
            self.log_alpha_requests.copy_(state["log_alpha_requests"])
        self.alpha_requests_opt.load_state_dict(state["alpha_requests_opt"])

    def save(self, path: str | os.PathLike, include_buffer: bool = True) -> None:
        state = self.state_dict(include_buffer)
        write_file(path, lambda f: torch.save(state, f))
