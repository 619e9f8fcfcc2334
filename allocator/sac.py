"""Soft Actor-Critic with simplex policies (Haarnoja et al. 2018; paper sections 3.3-4.1).

Twin Q critics with Polyak-averaged target copies, a simplex actor (``dirichlet``,
``gaussian-softmax`` or ``logistic-normal``), an auto-tuned temperature and a target entropy that
is fixed or annealed (``allocator.entropy``). Defaults are the paper's Table 1.

Temperature: the paper's Table 1 says alpha = 0.01, but its public code starts log-alpha at 0
(alpha = 1). We start at the intended ``initial_alpha = 0.01`` and auto-tune from there;
with rewards scaled to O(1) a start at 1 would make the first thousands of updates pure entropy
maximisation.

Randomness: everything comes from ``seed`` through ``np.random.SeedSequence(seed).spawn(4)``:
network initialisation (a ``torch.Generator``), policy sampling in ``act`` and ``update`` (a second
``torch.Generator``, saved in checkpoints), replay sampling and random warm-up actions (their own
``np.random.Generator``s). No global seeding happens anywhere. (Building ``nn.Linear`` layers
still advances torch's global RNG, since their default init runs before ours overwrites it from
the generator; results never depend on that state.) Two agents built with the same seed
and fed the same data produce bit-identical results on CPU with a fixed thread count.

Threads: library code never changes torch's thread count; entry points call
``set_torch_threads()`` (default 1: two threads on a busy 2-core machine can
be 20x slower).

Host syncs: ``update`` returns its metrics as 0-d tensors and never calls ``.item()``; convert them
(``metrics_to_floats``) only when logging.

Example:
    >>> import numpy as np
    >>> agent = SACAgent(obs_dim=3, act_dim=4, config=SACConfig(batch_size=8, buffer_size=64,
    ...                  hidden_sizes=(16,)), seed=0)
    >>> obs = np.zeros((8, 3), np.float32)
    >>> actions = agent.act(obs, deterministic=False)
    >>> bool(np.allclose(actions.sum(-1), 1, atol=1e-5))
    True
    >>> agent.buffer.add(obs, actions, np.ones(8), obs, np.ones(8, bool), np.zeros(8, bool))
    >>> sorted(agent.update())[:3]
    ['actor_loss', 'alpha', 'critic_loss']
"""

from __future__ import annotations

import os
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import torch
from torch import Tensor
from torch.nn import functional as F

from allocator.checkpoint_file import read_checkpoint
from allocator.cli import from_dict, to_dict
from allocator.distributions import POLICIES, make_policy_family
from allocator.entropy import EntropyScheduleConfig, TargetEntropySchedule
from allocator.networks import Actor, TwinQ, mlp_parameters
from allocator.replay import ReplayBuffer
from allocator.scaling import Scaling
from baselines.results_io import write_file

CHECKPOINT_FORMAT = "uav-fleet-rl/sac/2"
MAX_PARAMETERS = 100_000_000
"""Most network parameters (actor, twin critics and their targets) an agent may have: 0.4 GB of
float32 weights, about 1 GB with Adam's moments. The networks of the paper have below a
million; a config (or a checkpoint's) beyond this is refused before anything is allocated."""


def set_torch_threads(n: int = 1) -> None:
    """Set torch's intra-op thread count (call from entry points, never at import)."""
    torch.set_num_threads(n)


def default_hidden_sizes(act_dim: int) -> tuple[int, ...]:
    """The paper's widths: (256, 256) up to 8 actions (UAVs), (256, 512, 256) above."""
    return (256, 256) if act_dim <= 8 else (256, 512, 256)


@dataclass
class SACConfig:
    """SAC hyperparameters. The defaults are what ``allocator/train.py`` trains with; the
    paper's Table 1 differs in ``lr`` and ``actor_lr`` (1e-4 for all) and in the entropy
    schedule (``docs/allocator.md`` has the paper's setup as a command)."""

    policy: str = "dirichlet"
    """Policy family: dirichlet, gaussian-softmax or logistic-normal."""
    hidden_sizes: tuple[int, ...] | None = None
    """Hidden widths of actor and both critics; default (256, 256) up to 8 UAVs, (256, 512, 256)
    above (the paper)."""
    gamma: float = 0.99
    """Discount factor in [0, 1]; 0 for contextual bandits (skips the bootstrap entirely)."""
    tau: float = 0.005
    """Polyak factor of the target critics, in (0, 1] (1 = hard copy every update)."""
    lr: float = 3e-4
    """Adam learning rate of the critics (and of the temperature and the actor where
    alpha_lr / actor_lr are None). The paper's Table 1 has 1e-4 for all; see actor_lr."""
    actor_lr: float | None = 3e-5
    """Adam learning rate of the actor (None: lr). A slow actor on a faster critic: the action's
    effect on the return is smaller than the critic's error, and at 1e-4 the residual actor
    random-walks away from its prior (measured, docs/allocator.md)."""
    alpha_lr: float | None = None
    """Adam learning rate of log-alpha; default None (= lr)."""
    batch_size: int = 256
    """Minibatch size per update (<= buffer_size)."""
    buffer_size: int = 1_000_000
    """Replay capacity in transitions (memory is reserved lazily by the OS, page by page). A
    run's last.pt saves only the filled rows, (2 x features + N + 3) x 4 bytes each (468 for 4
    UAVs): ~150 MB after 10,000 steps of 32 fleets."""
    initial_alpha: float = 0.01
    """Starting temperature (> 0), the paper's intended 0.01 (see the module docstring)."""
    learn_alpha: bool = True
    """Auto-tune the temperature towards the target entropy; false keeps initial_alpha."""
    entropy: EntropyScheduleConfig = field(default_factory=EntropyScheduleConfig)
    """Target entropy: per-dimension gap below the reference and its annealing."""
    symmetric_start: bool | None = None
    """Start the actor's output layer with zero weights and the bias of the family's symmetric
    member at the initial target entropy (PolicyFamily.symmetric_params): the first policy is
    the same for every observation, its deterministic action the uniform point. Default None:
    true with residual actions (the first policy is exactly the prior), false with direct ones
    (the trainer decides; a bare agent takes None as false)."""
    device: str = "cpu"
    """Torch device of networks and update."""
    fused_adam: bool = True
    """Adam's fused kernel (``torch.optim.Adam(fused=True)``): the same update, different in the
    last bits, its optimiser step about 3x quicker on these CPUs (the whole SAC update 4-12 %);
    false: the per-parameter loop that trained the pretrained checkpoints
    (docs/allocator.md#speed)."""

    def __post_init__(self) -> None:
        if isinstance(self.entropy, Mapping):
            self.entropy = EntropyScheduleConfig(**self.entropy)
        if self.hidden_sizes is not None:
            self.hidden_sizes = tuple(int(h) for h in self.hidden_sizes)

    def hidden_for(self, act_dim: int) -> tuple[int, ...]:
        """The hidden widths of an agent with ``act_dim`` actions."""
        return self.hidden_sizes if self.hidden_sizes is not None else default_hidden_sizes(act_dim)

    def validate(self) -> None:
        """Raise ``ValueError`` naming the first invalid hyperparameter."""
        if self.policy not in POLICIES:
            raise ValueError(f"unknown policy {self.policy!r}; valid policies: {sorted(POLICIES)}")
        if self.hidden_sizes is not None and (not self.hidden_sizes or min(self.hidden_sizes) < 1):
            raise ValueError(
                f"hidden_sizes must be non-empty and positive, got {self.hidden_sizes}"
            )
        if not 0.0 <= self.gamma <= 1.0:
            raise ValueError(f"gamma must be in [0, 1], got {self.gamma}")
        if not 0.0 < self.tau <= 1.0:
            raise ValueError(f"tau must be in (0, 1], got {self.tau}")
        for name in ("lr", "actor_lr", "alpha_lr", "initial_alpha"):
            value = getattr(self, name)
            if value is not None and not value > 0:  # also rejects NaN
                raise ValueError(f"{name} must be > 0, got {value}")
        if self.buffer_size < 1 or self.batch_size < 1:
            raise ValueError(
                f"buffer_size and batch_size must be >= 1, got {self.buffer_size}, "
                f"{self.batch_size}"
            )
        if self.batch_size > self.buffer_size:
            raise ValueError(
                f"batch_size ({self.batch_size}) must not exceed buffer_size ({self.buffer_size})"
            )
        self.entropy.validate()

    def to_dict(self) -> dict[str, Any]:
        """Plain nested dict (lists, numbers, strings), JSON and ``weights_only`` safe."""
        return to_dict(self)

    @classmethod
    def from_dict(cls, values: Mapping[str, Any]) -> SACConfig:
        """Inverse of ``to_dict``: every field must be there and no other (a saved config never
        silently takes a default)."""
        return from_dict(cls, values, "SAC config")


def parameter_count(obs_dim: int, act_dim: int, config: SACConfig) -> int:
    """Parameters of an agent's actor, twin critics and target critics (nothing is built)."""
    param_dim = make_policy_family(config.policy, act_dim).param_dim
    hidden = config.hidden_for(act_dim)
    actor = mlp_parameters(obs_dim, param_dim, hidden)
    return actor + 4 * mlp_parameters(obs_dim + act_dim, 1, hidden)


def flat_obs(obs: np.ndarray, obs_dim: int, device: torch.device) -> Tensor:
    """Scaled flat observations ``(B, obs_dim)`` (or 1-D) as a float32 tensor, or the
    ``ValueError`` that names the shape wanted."""
    obs_t = torch.as_tensor(np.asarray(obs, np.float32), device=device)
    if obs_t.shape[-1] != obs_dim or obs_t.ndim not in (1, 2):
        raise ValueError(f"obs must have shape (B, {obs_dim}), got {tuple(obs_t.shape)}")
    return obs_t


def check_network_size(obs_dim: int, act_dim: int, config: SACConfig) -> None:
    """Raise ``ValueError`` if the agent's networks would exceed ``MAX_PARAMETERS``."""
    for name, value in (("obs_dim", obs_dim), ("act_dim", act_dim)):
        if isinstance(value, bool) or not isinstance(value, int | np.integer) or value < 1:
            raise ValueError(f"{name} must be an integer >= 1, got {value!r}")
    n = parameter_count(obs_dim, act_dim, config)
    if n > MAX_PARAMETERS:
        raise ValueError(
            f"networks of obs_dim={obs_dim}, act_dim={act_dim}, hidden_sizes="
            f"{list(config.hidden_for(act_dim))} would have {n:.3g} parameters, more than the "
            f"{MAX_PARAMETERS:.0e} allowed (allocator.sac.MAX_PARAMETERS)"
        )


def metrics_to_floats(metrics: Mapping[str, Tensor]) -> dict[str, float]:
    """Convert ``update`` metrics to Python floats (one host sync per metric; for logging)."""
    return {name: float(value) for name, value in metrics.items()}


class SACAgent:
    """Centralized SAC allocator: observation ``(obs_dim,)`` -> allocation on the K-simplex.

    Args:
        obs_dim: observation features (already scaled, see ``allocator.scaling``).
        act_dim: simplex entries K (>= 2), e.g. the fleet size.
        config: hyperparameters (validated here).
        seed: root seed of all randomness (``None``: fresh OS entropy).

    Attributes:
        buffer: the ``ReplayBuffer``; fill it with ``buffer.add(...)`` (single or batched).
        scaling: the ``Scaling`` the trainer applied; saved in checkpoints.
        n_updates: gradient updates done.
    """

    kind = "mlp"

    def __init__(
        self,
        obs_dim: int,
        act_dim: int,
        config: SACConfig | None = None,
        seed: int | None = None,
    ):
        self.config = config = config if config is not None else SACConfig()
        config.validate()
        check_network_size(obs_dim, act_dim, config)
        self.obs_dim, self.act_dim = obs_dim, act_dim
        self.family = make_policy_family(config.policy, act_dim)
        self.device = torch.device(config.device)

        init_seq, sample_seq, buffer_seq, warmup_seq = np.random.SeedSequence(seed).spawn(4)
        init_gen = torch.Generator().manual_seed(_torch_seed(init_seq))
        self.generator = torch.Generator(self.device).manual_seed(_torch_seed(sample_seq))
        self.warmup_rng = np.random.default_rng(warmup_seq)

        hidden = config.hidden_for(act_dim)
        self.actor = Actor(obs_dim, self.family, hidden, init_gen).to(self.device)
        self.critic = TwinQ(obs_dim, act_dim, hidden, init_gen).to(self.device)
        self.critic_target = TwinQ(obs_dim, act_dim, hidden).to(self.device)
        self.critic_target.load_state_dict(self.critic.state_dict())
        self.critic_target.requires_grad_(False)
        self.log_alpha, self.actor_opt, self.critic_opt, self.alpha_opt = optimisers(
            self.actor, self.critic, config, self.device
        )
        self.entropy_schedule = TargetEntropySchedule(
            config.entropy, act_dim, self.family.reference_entropy, self.family.max_entropy
        )
        if config.symmetric_start:
            head = self.actor.net[-1]
            assert isinstance(head, torch.nn.Linear)
            with torch.no_grad():
                head.weight.zero_()
                target = float(self.entropy_schedule.target)
                head.bias.copy_(self.family.symmetric_params(target))
        self.buffer = ReplayBuffer(
            config.buffer_size, obs_dim, act_dim, np.random.default_rng(buffer_seq)
        )
        self.scaling = Scaling()
        self.n_updates = 0
        self._actor_params = list(self.actor.parameters())
        self._critic_params = list(self.critic.parameters())
        self._target_params = list(self.critic_target.parameters())

    # ----------------------------------------------------------------------------------- acting
    @property
    def alpha(self) -> Tensor:
        """Current temperature (0-d tensor, detached)."""
        return self.log_alpha.detach().exp()

    def act(self, obs: np.ndarray, deterministic: bool = False) -> np.ndarray:
        """Allocations for scaled observations ``(B, obs_dim)`` -> ``(B, K)`` (or 1-D -> 1-D).

        Stochastic actions are policy samples (drawn from the agent's generator); deterministic
        ones are the family's evaluation action (Dirichlet: the mean). float32, rows on the
        simplex up to float32 rounding.
        """
        obs_t = flat_obs(obs, self.obs_dim, self.device)
        with torch.inference_mode():
            dist = self.actor(obs_t)
            action = dist.deterministic if deterministic else dist.rsample(self.generator)
        return action.cpu().numpy()

    def random_actions(self, n: int) -> np.ndarray:
        """``n`` uniform random allocations (flat Dirichlet), ``(n, K)`` float32, for warm-up."""
        return self.warmup_rng.dirichlet(np.ones(self.act_dim), size=n).astype(np.float32)

    # --------------------------------------------------------------------------------- learning
    def update(self, update_actor: bool = True) -> dict[str, Tensor]:
        """One SAC update from a replay minibatch; returns detached 0-d tensor metrics.

        ``update_actor=False`` updates the critics alone (a burn-in: actor, temperature and
        target-entropy schedule stay as they are; the metrics are still measured).

        Metrics: ``critic_loss``, ``actor_loss``, ``alpha`` (used in this update), ``entropy``
        (batch estimate ``-mean log pi``), ``target_entropy`` (before this update's schedule step),
        ``q_mean``.
        """
        cfg = self.config
        if len(self.buffer) < cfg.batch_size:
            raise RuntimeError(
                f"replay buffer holds {len(self.buffer)} transitions, fewer than the batch size "
                f"{cfg.batch_size}; add warm-up transitions first"
            )
        batch = self.buffer.sample(cfg.batch_size)
        obs, action, reward = (t.to(self.device) for t in (batch.obs, batch.action, batch.reward))
        alpha = self.alpha

        # Critic: y = r + gamma * (1 - terminated) * (min Q'(s', a') - alpha log pi(a'|s')).
        # Truncated transitions bootstrap (the state has a future), terminated ones do not.
        with torch.no_grad():
            if cfg.gamma > 0.0:
                next_obs = batch.next_obs.to(self.device)
                not_done = 1.0 - batch.terminated.to(self.device)
                next_action, next_logp = self.actor(next_obs).rsample_with_log_prob(self.generator)
                q1_next, q2_next = self.critic_target(next_obs, next_action)
                soft_v = torch.minimum(q1_next, q2_next) - alpha * next_logp
                target_q = reward + cfg.gamma * not_done * soft_v
            else:  # contextual bandit: the bootstrap term is exactly zero, skip its cost
                target_q = reward
        q1, q2 = self.critic(obs, action)
        critic_loss = F.mse_loss(q1, target_q) + F.mse_loss(q2, target_q)
        self.critic_opt.zero_grad(set_to_none=True)
        critic_loss.backward()
        self.critic_opt.step()

        # Actor: minimise alpha log pi(a|s) - min Q(s, a) with a reparameterised; gradients only
        # into the actor's parameters (the critic's are not accumulated, not even as a waste).
        with torch.set_grad_enabled(update_actor):
            dist = self.actor(obs)
            new_action, logp = dist.rsample_with_log_prob(self.generator)
            q1_pi, q2_pi = self.critic(obs, new_action)
            actor_loss = (alpha * logp - torch.minimum(q1_pi, q2_pi)).mean()
        logp_detached = logp.detach()
        entropy = -logp_detached.mean()
        target_entropy = self.entropy_schedule.target
        if update_actor:
            grads = torch.autograd.grad(actor_loss, self._actor_params)
            for param, grad in zip(self._actor_params, grads, strict=True):
                param.grad = grad
            self.actor_opt.step()
            # Temperature: gradient of -log_alpha * (log pi + target) is (entropy - target).
            if cfg.learn_alpha:
                alpha_loss = -(self.log_alpha * (logp_detached.mean() + target_entropy))
                self.alpha_opt.zero_grad(set_to_none=True)
                alpha_loss.backward()
                self.alpha_opt.step()
            # The schedule watches the analytic entropy where one exists (far less noisy than a
            # batch of -log pi, so Xu et al.'s std condition can be met); else the batch estimate.
            with torch.no_grad():
                analytic = dist.entropy()
            self.entropy_schedule.update(entropy if analytic is None else analytic.mean())

        with torch.no_grad():  # Polyak: target <- (1 - tau) target + tau online
            torch._foreach_lerp_(self._target_params, self._critic_params, cfg.tau)  # type: ignore[arg-type]
        self.n_updates += 1
        return {
            "critic_loss": critic_loss.detach(),
            "actor_loss": actor_loss.detach(),
            "alpha": alpha,
            "entropy": entropy,
            "target_entropy": target_entropy.detach(),
            "q_mean": q1.detach().mean(),
        }

    # ---------------------------------------------------------------------------- checkpoints
    def state_dict(self, include_buffer: bool = True) -> dict[str, Any]:
        """Everything needed to resume exactly; only tensors, dicts, lists, numbers and strings.

        ``include_buffer=False`` gives a small deployable checkpoint (the replay generator state
        is still saved; resuming from it continues with an empty buffer).
        """
        return {
            "format": CHECKPOINT_FORMAT,
            "obs_dim": self.obs_dim,
            "act_dim": self.act_dim,
            **learner_state(self, include_buffer),
        }

    def load_state_dict(self, state: Mapping[str, Any]) -> None:
        """Restore a ``state_dict``; raises ``ValueError`` if it belongs to another setup."""
        if state.get("format") != CHECKPOINT_FORMAT:
            raise ValueError(
                f"not a SAC checkpoint of format {CHECKPOINT_FORMAT!r}: {state.get('format')!r}"
            )
        for name, mine in (("obs_dim", self.obs_dim), ("act_dim", self.act_dim)):
            if state[name] != mine:
                raise ValueError(f"checkpoint has {name}={state[name]}, this agent has {mine}")
        theirs = state["config"]["policy"]
        if theirs != self.config.policy:
            raise ValueError(f"checkpoint policy {theirs!r} != agent policy {self.config.policy!r}")
        load_learner_state(self, state)

    def save(self, path: str | os.PathLike, include_buffer: bool = True) -> None:
        """``torch.save`` the ``state_dict`` (loadable with ``torch.load(weights_only=True)``)."""
        state = self.state_dict(include_buffer)
        write_file(path, lambda f: torch.save(state, f))

    @classmethod
    def load(cls, path: str | os.PathLike, seed: int | None = None) -> SACAgent:
        """Build an agent from a checkpoint file (its config and sizes) and restore its state.

        Raises:
            FileNotFoundError: if ``path`` does not exist.
            ValueError: if the file is damaged or not a readable SAC checkpoint (it is verified
                as every checkpoint is, ``allocator.checkpoint.verify_checkpoint``).
        """
        state = read_checkpoint(path, CHECKPOINT_FORMAT)
        agent = cls(state["obs_dim"], state["act_dim"], SACConfig.from_dict(state["config"]), seed)
        agent.load_state_dict(state)
        return agent


def optimisers(
    actor: torch.nn.Module, critic: torch.nn.Module, config: SACConfig, device: torch.device
) -> tuple[Tensor, torch.optim.Adam, torch.optim.Adam, torch.optim.Adam]:
    """(log-alpha started at ``initial_alpha``, and the Adam optimisers of the actor, the critic
    and the temperature) of an agent (``SACAgent``, ``allocator.set_sac.SetSACAgent``)."""
    log_alpha = torch.tensor(float(np.log(config.initial_alpha)), device=device, requires_grad=True)
    actor_lr = config.actor_lr if config.actor_lr is not None else config.lr
    alpha_lr = config.alpha_lr if config.alpha_lr is not None else config.lr
    fused = config.fused_adam
    return (
        log_alpha,
        torch.optim.Adam(actor.parameters(), lr=actor_lr, fused=fused),
        torch.optim.Adam(critic.parameters(), lr=config.lr, fused=fused),
        torch.optim.Adam([log_alpha], lr=alpha_lr),
    )


def learner_state(agent: Any, include_buffer: bool) -> dict[str, Any]:
    """What every SAC agent here saves besides its format and sizes (``SACAgent``,
    ``allocator.set_sac.SetSACAgent``): config, networks, optimisers, temperature, entropy
    schedule, random streams, replay and scaling."""
    return {
        "config": agent.config.to_dict(),
        "n_updates": agent.n_updates,
        "actor": agent.actor.state_dict(),
        "critic": agent.critic.state_dict(),
        "critic_target": agent.critic_target.state_dict(),
        "log_alpha": agent.log_alpha.detach().clone(),
        "actor_opt": agent.actor_opt.state_dict(),
        "critic_opt": agent.critic_opt.state_dict(),
        "alpha_opt": agent.alpha_opt.state_dict(),
        "entropy_schedule": agent.entropy_schedule.state_dict(),
        "torch_generator": agent.generator.get_state(),
        "warmup_rng": agent.warmup_rng.bit_generator.state,
        "buffer": agent.buffer.state_dict() if include_buffer else None,
        "buffer_rng": agent.buffer.rng_state_dict(),
        "scaling": agent.scaling.state_dict(),
    }


def load_learner_state(agent: Any, state: Mapping[str, Any]) -> None:
    """Restore what :func:`learner_state` saved (the caller has checked format and sizes)."""
    agent.actor.load_state_dict(state["actor"])
    agent.critic.load_state_dict(state["critic"])
    agent.critic_target.load_state_dict(state["critic_target"])
    with torch.no_grad():
        agent.log_alpha.copy_(state["log_alpha"])
    agent.actor_opt.load_state_dict(state["actor_opt"])
    agent.critic_opt.load_state_dict(state["critic_opt"])
    agent.alpha_opt.load_state_dict(state["alpha_opt"])
    agent.entropy_schedule.load_state_dict(state["entropy_schedule"])
    agent.generator.set_state(state["torch_generator"])
    agent.warmup_rng.bit_generator.state = state["warmup_rng"]
    if state["buffer"] is not None:
        agent.buffer.load_state_dict(state["buffer"])
    agent.buffer.rng.bit_generator.state = state["buffer_rng"]
    agent.scaling = Scaling.from_state_dict(state["scaling"])
    agent.n_updates = state["n_updates"]


def _torch_seed(seq: np.random.SeedSequence) -> int:
    """A 63-bit torch seed from a numpy ``SeedSequence``."""
    return int(seq.generate_state(1, np.uint64)[0] >> np.uint64(1))
