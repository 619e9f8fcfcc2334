"""A trained allocator as it is shipped: its actor network and the scaling of its observations,
acting deterministically. No critics, target networks, optimisers, temperatures, entropy
schedule or replay buffer: what evaluating and deploying a policy needs, and nothing else
(``allocator.checkpoint.load_actor`` builds one from a ``best.pt``, a pretrained allocator or a
run's ``last.pt``; ``load_policy`` builds the whole training agent, for its critics)."""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import numpy as np
import torch

from allocator.distributions import make_policy_family
from allocator.networks import Actor
from allocator.sac import CHECKPOINT_FORMAT as MLP_FORMAT
from allocator.sac import MAX_PARAMETERS, SACConfig, check_network_size, flat_obs
from allocator.scaling import Scaling
from allocator.set_policy import SetActor
from allocator.set_sac import (
    DEFAULT_SET_HIDDEN,
    check_maintenance,
    evaluation_action,
    set_obs,
    set_parameter_count,
    split,
)


class ShippedActor:
    """The actor of a saved agent (its ``state_dict`` or the slim one of a policy checkpoint):
    ``kind`` "mlp" (``obs_dim``, ``act_dim``) or "set" (``uav_dim``, ``n_max``,
    ``maintenance``), its ``config`` and ``scaling``; :meth:`act` is the agents' deterministic
    action, bit for bit."""

    def __init__(self, agent_format: str, saved: Mapping[str, Any]) -> None:
        self.config = config = SACConfig.from_dict(saved["config"])
        self.device = torch.device("cpu")
        # a fixed generator: building the network must not draw from torch's global one
        gen = torch.Generator().manual_seed(0)
        if agent_format == MLP_FORMAT:
            self.kind = "mlp"
            self.obs_dim, self.act_dim = int(saved["obs_dim"]), int(saved["act_dim"])
            check_network_size(self.obs_dim, self.act_dim, config)  # before building anything
            family = make_policy_family(config.policy, self.act_dim)
            hidden = config.hidden_for(self.act_dim)
            with torch.random.fork_rng(devices=[]):  # nn.Linear draws from the global one
                actor: Actor | SetActor = Actor(self.obs_dim, family, hidden, gen)
        else:
            self.kind = "set"
            self.uav_dim, self.n_max = int(saved["uav_dim"]), int(saved["n_max"])
            self.maintenance = check_maintenance(saved["maintenance"])
            set_hidden = (
                config.hidden_sizes if config.hidden_sizes is not None else DEFAULT_SET_HIDDEN
            )
            hybrid = self.maintenance is not None
            n = set_parameter_count(self.uav_dim - 1, set_hidden, config.policy, hybrid)
            if n > MAX_PARAMETERS:
                raise ValueError(
                    f"set networks of hidden_sizes={list(set_hidden)} would have {n:.3g} "
                    f"parameters, more than the {MAX_PARAMETERS:.0e} allowed"
                )
            with torch.random.fork_rng(devices=[]):
                actor = SetActor(self.uav_dim - 1, set_hidden, gen, config.policy, hybrid)
        actor.load_state_dict(saved["actor"])
        self.actor = actor.requires_grad_(False)
        self.scaling = Scaling.from_state_dict(saved["scaling"])
        self.n_updates = int(saved["n_updates"])

    def act(self, obs: np.ndarray, deterministic: bool = True) -> np.ndarray:
        """The agent's deterministic action for scaled observations (``(B, obs_dim)`` -> ``(B,
        K)``; set: ``(B, N, uav_dim)`` -> ``(B, N)``, with maintenance ``(B, 2 N)``)."""
        if not deterministic:
            raise ValueError(
                "a shipped allocator acts deterministically (its evaluation action); sampling "
                "needs the training agent (allocator.checkpoint.load_policy)"
            )
        with torch.inference_mode():
            if self.kind == "mlp":
                obs_t = flat_obs(obs, self.obs_dim, self.device)
                return self.actor(obs_t).deterministic.cpu().numpy()
            assert isinstance(self.actor, SetActor)
            features, mask = split(set_obs(obs, self.uav_dim, self.device))
            hybrid = self.maintenance is not None
            return evaluation_action(self.actor, features, mask, hybrid).cpu().numpy()
