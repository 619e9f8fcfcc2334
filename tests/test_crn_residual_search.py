"""scripts/crn_residual_search.py: starts exactly at its prior, is seeded, refuses bad input."""

from __future__ import annotations

import json

import numpy as np
import pytest
from policy_checks import assert_flies_exactly
from script_modules import load_script

from baselines.registry import make_policy


@pytest.fixture(scope="module")
def crn():
    return load_script("crn_residual_search")


def test_a_zero_output_layer_flies_exactly_wear_aware_tuned(crn):
    theta = np.random.default_rng(0).normal(size=crn.n_params(4))
    theta[-4:] = 0.0  # the output weights: every logit 0, the uniform residual
    zero = crn.SharedResidual(3, theta, 4)
    assert_flies_exactly(zero, make_policy("wear_aware_tuned"), 3, unlike=make_policy("wear_aware"))


def test_same_seed_same_search(crn, tmp_path):
    args = ["--n-uavs-list", "3", "--iters", "2", "--pairs", "2", "--episodes", "20",
            "--sigma", "2", "--hidden", "3", "--eval-seeds", "0",
            "--eval-episodes", "6"]  # fmt: skip
    docs = []
    for name in ("a.json", "b.json"):
        assert crn.main([*args, "--out", str(tmp_path / name)]) == 0
        docs.append(json.loads((tmp_path / name).read_text()))
    assert docs[0]["fleets"] == docs[1]["fleets"]
    assert docs[0]["fleets"][0]["theta"][-3:] != [0.0, 0.0, 0.0]  # the search moved
    with pytest.raises(SystemExit):  # an existing file is not replaced silently
        crn.main([*args, "--out", str(tmp_path / "a.json")])


@pytest.mark.parametrize(
    ("extra", "message"),
    [
        (["--sigma", "0"], "--sigma"),
        (["--iters", "0"], "--iters"),
        (["--seed", "1000"], "--seed"),
        (["--eval-seeds", "10000"], "--eval-seeds"),
        (["--sigma", "nan"], "--sigma"),
        (["--n-uavs-list", "0"], "--n-uavs-list"),
    ],
)
def test_bad_arguments_are_rejected(crn, tmp_path, capsys, extra, message):
    with pytest.raises(SystemExit):
        crn.main(["--out", str(tmp_path / "x.json"), *extra])
    assert message in capsys.readouterr().err


def test_theta_of_the_wrong_size_is_refused(crn):
    with pytest.raises(ValueError, match="theta must have"):
        crn.SharedResidual(3, np.zeros(5), 4)
