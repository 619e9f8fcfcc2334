"""The defaults against PettingZoo's own test utilities (issue 28): what a user of another MARL
library runs first, on the envs as constructed with no options.

v1's default ``agent_death="mask"`` keeps every UAV in ``env.agents`` all episode, so episodes in
which UAVs go down and come back pass ``parallel_api_test`` and ``api_test``; ``"remove"`` revives
agents, outside PettingZoo's contract, and stays an option. Elsewhere: v0's defaults through
``parallel_api_test``, ``parallel_seed_test``, ``api_test``, ``state_test``, ``render_test`` and
``max_cycles_test`` in ``tests/test_uav_fleet_env.py``; explicit ``"mask"`` on short busy episodes
of every scenario, and ``"remove"`` where no UAV comes back, in ``tests/test_uav_fleet_v1.py``.
Both name the episode length ``max_cycles``, so ``max_cycles_test`` drives v1 too.
"""

from __future__ import annotations

import numpy as np
import pytest
from pettingzoo.test import (
    api_test,
    max_cycles_test,
    parallel_api_test,
    parallel_seed_test,
    render_test,
    seed_test,
    state_test,
)

from uav_fleet_env import uav_fleet_v0, uav_fleet_v1

# The call, and the same with the mode spelled out.
V1_CASES = {
    "default": {"scenario": "maintenance", "n_uavs": 8},
    "explicit-mask": {"scenario": "maintenance", "n_uavs": 8, "agent_death": "mask"},
}


def _count_returns(par_env) -> list[str]:
    """UAVs back from the hangar in the steps of ``par_env``, recorded as they happen."""
    returned: list[str] = []
    step = par_env.step

    def counting_step(actions):  # an instance attribute: the env itself is still what is tested
        out = step(actions)
        returned.extend(a for a, info in out[4].items() if info["returned"])
        return out

    par_env.step = counting_step
    return returned


@pytest.mark.parametrize("kwargs", V1_CASES.values(), ids=V1_CASES.keys())
def test_v1_parallel_api_test_with_uavs_coming_back(kwargs):
    env = uav_fleet_v1.parallel_env(**kwargs)
    returned = _count_returns(env)
    parallel_api_test(env, num_cycles=1000)
    # The old default failed on exactly these returns ("agent cannot be revived once dead").
    assert returned, "no UAV came back: the test would not test availability"


@pytest.mark.parametrize("kwargs", V1_CASES.values(), ids=V1_CASES.keys())
def test_v1_aec_api_test_with_uavs_coming_back(kwargs):
    env = uav_fleet_v1.env(**kwargs)
    returned = _count_returns(env.unwrapped)  # the ParallelEnv under parallel_to_aec
    api_test(env, num_cycles=1000)
    assert returned, "no UAV came back: the test would not test availability"


def test_v1_seed_and_state_tests_on_the_defaults():
    parallel_seed_test(uav_fleet_v1.parallel_env)
    seed_test(uav_fleet_v1.env)
    state_test(uav_fleet_v1.env(), uav_fleet_v1.parallel_env())


def test_v1_render_test_on_the_defaults(capsys):
    render_test(lambda render_mode=None: uav_fleet_v1.env(render_mode=render_mode))
    assert "status" in capsys.readouterr().out  # human mode printed the health table


def test_v1_max_cycles_test_on_the_defaults():
    max_cycles_test(uav_fleet_v1)


def test_v0_aec_seed_test_on_the_defaults():
    seed_test(uav_fleet_v0.env)


def test_remove_still_revives_agents_outside_the_contract():
    """The option is kept: a UAV that goes down leaves ``env.agents`` and rejoins when back,
    which PettingZoo's own test refuses."""
    env = uav_fleet_v1.parallel_env(**V1_CASES["default"], agent_death="remove")
    env.reset(seed=0)
    rng = np.random.default_rng(0)
    gone: set[str] = set()
    revived: set[str] = set()
    while env.agents:
        before = set(env.agents)
        env.step({a: np.array([rng.random(), float(rng.random() < 0.1)]) for a in env.agents})
        now = set(env.agents)
        revived |= (now - before) & gone
        if now:  # (not the team's end)
            gone |= before - now
    assert revived, "no UAV came back under agent_death='remove'"
    with pytest.raises(AssertionError, match="agent cannot be revived once dead"):
        parallel_api_test(uav_fleet_v1.parallel_env(**V1_CASES["default"], agent_death="remove"))
