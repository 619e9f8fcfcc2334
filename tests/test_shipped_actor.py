"""A shipped policy loads as what it is (issue 26): ``load_actor`` builds the actor and its
scaling only, and acts bit for bit as the whole training agent ``load_policy`` builds."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import torch

from allocator.checkpoint import load_actor, load_policy
from allocator.policy import AllocatorPolicy
from allocator.shipped import ShippedActor

PRETRAINED = sorted((Path(__file__).resolve().parents[1] / "allocator" / "pretrained").glob("*.pt"))


@pytest.mark.parametrize("path", PRETRAINED, ids=[p.stem for p in PRETRAINED])
def test_the_shipped_actor_acts_as_the_training_agent(path):
    actor, features, cfg = load_actor(path)
    agent, features2, cfg2 = load_policy(path)
    assert isinstance(actor, ShippedActor) and features == features2 and cfg == cfg2
    assert actor.kind == agent.kind
    rng = np.random.default_rng(0)
    if actor.kind == "mlp":
        obs = rng.random((64, actor.obs_dim)).astype(np.float32)
    else:
        n = features.n_uavs
        obs = rng.random((64, n, actor.uav_dim)).astype(np.float32)
        obs[..., -1] = rng.random((64, n)) > 0.2  # the up flags
        obs[:, 0, -1] = 1.0
    np.testing.assert_array_equal(actor.act(obs), agent.act(obs, deterministic=True))
    # nothing of training: no critics, optimisers or replay buffer
    assert not any(hasattr(actor, k) for k in ("critic", "critic_target", "buffer", "actor_opt"))


def test_the_shipped_actor_draws_nothing_from_torchs_global_generator():
    before = torch.get_rng_state()
    load_actor(PRETRAINED[0])
    assert torch.equal(before, torch.get_rng_state())


def test_the_shipped_actor_refuses_to_sample_and_policies_load_it():
    actor, _, _ = load_actor(PRETRAINED[0])
    with pytest.raises(ValueError, match="acts deterministically"):
        actor.act(np.zeros((1, actor.obs_dim), np.float32), deterministic=False)
    policy = AllocatorPolicy.from_pretrained("uav_fleet_v0-n4")
    assert isinstance(policy.agent, ShippedActor)
