"""allocator.env.AllocatorEnv: the batched fleet seen through the allocator's features."""

from __future__ import annotations

import numpy as np
import pytest

from allocator.env import AllocatorEnv
from allocator.features import FeatureConfig


def make(kind: str, action: str = "direct", num_envs: int = 4, max_cycles: int = 30):
    root = np.random.SeedSequence(11)
    features = FeatureConfig(n_uavs=3, max_distance=200.0, kind=kind, action=action)
    return AllocatorEnv(features, num_envs, max_cycles, lambda n: root.spawn(n))


@pytest.mark.parametrize(
    "kind, action",
    [("state", "direct"), ("wear_rate", "direct"), ("prognostic", "direct"),
     ("prognostic", "residual")],
)  # fmt: skip
def test_observe_is_idempotent_and_steps_give_final_and_next_observations(kind, action):
    """A second observe() changes nothing (the trainer observes again after a reset and after a
    resume); an ended slot's final features are the mission's, its next ones a new episode's."""
    env = make(kind, action)
    first = env.reset()
    np.testing.assert_array_equal(first, env.observe())
    rng = np.random.default_rng(0)
    ended_somewhere = False
    for _ in range(60):
        action_ = rng.dirichlet(np.ones(3), size=env.num_envs).astype(np.float32)
        t = env.step(action_)
        np.testing.assert_array_equal(t.obs, env.observe())
        np.testing.assert_array_equal(t.ended, np.flatnonzero(t.terminated | t.truncated))
        going_on = np.setdiff1d(np.arange(env.num_envs), t.ended)
        np.testing.assert_array_equal(t.final_obs[going_on], t.obs[going_on])
        if t.ended.size:
            ended_somewhere = True
            assert (env.fleets.sim.missions_flown[t.ended] == 0).all()  # new episodes
            assert t.missions.shape == t.ended.shape and (t.missions >= 0).all()
    assert ended_somewhere


def test_episode_seeds_come_from_the_caller_in_order():
    """Slot j's first episode is the j-th seed handed out, and each reset asks for as many
    seeds as slots ended: the trainer's single stream of training episodes."""
    given: list[np.random.SeedSequence] = []
    root = np.random.SeedSequence(3)

    def next_seeds(n: int) -> list[np.random.SeedSequence]:
        seeds = root.spawn(n)
        given.extend(seeds)
        return seeds

    env = AllocatorEnv(
        FeatureConfig(n_uavs=2, max_distance=200.0, kind="state", action="direct"), 3, 5, next_seeds
    )
    env.reset()
    assert len(given) == 3
    ended = 0
    for _ in range(12):
        ended += env.step(np.full((3, 2), 0.5, np.float32)).ended.size
    assert len(given) == 3 + ended and ended >= 6  # max_cycles 5: every slot ended twice
