"""Step-by-step comparison of two policies on the same fleets."""

from __future__ import annotations

import numpy as np

from baselines.policy import Policy
from uav_fleet_env.core import FleetSimulator, MissionParams, episode_seeds
from uav_fleet_env.observation import fleet_observation


def assert_flies_exactly(
    policy: Policy, reference: Policy, n_uavs: int, *, unlike: Policy, seed: int = 3
) -> None:
    """``policy`` allocates what ``reference`` does before every mission of 4 episodes, while
    ``unlike`` (a policy the reference must not be mistaken for) allocates visibly otherwise."""
    sim = FleetSimulator(n_uavs, mission=MissionParams(max_distance=200.0))
    sim.reset(episode_seeds(seed, 4))
    for p in (policy, reference, unlike):
        p.reset(4, n_uavs)
    gap = 0.0
    for _ in range(60):
        obs = fleet_observation(sim, privileged=False)
        expected = reference.act(obs)
        np.testing.assert_allclose(policy.act(obs), expected, rtol=0, atol=1e-6)
        gap = max(gap, float(np.abs(unlike.act(obs) - expected).max()))
        sim.step(expected)
    assert gap > 1e-3, f"{reference.name} and {unlike.name} allocate alike: the check is void"
