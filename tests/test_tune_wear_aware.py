"""scripts/tune_wear_aware.py: the grid search picks the maximin pair and stays off seed 0."""

from __future__ import annotations

import json

import pytest
from script_modules import load_script


@pytest.fixture(scope="module")
def tuner():
    return load_script("tune_wear_aware")


def test_pick_is_the_pair_with_the_largest_smallest_gain(tuner, tmp_path):
    out = tmp_path / "tuning.json"
    args = ["--n-uavs-list", "2", "3", "--lookahead-weights", "0.3", "0.6", "--sharpness", "1",
            "1.5", "--episodes", "30", "--seed", "5", "--out", str(out)]  # fmt: skip
    assert tuner.main(args) == 0
    doc = json.loads(out.read_text())
    assert len(doc["grid"]) == 2 * 4 and doc["seed"] == 5
    by_pair: dict[tuple[float, float], list[float]] = {}
    for row in doc["grid"]:
        by_pair.setdefault((row["lookahead_weight"], row["sharpness"]), []).append(row["diff_mean"])
        if (row["lookahead_weight"], row["sharpness"]) == (0.3, 1.0):  # wear_aware itself
            assert row["diff_mean"] == 0.0
    pick = doc["pick"]
    assert pick["smallest_gain"] == max(min(v) for v in by_pair.values())
    assert min(by_pair[(pick["lookahead_weight"], pick["sharpness"])]) == pick["smallest_gain"]
    with pytest.raises(SystemExit):  # an existing file is not replaced silently
        tuner.main(args)


@pytest.mark.parametrize(
    ("extra", "message"),
    [(["--seed", "0"], "seed 0"), (["--sharpness", "0"], "sharpness"),
     (["--lookahead-weights", "1.5"], "lookahead_weight"), (["--episodes", "1"], "episodes"),
     (["--sharpness", "1", "nan"], "sharpness"), (["--n-uavs-list", "0"], "--n-uavs-list"),
     (["--sharpness", "1", "1"], "twice")],
)  # fmt: skip
def test_bad_arguments_are_rejected(tuner, tmp_path, capsys, extra, message):
    with pytest.raises(SystemExit):
        tuner.main(["--out", str(tmp_path / "t.json"), *extra])
    assert message in capsys.readouterr().err
