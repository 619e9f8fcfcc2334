"""The paired harness, its statistics and its command line."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

import baselines.evaluate as evaluate_cli
from baselines.harness import evaluate, trace_episode
from baselines.plots import save_all
from baselines.policy import Policy, StatePolicy
from baselines.registry import make_policy
from baselines.stats import mean_ci, paired_ci, t_quantile
from uav_fleet_env import uav_fleet_v0
from uav_fleet_env.core import episode_seeds

# ------------------------------------------------------------------------------------------------
# statistics


def test_mean_ci_known_case():
    """1..10: mean 5.5, s = 3.0277, t(0.975, 9) = 2.262157 -> 5.5 ± 2.16585."""
    s = mean_ci(np.arange(1, 11))
    assert s.n == 10
    assert s.mean == 5.5
    assert s.std == pytest.approx(3.0276503540974917)
    assert s.ci95 == pytest.approx((3.334149, 7.665851), abs=1e-6)


@pytest.mark.parametrize(
    ("q", "df", "value"),
    [
        (0.975, 1, 12.706204736),
        (0.975, 2, 4.302652730),
        (0.975, 9, 2.262157163),
        (0.975, 30, 2.042272456),
        (0.975, 999, 1.962341461),
        (0.995, 4, 4.604094871),
        (0.025, 9, -2.262157163),
    ],
)
def test_t_quantile_matches_tables(q, df, value):
    assert t_quantile(q, df) == pytest.approx(value, rel=1e-8)


def test_t_quantile_matches_scipy_everywhere():
    stats = pytest.importorskip("scipy.stats")
    for df in [*range(1, 60), 127, 500, 4999]:
        for q in (0.51, 0.8, 0.95, 0.975, 0.999):
            assert t_quantile(q, df) == pytest.approx(stats.t.ppf(q, df), rel=1e-9)


def test_t_interval_covers_at_its_level():
    """Monte Carlo: 95 % intervals of 4000 normal samples of size 8 cover the mean ~95 %."""
    x = np.random.default_rng(0).normal(3.0, 2.0, (4000, 8))
    cover = np.mean([lo <= 3.0 <= hi for lo, hi in (mean_ci(row).ci95 for row in x)])
    assert abs(cover - 0.95) < 0.015


def test_paired_ci_and_degenerate_cases():
    d = paired_ci([3.0, 5.0, 9.0], [2.0, 4.0, 8.0])
    assert d.mean == 1.0 and d.ci95 == (1.0, 1.0)
    one = mean_ci([4.0])
    assert one.mean == 4.0 and math.isnan(one.ci95[0])
    with pytest.raises(ValueError, match="shape"):
        paired_ci([1, 2], [1, 2, 3])
    with pytest.raises(ValueError, match="NaN"):
        mean_ci([1.0, float("nan")])
    with pytest.raises(ValueError, match="df"):
        t_quantile(0.9, 0)


# ------------------------------------------------------------------------------------------------
# harness


def metrics_equal(a, b) -> bool:
    fields = ("missions", "failed", "distance", "failed_uav", "failed_component")
    return all(np.array_equal(getattr(a, f), getattr(b, f)) for f in fields)


def test_same_seed_same_results_and_other_seed_differs():
    names = ["equal", "wear_aware", "oracle"]
    r1 = evaluate(names, 3, 200.0, episodes=40, seed=7)
    r2 = evaluate(names, 3, 200.0, episodes=40, seed=7)
    r3 = evaluate(names, 3, 200.0, episodes=40, seed=8)
    for n in names:
        assert metrics_equal(r1.metrics[n], r2.metrics[n])
        assert not metrics_equal(r1.metrics[n], r3.metrics[n])
    assert r1.results_records() == r2.results_records()


def test_batch_size_does_not_change_results():
    names = ["proportional", "wear_aware", "oracle"]
    a = evaluate(names, 4, 100.0, episodes=25, seed=2, batch_size=25)
    b = evaluate(names, 4, 100.0, episodes=25, seed=2, batch_size=4)
    for n in names:
        assert metrics_equal(a.metrics[n], b.metrics[n])


def test_harness_episode_equals_the_pettingzoo_env_episode():
    """Common random numbers: episode j of the harness is env.reset(seed=episode_seeds[j])."""
    seeds = episode_seeds(4, 6)
    r = evaluate(["equal"], 3, 200.0, episodes=6, seed=4)
    env = uav_fleet_v0.parallel_env(n_uavs=3, max_distance=200.0)
    for j in (0, 5):
        env.reset(seed=seeds[j])
        steps, done = 0, False
        while not done:
            _, _, terms, truncs, _ = env.step({a: [1.0] for a in env.agents})
            steps += 1
            done = any(terms.values()) or any(truncs.values())
        assert steps == r.metrics["equal"].missions_paper[j]


def test_metrics_are_consistent():
    r = evaluate(["equal", "oracle"], 4, 200.0, episodes=30, seed=0)
    for m in r.metrics.values():
        assert m.failed.all()
        assert np.array_equal(m.missions_paper, m.missions + 1)
        assert (m.distance > 0).all() and (m.failed_component >= 0).all()
    assert r.failure_shares("equal").sum() == pytest.approx(1.0)
    d = r.paired("oracle", "equal")
    assert d.mean == pytest.approx(
        r.metrics["oracle"].missions.mean() - r.metrics["equal"].missions.mean()
    )


def test_truncation_at_max_cycles():
    r = evaluate(["equal"], 4, 200.0, episodes=5, seed=0, max_cycles=3)
    m = r.metrics["equal"]
    assert (m.missions == 3).all() and m.truncated.all()
    assert (m.missions_paper == 3).all() and (m.failed_component == -1).all()
    assert r.results_records()[0]["truncated"] == 5


def test_records_have_the_promised_fields_and_every_pair():
    names = ["equal", "proportional", "oracle"]
    r = evaluate(names, 2, 100.0, episodes=10, seed=0)
    results, paired = r.results_records(), r.paired_records()
    keys = {"n_uavs", "max_distance", "policy", "episodes", "missions_mean", "missions_std"}
    assert all(keys | {"missions_ci95"} <= rec.keys() for rec in results)
    assert {(p["policy"], p["vs"]) for p in paired} == {
        (a, b) for a in names for b in names if a != b
    }
    assert all({"diff_mean", "diff_ci95"} <= p.keys() for p in paired)
    json.dumps({"results": results, "paired": paired}, allow_nan=False)
    assert [rec["privileged"] for rec in results] == [False, False, True]


class ReturnsThis(Policy):
    def __init__(self, fn):
        self.fn = fn

    def act(self, obs):
        return self.fn(obs.batch_size, obs.n_uavs)


@pytest.mark.parametrize(
    ("fn", "problem"),
    [
        (lambda b, n: np.full((b, n), np.nan), "NaN"),
        (lambda b, n: np.tile([1.5, -0.5, 0.0], (b, 1)), "negative"),
        (lambda b, n: np.full((b, n + 1), 1.0 / (n + 1)), "shape"),
        (lambda b, n: np.full((b, n), 0.5), "does not sum to 1"),
        (lambda b, n: np.full((1, n), 1.0 / n), r"one row per fleet"),
    ],
)
def test_invalid_allocations_raise_naming_policy_and_problem(fn, problem):
    with pytest.raises(ValueError, match=problem) as err:
        evaluate({"broken": ReturnsThis(fn)}, 3, 200.0, episodes=4, seed=0)
    assert "'broken'" in str(err.value)


def test_state_policy_plugs_into_the_harness():
    """A trained allocator is a function of the centralized state: here, weights ∝ health."""
    n, c = 3, 10

    def allocator(state):
        health = state[:, :-2].reshape(len(state), n, c)
        return health.min(axis=2)

    wrapped = StatePolicy(allocator, name="net", output="weights")
    r = evaluate({"net": wrapped, "proportional": make_policy("proportional")}, n, 200.0, 20, 3)
    assert np.array_equal(r.metrics["net"].missions, r.metrics["proportional"].missions)


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"n_uavs": 0}, "n_uavs"),
        ({"episodes": 0}, "episodes"),
        ({"max_cycles": 0}, "max_cycles"),
        ({"max_distance": -5.0}, "max_distance"),
        ({"policies": ["equal", "nope"]}, "unknown policy 'nope'"),
        ({"policies": {}}, "at least one policy"),
    ],
)
def test_evaluate_rejects_bad_input(kwargs, match):
    args = {"policies": ["equal"], "n_uavs": 2, "max_distance": 200.0, "episodes": 2}
    with pytest.raises(ValueError, match=match):
        evaluate(**{**args, **kwargs}, seed=0)


def test_evaluate_rejects_non_policies():
    with pytest.raises(TypeError, match="act"):
        evaluate({"x": object()}, 2, 200.0, 2, 0)
    with pytest.raises(TypeError, match="not a str"):
        evaluate("equal", 2, 200.0, 2, 0)


def test_trace_episode_matches_the_evaluation():
    r = evaluate(["wear_aware"], 3, 200.0, episodes=3, seed=5)
    tr = trace_episode(make_policy("wear_aware"), 3, 200.0, seed=5, episode=2)
    assert tr.missions == r.metrics["wear_aware"].missions_paper[2]
    assert tr.health.shape == (tr.missions + 1, 3, 10)
    assert (np.diff(tr.health, axis=0) <= 0).all()  # health never increases
    assert tr.failed_component == r.metrics["wear_aware"].failed_component[2]


def test_plots_are_written(tmp_path):
    r = evaluate(["equal", "oracle"], 2, 200.0, episodes=8, seed=0)
    paths = save_all([r, r], tmp_path, trace_policy="equal")
    assert [p.name for p in paths] == ["missions.png", "first_failures.png", "health_trace.png"]
    assert all(p.stat().st_size > 1000 for p in paths)


# ------------------------------------------------------------------------------------------------
# command line


def cli(tmp_path, *extra):
    out = tmp_path / "r.json"
    args = ["--n-uavs-list", "2", "--max-distances", "200", "--episodes", "6", "--seed", "1"]
    return out, [*args, "--policies", "equal", "oracle", "--no-progress", "--out", str(out), *extra]


def test_cli_writes_the_promised_json(tmp_path):
    out, argv = cli(tmp_path)
    assert evaluate_cli.main(argv) == 0
    doc = json.loads(out.read_text())
    assert {"config", "version", "command", "results", "paired"} <= doc.keys()
    assert doc["command"].startswith("python -m baselines.evaluate --n-uavs-list 2")
    assert [r["policy"] for r in doc["results"]] == ["equal", "oracle"]
    assert len(doc["paired"]) == 2
    assert "| 2 | 200 |" in evaluate_cli.markdown_table(doc, [("oracle", "equal")])


def test_cli_refuses_to_overwrite(tmp_path, capsys):
    out, argv = cli(tmp_path)
    out.write_text("precious")
    with pytest.raises(SystemExit) as e:
        evaluate_cli.main(argv)
    assert e.value.code == 2
    assert "exists" in capsys.readouterr().err
    assert out.read_text() == "precious"
    assert evaluate_cli.main([*argv, "--overwrite"]) == 0
    assert json.loads(out.read_text())["results"]


@pytest.mark.parametrize(
    ("bad", "message"),
    [
        (["--policies", "equal", "orcale"], "unknown policy"),
        (["--n-uavs-list", "0"], "must be >= 1"),
        (["--episodes", "0"], "must be >= 1"),
        (["--max-distances", "-1"], "positive"),
    ],
)
def test_cli_rejects_bad_input(tmp_path, capsys, bad, message):
    _, argv = cli(tmp_path)
    with pytest.raises(SystemExit) as e:
        evaluate_cli.main([*argv, *bad])
    assert e.value.code == 2
    assert message in capsys.readouterr().err
    assert not (tmp_path / "r.json").exists()


def test_evaluate_refuses_more_episodes_than_memory_allows_before_running():
    """1e9 episodes of two policies would need ~70 GB of per-episode results: refused at once,
    naming episodes (the old harness built a 36 GB list of seeds before the first episode)."""
    import tracemalloc

    tracemalloc.start()
    with pytest.raises(ValueError, match=r"episodes=1000000000 with 2 policies .* GiB"):
        evaluate(["equal", "proportional"], 2, 200.0, episodes=10**9, seed=0)
    _, peak = tracemalloc.get_traced_memory()
    tracemalloc.stop()
    assert peak < 50 * 2**20


def test_evaluate_seeds_are_episode_seeds_and_negative_seed_is_named():
    seeds = np.random.SeedSequence(3).generate_state(5)
    assert [int(s) for s in seeds] == episode_seeds(3, 5)
    with pytest.raises(ValueError, match="seed=-1"):
        evaluate(["equal"], 2, 200.0, episodes=5, seed=-1)
