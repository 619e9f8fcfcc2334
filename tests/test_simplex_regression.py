"""Simplex regression env, its batched core, the experiment and its notebook (issue 5)."""

from __future__ import annotations

import json
from collections import Counter
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env
from notebook_runner import run_notebook

from uav_fleet_env.simplex_regression import (
    SimplexBox,
    SimplexRegressionEnv,
    mean_abs_error,
    sample_questions,
    uniform_answer_mae,
)

REPO = Path(__file__).resolve().parents[1]


@pytest.mark.parametrize("k", (2, 4, 9))
@pytest.mark.parametrize("episode_length", (1, 3))
def test_check_env_passes(k, episode_length):
    check_env(SimplexRegressionEnv(k, episode_length), skip_render_check=True)


@pytest.mark.parametrize("k", (2, 4, 9))
def test_reward_is_exactly_zero_for_the_answer_and_negative_otherwise(k):
    env = SimplexRegressionEnv(k)
    rng = np.random.default_rng(10_000)  # a stream unrelated to the env seeds 0..19 below
    for seed in range(20):
        _, info = env.reset(seed=seed)
        answer = np.sort(info["simplex"])
        _, reward, terminated, truncated, step_info = env.step(answer)
        assert reward == 0.0 and np.copysign(1.0, reward) == 1.0  # +0.0, not -0.0
        assert terminated and not truncated
        np.testing.assert_array_equal(step_info["answer"], answer)
        _, info = env.reset(seed=seed)
        wrong = rng.dirichlet(np.ones(k))
        assert not np.array_equal(wrong, np.sort(info["simplex"]))
        _, reward, _, _, step_info = env.step(wrong)
        assert reward < 0.0
        assert reward == pytest.approx(-np.mean(np.abs(wrong - np.sort(info["simplex"]))))


@pytest.mark.parametrize("k", (2, 4, 9))
def test_observation_is_a_sub_multiset_of_the_hidden_simplex_in_order(k):
    env = SimplexRegressionEnv(k, episode_length=5)
    obs, info = env.reset(seed=1)
    for _ in range(5):
        x = info["simplex"]
        assert obs.shape == (k - 1,) and obs in env.observation_space
        assert x.sum() == pytest.approx(1.0) and np.all(x >= 0)
        expected = np.delete(x, info["missing_index"])
        np.testing.assert_array_equal(obs, expected)  # order kept
        assert not (Counter(obs.tolist()) - Counter(x.tolist()))  # a sub-multiset
        obs, _, _, _, info = env.step(np.full(k, 1.0 / k))


def test_episode_length_and_seeding():
    env = SimplexRegressionEnv(4, episode_length=3)
    env.reset(seed=0)
    flags = [env.step(np.full(4, 0.25))[2] for _ in range(3)]
    assert flags == [False, False, True]
    with pytest.raises(RuntimeError, match="reset"):
        env.step(np.full(4, 0.25))
    a, _ = SimplexRegressionEnv(4).reset(seed=42)
    b, _ = SimplexRegressionEnv(4).reset(seed=42)
    c, _ = SimplexRegressionEnv(4).reset(seed=43)
    np.testing.assert_array_equal(a, b)
    assert not np.array_equal(a, c)


@pytest.mark.parametrize(
    "action,match",
    [
        (np.array([np.nan, 0.5, 0.25, 0.25]), "NaN"),
        (np.array([-0.1, 0.6, 0.25, 0.25]), "negative"),
        (np.array([0.5, 0.5, 0.5, 0.5]), "not on the simplex"),
        (np.array([0.5, 0.5]), "4 entries"),
    ],
)
def test_invalid_actions_raise(action, match):
    env = SimplexRegressionEnv(4)
    env.reset(seed=0)
    with pytest.raises(ValueError, match=match):
        env.step(action)


def test_actions_within_tolerance_are_accepted():
    env = SimplexRegressionEnv(4)
    env.reset(seed=0)
    env.step(np.array([0.25, 0.25, 0.25, 0.25 + 5e-6], np.float32))


@pytest.mark.parametrize("k", (1, 0, 2.5, float("nan"), float("inf")))
def test_bad_k_raises(k):
    with pytest.raises(ValueError, match=r"K >= 2, got k="):
        SimplexRegressionEnv(k)


@pytest.mark.parametrize("k", (True, "4", None))
def test_a_k_that_is_no_number_is_a_type_error_naming_k(k):
    with pytest.raises(TypeError, match=r"K >= 2, got k="):
        SimplexRegressionEnv(k)


def test_simplex_box_samples_are_contained_and_box_points_off_simplex_are_not():
    space = SimplexBox(5, seed=0)
    for _ in range(20):
        assert space.contains(space.sample())
    assert not space.contains(np.full(5, 0.5, np.float32))
    assert isinstance(space, gym.spaces.Box)


def test_batched_core_matches_the_env():
    rng = np.random.default_rng(3)
    obs, simplex, missing = sample_questions(rng, 1000, 4)
    assert obs.shape == (1000, 3) and simplex.shape == (1000, 4) and missing.shape == (1000,)
    np.testing.assert_allclose(simplex.sum(-1), 1.0)
    np.testing.assert_allclose(obs.sum(-1) + simplex[np.arange(1000), missing], 1.0)
    assert set(np.unique(missing)) == {0, 1, 2, 3}
    assert np.all(mean_abs_error(np.sort(simplex, -1), simplex) == 0)
    # The uniform answer's MAE for K = 4 (flat Dirichlet order statistics): ~0.158.
    assert uniform_answer_mae(np.random.default_rng(0), 4) == pytest.approx(0.158, abs=0.003)


def test_registered_entry_point_imports():
    from importlib import import_module

    module = import_module("uav_fleet_env.simplex_regression")
    assert module.SimplexRegressionEnv is SimplexRegressionEnv


def test_gymnasium_make_on_the_registered_id():
    """``gymnasium.make("uav_fleet/SimplexRegression-v0")``, as the env's docstring says."""
    import uav_fleet_env  # noqa: F401  (registers the ids)

    env = gym.make("uav_fleet/SimplexRegression-v0", k=5, episode_length=2)
    assert isinstance(env.unwrapped, SimplexRegressionEnv)
    assert env.spec is not None and env.spec.id == "uav_fleet/SimplexRegression-v0"
    assert env.observation_space.shape == (4,) and env.action_space.shape == (5,)
    obs, info = env.reset(seed=3)
    direct, _ = SimplexRegressionEnv(5, episode_length=2).reset(seed=3)
    np.testing.assert_array_equal(obs, direct)  # the same env behind the registry
    _, reward, terminated, truncated, _ = env.step(np.sort(info["simplex"]))
    assert (reward, terminated, truncated) == (0.0, False, False)
    assert env.step(np.full(5, 0.2))[2]  # the second question ends the episode
    default = gym.make("uav_fleet/SimplexRegression-v0")
    assert default.action_space.shape == (4,)  # the paper's K = 4


# ------------------------------------------------------------------------------ learning
def test_short_training_run_beats_the_uniform_answer():
    from allocator.experiments.simplex_regression import RunSettings, RunSpec, run_one

    settings = RunSettings(
        updates=400, warmup=256, eval_every=100, n_eval=512, hidden_sizes=(64, 64), batch_size=64
    )
    result = run_one(RunSpec("dirichlet", 3e-3, seed=0, settings=settings))
    uniform = uniform_answer_mae(np.random.default_rng(0), 4)
    assert result["final_mae"] < 0.75 * uniform


TINY = ["--quick", "--seeds", "2", "--updates", "60", "--lrs", "0.01", "0.03", "--workers", "2"]


@pytest.fixture(scope="module")
def tiny_results(tmp_path_factory):
    from allocator.experiments.simplex_regression import main

    out = tmp_path_factory.mktemp("simplex") / "results"
    main(["--out", str(out), *TINY])
    return out


def test_experiment_writes_csvs_summary_and_figure(tiny_results):
    summary = json.loads((tiny_results / "summary.json").read_text())
    assert len(list((tiny_results / "runs").glob("*.csv"))) == 3 * 2 * 2
    assert (tiny_results / "figure2.png").stat().st_size > 0
    assert {(r["policy"], r["lr"]) for r in summary["table"]} == {
        (p, lr) for p in ("dirichlet", "gaussian-softmax", "logistic-normal") for lr in (0.01, 0.03)
    }
    assert all(r["n_seeds"] == 2 for r in summary["table"])
    assert [r["lr"] for r in summary["ratio_gaussian_softmax_over_dirichlet"]] == [0.01, 0.03]
    assert summary["command"].startswith("python -m allocator.experiments.simplex_regression")


def test_experiment_refuses_to_overwrite(tiny_results):
    from allocator.experiments.simplex_regression import main

    with pytest.raises(SystemExit, match="--overwrite"):
        main(["--out", str(tiny_results), *TINY])


def test_experiment_is_reproducible(tiny_results, tmp_path):
    from allocator.experiments.simplex_regression import main

    main(["--out", str(tmp_path), "--overwrite", *TINY])
    for csv_path in (tiny_results / "runs").glob("*.csv"):
        mine = [line.split(",")[:-1] for line in csv_path.read_text().splitlines()]  # no wall_s
        theirs = [line.split(",")[:-1] for line in (tmp_path / "runs" / csv_path.name).open()]
        assert mine == [[c.strip() for c in row] for row in theirs]


def test_the_committed_results_hold_every_run_the_notebook_plots():
    """results/simplex/ as a clone has it: the summary and one CSV per run, whose last row is
    the run's final MAE in the summary (so the CSVs are the runs the summary reports)."""
    from allocator.experiments.simplex_regression import RUNS_DIR, RunSpec, read_csv

    results = REPO / "results" / "simplex"
    summary = json.loads((results / "summary.json").read_text())
    assert len(summary["runs"]) == len(summary["policies"]) * len(summary["lrs"]) * len(
        summary["seeds"]
    )
    for run in summary["runs"]:
        path = results / RUNS_DIR / f"{RunSpec(run['policy'], run['lr'], run['seed']).name}.csv"
        assert path.is_file(), f"{path.relative_to(REPO)} is missing"
        curve = read_csv(path)
        assert curve["update"][-1] == summary["settings"]["updates"]
        assert curve["eval_mae"][-1] == run["final_mae"], path.name


@pytest.mark.notebook
def test_notebook_executes_on_the_committed_results(monkeypatch):
    """The notebook as a new user runs it: no SIMPLEX_RESULTS, the committed results/simplex/."""
    monkeypatch.delenv("SIMPLEX_RESULTS", raising=False)
    notebook = REPO / "notebooks" / "simplex_regression.ipynb"
    outputs = run_notebook(notebook, {}, timeout=120)
    assert any("image/png" in o.get("data", {}) for o in outputs), "the plot must be shown"
    assert any("--out results/simplex/" in str(o) for o in outputs), "the command must be shown"


@pytest.mark.notebook
def test_notebook_executes_on_a_tiny_run(tiny_results):
    notebook = REPO / "notebooks" / "simplex_regression.ipynb"
    outputs = run_notebook(notebook, {"SIMPLEX_RESULTS": str(tiny_results)}, timeout=120)
    assert any("image/png" in o.get("data", {}) for o in outputs), "the plot must be shown"
    assert any("gaussian-softmax" in str(o) for o in outputs), "the table must be shown"
