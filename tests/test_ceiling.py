"""scripts/rollout_ceiling.py: the clairvoyant rollout planner never does worse than the oracle."""

from __future__ import annotations

import numpy as np
import pytest
from script_modules import load_script

from baselines.harness import evaluate


@pytest.fixture(scope="module")
def ceiling():
    return load_script("rollout_ceiling")


def test_rollout_is_never_worse_than_the_oracle_episode_by_episode(ceiling):
    """Rollout over a base policy on a deterministic problem (the future is fixed by the seeds)
    cannot lose to the base policy (Bertsekas' cost improvement): a broken copy of the simulator
    or its noise streams would break this."""
    planner = ceiling.plan(3, 200.0, episodes=6, candidates=4, seed=5, concentration=5.0)
    oracle = evaluate(["oracle"], 3, 200.0, 6, 5).metrics["oracle"].missions
    assert planner.shape == (6,)
    assert np.all(planner >= oracle), (planner, oracle)


def test_bad_arguments_are_rejected(ceiling, capsys):
    with pytest.raises(SystemExit):
        ceiling.main(["--candidates", "1"])
    assert "--candidates" in capsys.readouterr().err
