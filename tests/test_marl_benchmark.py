"""The MARL benchmark's pipeline (issue 18, benchmarks/marl/): the reduced table end to end for
every learner whose library is installed (tiny budgets: it checks the pipeline, not the figures),
and the shared pieces in the core environment: the observations the harness rebuilds are the
env's, the score's scale, the cell record's refusal to overwrite and the command line's errors.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import re
import shlex
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from benchmarks.marl import common, run_table
from uav_fleet_env import uav_fleet_v0, uav_fleet_v1
from uav_fleet_env.observation import (
    fleet_observation,
    maintained_agent_observations,
    maintained_state,
)

REPO = Path(__file__).resolve().parents[1]
LIBRARY = {name: learner.library for name, learner in run_table.LEARNERS.items()}


# -- core environment: no learning library needed ---------------------------------------------
@pytest.mark.parametrize("n", [4, 8])
def test_v1_observations_rebuilt_from_the_batch_are_the_envs(n):
    """What SharedAgentFleetPolicy feeds the learner is, bit for bit, what the learner trained on
    (the v1 env with agent_death="mask"), through failures, repairs and maintenance."""
    env = uav_fleet_v1.parallel_env(**common.SCENARIOS[f"v1-maintenance-n{n}"].env_kwargs())
    obs, _ = env.reset(seed=3)
    rng = np.random.default_rng(0)
    seen_down = False
    while env.agents:
        mine = maintained_agent_observations(env.sim)[0]
        np.testing.assert_array_equal(mine, np.stack([obs[a] for a in env.possible_agents]))
        seen_down |= not env.sim.up.all()
        acts = {a: np.array([rng.random(), rng.random() < 0.1], np.float32) for a in env.agents}
        obs, *_ = env.step(acts)
    assert seen_down and env.num_moves == env.max_cycles


@pytest.mark.parametrize("n", [4, 8])
def test_v1_states_rebuilt_from_the_batch_are_the_envs(n):
    """What CentralFleetPolicy feeds the centralized learner is the env's state(), bit for bit."""
    env = uav_fleet_v1.parallel_env(**common.SCENARIOS[f"v1-maintenance-n{n}"].env_kwargs())
    env.reset(seed=4)
    rng = np.random.default_rng(2)
    seen_down = False
    while env.agents:
        np.testing.assert_array_equal(maintained_state(env.sim)[0], env.state())
        seen_down |= not env.sim.up.all()
        env.step({a: np.array([rng.random(), rng.random() < 0.1], np.float32) for a in env.agents})
    assert seen_down


def test_v0_observations_rebuilt_from_the_batch_are_the_envs():
    env = uav_fleet_v0.parallel_env(**common.SCENARIOS["v0-n4"].env_kwargs())
    obs, _ = env.reset(seed=5)
    rng = np.random.default_rng(1)
    while env.agents:
        mine = common.v0_agent_observations(fleet_observation(env.sim))[0]
        np.testing.assert_array_equal(mine, np.stack([obs[a] for a in env.possible_agents]))
        obs, *_ = env.step({a: rng.random(1).astype(np.float32) for a in env.agents})


@pytest.mark.parametrize("scenario", sorted(common.SCENARIOS))
def test_equal_weights_through_the_adapters_score_zero(scenario):
    """A learner that outputs the same weight for every UAV is the equal split: score 0 and a
    paired difference of exactly 0 on the same episodes (the reference is evaluated with it)."""
    sc = common.SCENARIOS[scenario]
    dim = 2 if sc.is_v1 else 1
    const = lambda o: np.tile(np.array([0.7, 0.0][:dim]), (len(o), 1))  # noqa: E731
    cls = common.SharedAgentFleetPolicy if sc.is_v1 else common.SharedAgentPolicy
    ev = common.evaluate_policies(sc, {"const": cls(const, "const")}, 5, 0)
    row = ev["policies"]["const"]
    assert row["score"] == 0.0 and row[f"minus_{sc.zero}"]["mean"] == 0.0
    assert ev["policies"][sc.zero]["score"] == 0.0 and ev["policies"][sc.one]["score"] == 1.0


def test_logit_adapter_is_the_logit_env_v0():
    """With ``encoding="logit"`` the harness adapter gives, from the same observations, exactly
    the allocation the ``action_encoding="logit"`` env makes of the same actions."""
    sc = common.SCENARIOS["v0-n4"]
    f = lambda o: (12 * o[:, :1] - 9 + 3 * o[:, 10:11]).astype(np.float32)  # noqa: E731
    env = uav_fleet_v0.parallel_env(**sc.env_kwargs(action_encoding="logit"))
    assert env.action_space("uav_0").low.tolist() == [-5.0]
    obs, _ = env.reset(seed=5)
    policy = common.SharedAgentPolicy(f, "f", "logit")
    while env.agents:
        alloc = policy.act(fleet_observation(env.sim))[0]
        acts = f(np.stack([obs[a] for a in env.possible_agents]))
        obs, _, _, _, infos = env.step({a: acts[i] for i, a in enumerate(env.possible_agents)})
        assert alloc.tolist() == [infos[a]["share"] for a in env.possible_agents]
    stats = policy.stats.record()
    assert stats["encoding"] == "logit" and stats["bounds"] == [-5.0, 5.0]
    assert stats["weights"] > 0 and -5.0 <= stats["mean"] <= 5.0


def test_logit_adapter_is_the_logit_env_v1():
    """v1: the adapter's weights, normalised over the UAVs that fly, are the env's shares (its
    softmax over them), and its requests the env's, through maintenance and repairs."""
    from baselines.availability import AvailabilityObservation

    sc = common.SCENARIOS["v1-maintenance-n4"]
    env = uav_fleet_v1.parallel_env(**sc.env_kwargs(action_encoding="logit"))
    rng = np.random.default_rng(0)
    env.reset(seed=2)
    flew_some = down_some = False
    while env.agents:
        x = rng.uniform(-7, 7, (4, 2))  # beyond the Box too: both clip
        policy = common.SharedAgentFleetPolicy(lambda o, x=x: x, "x", "logit")
        w, req = policy.act(AvailabilityObservation.of(env.sim))
        *_, infos = env.step({a: x[i] for i, a in enumerate(env.possible_agents)})
        flew = np.array([infos[a]["flew"] for a in env.possible_agents])
        share = np.array([infos[a]["share"] for a in env.possible_agents])
        if flew.any():
            expected = np.where(flew, w[0], 0.0) / w[0][flew].sum()
            np.testing.assert_allclose(share, expected, rtol=1e-12, atol=0)
            clipped = np.clip(x[flew, 0], -5, 5)
            np.testing.assert_allclose(share[flew], np.exp(clipped) / np.exp(clipped).sum())
        requested = np.array([infos[a]["maintenance_requested"] for a in env.possible_agents])
        np.testing.assert_array_equal(requested, req[0])
        flew_some |= bool(flew.all())
        down_some |= not flew.all()
    assert flew_some and down_some


@pytest.mark.parametrize("encoding", ["weight", "logit"])
def test_central_fleet_adapter_is_the_centralized_v1_env(encoding):
    """SAC's v1 adapter sees the centralized env's observation and makes its shares and requests
    of the same flat action, through maintenance and repairs."""
    import gymnasium as gym

    from baselines.availability import AvailabilityObservation

    sc = common.SCENARIOS["v1-maintenance-n4"]
    kw = sc.env_kwargs(action_encoding=encoding)
    del kw["agent_death"]
    env = gym.make("uav_fleet/MaintainedFleetAllocation-v0", **kw)
    rng = np.random.default_rng(1)
    obs, _ = env.reset(seed=6)
    done = flew_some = down_some = False
    while not done:
        x = rng.uniform(-1, 6, 8) if encoding == "logit" else rng.uniform(-0.2, 1.2, 8)
        x[4:] = rng.random(4) < 0.05  # rare requests, so that the fleet flies
        sim = env.unwrapped.sim
        np.testing.assert_array_equal(maintained_state(sim)[0], obs)
        policy = common.CentralFleetPolicy(lambda s, x=x: x[None], "x", encoding)
        w, req = policy.act(AvailabilityObservation.of(sim))
        obs, _, terminated, truncated, info = env.step(np.clip(x, env.action_space.low,
                                                               env.action_space.high))  # fmt: skip
        done = terminated or truncated
        flew = info["flew"]
        if flew.any():
            mine = np.where(flew, w[0], 0.0)
            mine = mine / mine.sum() if mine.sum() > 0 else flew / flew.sum()  # all 0: equal
            np.testing.assert_allclose(info["share"], mine, rtol=1e-12, atol=1e-15)
        np.testing.assert_array_equal(info["maintenance_requested"], req[0])
        flew_some |= bool(flew.all())
        down_some |= not flew.all()
    assert flew_some and down_some


def test_action_stats_bounds():
    weights, logits = common.ActionStats("weight"), common.ActionStats("logit")
    weights.add(np.array([0.0, 0.5, 1.0, 1.0]))
    logits.add(np.array([-5.0, 0.0, 5.0, 4.0]))
    assert weights.record() == {"encoding": "weight", "bounds": [0.0, 1.0], "weights": 4,
                                "at_low": 0.25, "at_high": 0.5, "mean": 0.625}  # fmt: skip
    assert logits.record()["at_low"] == logits.record()["at_high"] == 0.25


def test_central_adapter_matches_state_policy():
    from baselines.harness import evaluate
    from baselines.policy import StatePolicy

    sc = common.SCENARIOS["v0-n4"]
    fn = lambda s: 0.9 * s[:, : 4 * 10 : 10]  # noqa: E731  (first component of each UAV)
    ours = common.evaluate_policies(sc, {"c": common.CentralPolicy(fn, "c")}, 8, 0)
    ref = evaluate({"s": StatePolicy(fn, output="weights")}, 4, 200, 8, 0)
    assert ours["policies"]["c"]["missions"]["mean"] == ref.summary("s").mean


def test_adapters_refuse_nan_actions():
    sc = common.SCENARIOS["v0-n4"]
    bad = common.SharedAgentPolicy(lambda o: np.full((len(o), 1), np.nan), "bad")
    with pytest.raises(ValueError, match="NaN"):
        common.evaluate_policies(sc, {"bad": bad}, 2, 0)


def test_normalised_score():
    assert common.normalised_score(3.0, 1.0, 5.0) == 0.5
    with pytest.raises(ValueError, match="no scale"):
        common.normalised_score(1.0, 2.0, 2.0)
    with pytest.raises(ValueError, match="unknown scenario"):
        common.get_scenario("v0-n5")


def test_the_normalised_table_shows_a_tie_as_a_tie():
    """The allocator (0.9754) and wear_aware_tuned (0.9742) tie at v0-n4 (paired +0.00
    [-0.01, +0.02]): the committed table gives each evaluated row its 95 % CI over the episodes
    (its paired difference to the oracle over the oracle - equal gap), and the two overlap
    instead of reading +0.98 against +0.97; the header says which rows' CIs are over seeds."""
    doc = json.loads((REPO / "results" / "marl_learners.json").read_text())
    lines = run_table.markdown(doc).splitlines()
    head = [c.strip() for c in lines[0].strip("|").split("|")]
    assert head[0] == "policy [95 % CI: learners over seeds, the others over episodes]"
    col = head.index("v0-n4")
    cells = {row[0]: row[col] for row in ([c.strip() for c in ln.strip("|").split("|")]
                                          for ln in lines[2:])}  # fmt: skip
    number = r"([+-]\d\.\d\d)"
    ev = doc["baselines"]["v0-n4"]["evaluation"]["policies"]
    gap = ev["oracle"]["missions"]["mean"] - ev["equal"]["missions"]["mean"]
    interval = {}
    for name in ("allocator", "wear_aware_tuned"):
        m = re.fullmatch(rf"{number} \[{number}, {number}\] \(\d+\.\d\)", cells[name])
        assert m, cells[name]
        interval[name] = (float(m[2]), float(m[3]))
        lo, hi = (1 + d / gap for d in ev[name]["minus_oracle"]["ci95"])
        assert interval[name] == (round(lo, 2), round(hi, 2))
        assert interval[name][0] <= float(m[1]) <= interval[name][1]
    (a_lo, a_hi), (b_lo, b_hi) = interval.values()
    assert a_lo <= b_hi and b_lo <= a_hi
    # the normalisers are 0 and 1 by definition; a learner's CI is over its seeds
    assert cells["equal"] == "+0.00 (47.2)" and cells["oracle"] == "+1.00 (50.5)"
    assert cells["ippo_sb3"].endswith("; 3 seeds)")


def test_write_new_refuses_to_overwrite(tmp_path):
    path = tmp_path / "a" / "cell.json"
    common.write_new(path, {"x": 1})
    with pytest.raises(FileExistsError, match="delete it"):
        common.write_new(path, {"x": 2})
    assert json.loads(path.read_text()) == {"x": 1}
    assert [p.name for p in path.parent.iterdir()] == ["cell.json"]  # no temporary left


def _cli(module: str, *args: str) -> subprocess.CompletedProcess:
    env = {
        **os.environ,
        "PYTHONPATH": os.pathsep.join([str(REPO), os.environ.get("PYTHONPATH", "")]),
    }
    return subprocess.run([sys.executable, "-m", module, *args], cwd=REPO, capture_output=True,
                          text=True, env=env)  # fmt: skip


def _errors(module: str, args: list[str], capsys) -> str:
    """``main(args)`` of a learner script in-process: the argparse error (status 2) it gives."""
    import importlib

    main = importlib.import_module(module).main
    capsys.readouterr()
    with pytest.raises(SystemExit) as e:
        main(args)
    assert e.value.code == 2
    return capsys.readouterr().err


@pytest.mark.parametrize("learner", sorted(LIBRARY))
def test_learner_command_line_errors(learner, tmp_path, capsys):
    """Bad input is refused before any training, with the reason (exit status 2)."""
    pytest.importorskip(LIBRARY[learner], reason=f"{LIBRARY[learner]} not installed")
    module = run_table.LEARNERS[learner].module
    out = str(tmp_path / "c.json")
    exists = tmp_path / "exists.json"
    exists.write_text("{}")
    cases = {
        ("--scenario", "v0-n5", "--out", out): "unknown --scenario 'v0-n5'",
        ("--scenario", "v0-n4", "--steps", "0", "--out", out): "--steps must be >= 1",
        ("--scenario", "v0-n4", "--episodes", "0", "--out", out): "--episodes must be >= 1",
        ("--scenario", "v0-n4", "--seed", "-1", "--out", out): "--seed must be >= 0",
        ("--scenario", "v0-n4", "--out", str(tmp_path / "c.txt")): "must be a .json file",
        ("--scenario", "v0-n4", "--out", str(exists)): "exists; delete it",
        ("--scenario", "v0-n4"): "--out",
        ("--scenario", "v0-n4", "--action-encoding", "softmax", "--out", out): "invalid choice",
    }
    for args, message in cases.items():
        err = _errors(module, list(args), capsys)
        assert message in err, (args, err[-500:])
    assert exists.read_text() == "{}" and not Path(out).exists()


def test_run_table_refuses_to_replace_its_aggregate(tmp_path, capsys):
    """An existing ``--out`` stops the table before any cell runs (no library needed)."""
    out = tmp_path / "table.json"
    out.write_text("{}")
    argv = ["--reduced", "--learners", "sac_sb3", "--runs-dir", str(tmp_path / "runs"),
            "--out", str(out)]  # fmt: skip
    with pytest.raises(SystemExit) as stop:
        run_table.main(argv)
    assert stop.value.code == 2 and "pass --overwrite" in capsys.readouterr().err
    assert out.read_text() == "{}" and not (tmp_path / "runs").exists()


def _table_args(**kw) -> argparse.Namespace:
    return argparse.Namespace(**{"episodes": 1000, "eval_seed": 0, "action_encoding": "weight",
                                 **kw})  # fmt: skip


def _record(learner: str, scenario: str, seed: int, args: list[str]) -> dict:
    """A cell record with everything the table reads of it (``run_table.read_cell``)."""
    module = run_table.LEARNERS[learner].module
    return {"learner": learner, "scenario": scenario, "seed": seed,
            "command": shlex.join(["python", "-m", module, *args]), "metric": "missions",
            "score": 0.5, "missions_mean": 80.0, "env_steps": 300, "agent_steps": 300,
            "train_seconds": 1.0, "eval_seconds": 1.0,
            "evaluation": {"policies": {learner: {"score": 0.5}}}}  # fmt: skip


def test_cell_mismatch_accepts_only_the_tables_own_command():
    """A cell joins the table only if its record is the one its path names and its command is
    the table's, whatever its --out: another budget, evaluation, encoding or extra option (SAC's
    random steps), a repeated --steps (argparse takes the last) or a missing one is refused."""
    lr, table = run_table.LEARNERS["sac_sb3"], _table_args()
    own = run_table.cell_args("v0-n4", 0, 15000, Path("elsewhere/x.json"), table)
    assert run_table.cell_mismatch(_record("sac_sb3", "v0-n4", 0, own), lr, "v0-n4", 0, 15000,
                                   table) is None  # fmt: skip
    bad = {
        "another budget": [*own[:5], "300", *own[6:]],
        "repeated --steps": ["--steps", "300", *own],
        "no --steps": own[:4] + own[6:],
        "extra option": [*own, "--learning-starts", "14000"],
        "other episodes": run_table.cell_args("v0-n4", 0, 15000, Path("x"), _table_args(
            episodes=20)),
        "other encoding": run_table.cell_args("v0-n4", 0, 15000, Path("x"), _table_args(
            action_encoding="logit")),
    }  # fmt: skip
    for why, argv in bad.items():
        msg = run_table.cell_mismatch(_record("sac_sb3", "v0-n4", 0, argv), lr, "v0-n4", 0, 15000,
                                      table)  # fmt: skip
        assert msg and "not by this table's" in msg, why
    for ident in (("ippo_sb3", "v0-n4", 0), ("sac_sb3", "v0-n8", 0), ("sac_sb3", "v0-n4", 1)):
        msg = run_table.cell_mismatch(_record(*ident, own), lr, "v0-n4", 0, 15000, table)
        assert msg and "it is the record of" in msg, ident


def test_run_table_checks_every_existing_cell_before_training(tmp_path, capsys):
    """A foreign cell stops the table at once (exit status 2, its path and reason), before any
    other cell runs; duplicate --seeds are refused (they would count twice in the interval)."""
    runs, out = tmp_path / "runs", tmp_path / "table.json"
    lr = run_table.LEARNERS["sac_sb3"]
    cell = run_table.cell_path(runs, "sac_sb3", "v1-maintenance-n8", 0)
    cell.parent.mkdir(parents=True)
    foreign = run_table.cell_args("v1-maintenance-n8", 0, 1, cell,
                                  _table_args(episodes=run_table.REDUCED_EPISODES))  # fmt: skip
    cell.write_text(json.dumps(_record("sac_sb3", "v1-maintenance-n8", 0, foreign)))
    argv = ["--reduced", "--learners", "sac_sb3", "--runs-dir", str(runs), "--out", str(out)]
    with pytest.raises(SystemExit) as stop:
        run_table.main(argv)
    err = capsys.readouterr().err
    assert stop.value.code == 2 and str(cell) in err and "not by this table's" in err
    assert sorted(p.name for p in cell.parent.iterdir()) == [cell.name] and not out.exists()
    assert lr.reduced_steps != 1
    with pytest.raises(SystemExit) as stop:
        run_table.main([*argv, "--seeds", "0", "1", "0"])
    assert stop.value.code == 2 and "--seeds names [0] twice" in capsys.readouterr().err
    with pytest.raises(SystemExit) as stop:
        run_table.main([*argv, "--jobs", "0"])
    assert stop.value.code == 2 and "--jobs must be >= 1, got 0" in capsys.readouterr().err
    missing = str(tmp_path / "no-venv" / "python")
    with pytest.raises(SystemExit) as stop:
        run_table.main([*argv, "--python", f"sac_sb3={missing}"])
    assert stop.value.code == 2 and "no executable interpreter there" in capsys.readouterr().err


def _one_cell_table(tmp_path: Path, *extra: str) -> list[str]:
    """The arguments of a reduced one-cell MARL table in ``tmp_path``."""
    return ["--reduced", "--learners", "sac_sb3", "--scenarios", "v0-n4", "--runs-dir",
            str(tmp_path / "runs"), "--out", str(tmp_path / "table.json"), *extra]  # fmt: skip


@pytest.fixture
def no_cell_trains(monkeypatch):
    """A table that got past its checks would train its cells: fail at once instead."""

    def train(*args):
        raise AssertionError("the table went on to train a cell")

    monkeypatch.setattr(run_table, "run_cell", train)


@pytest.mark.parametrize(
    ("args", "words"),
    [(["--episodes", "0"], "--episodes must be >= 1, got 0"),
     (["--episodes", "-3"], "--episodes must be >= 1, got -3"),
     (["--steps-scale", "nan"], "--steps-scale must be a finite number > 0, got nan"),
     (["--steps-scale", "inf"], "--steps-scale must be a finite number > 0, got inf"),
     (["--steps-scale", "0"], "--steps-scale must be a finite number > 0, got 0.0"),
     (["--steps-scale", "-1"], "--steps-scale must be a finite number > 0, got -1.0")],
)  # fmt: skip
@pytest.mark.usefixtures("no_cell_trains")
def test_the_marl_table_refuses_a_setting_it_would_replace(tmp_path, capsys, args, words):
    """--episodes 0 used to run the default 20 (reduced) or 1000 episodes."""
    with pytest.raises(SystemExit) as exit_:
        run_table.main(_one_cell_table(tmp_path, *args))
    assert exit_.value.code == 2 and words in capsys.readouterr().err
    assert not (tmp_path / "runs").exists() and not (tmp_path / "table.json").exists()


@pytest.mark.parametrize(
    ("corrupt", "words"),
    [(lambda rec: json.dumps(rec)[:40], "is not JSON"),
     (lambda rec: json.dumps([rec]), "is not a cell record (a JSON object)"),
     (lambda rec: json.dumps({k: v for k, v in rec.items() if k != "score"}), "'score'"),
     (lambda rec: json.dumps({k: v for k, v in rec.items() if k != "command"}), "'command'"),
     (lambda rec: json.dumps({**rec, "evaluation": {"policies": {}}}), "'sac_sb3'")],
    ids=["truncated", "not-a-dict", "no-score", "no-command", "no-evaluation-row"],
)  # fmt: skip
def test_a_corrupt_cell_record_is_refused_by_name(tmp_path, capsys, corrupt, words):
    cell = run_table.cell_path(tmp_path / "runs", "sac_sb3", "v0-n4", 0)
    cell.parent.mkdir(parents=True)
    lr = run_table.LEARNERS["sac_sb3"]
    own = run_table.cell_args("v0-n4", 0, lr.reduced_steps, cell,
                              _table_args(episodes=run_table.REDUCED_EPISODES))  # fmt: skip
    cell.write_text(corrupt(_record("sac_sb3", "v0-n4", 0, own)))
    with pytest.raises(SystemExit) as exit_:
        run_table.main(_one_cell_table(tmp_path))
    assert exit_.value.code == 2
    err = capsys.readouterr().err
    assert str(cell) in err and words in err, err
    assert not (tmp_path / "table.json").exists()


def _fake_cells(monkeypatch, baselines: dict) -> None:
    """Cells that "train" by writing a record whose score is 0.1 x (seed + 1), and fixed
    baseline rows: the table's bookkeeping without a learning library."""

    def run_cell(python, learner, scenario, seed, steps, args):
        out = run_table.cell_path(args.runs_dir, learner.name, scenario, seed)
        rec = _record(learner.name, scenario, seed, run_table.cell_args(scenario, seed, steps,
                                                                        out, args))  # fmt: skip
        rec["score"] = 0.1 * (seed + 1)
        rec["evaluation"]["policies"][learner.name]["failures"] = float(seed)
        out.parent.mkdir(parents=True, exist_ok=True)
        out.write_text(json.dumps(rec))
        return out, None

    monkeypatch.setattr(run_table, "run_cell", run_cell)
    monkeypatch.setattr(run_table, "baseline_rows", lambda sc, episodes, seed: baselines[sc.name])


def test_a_table_extended_with_seeds_is_the_table_of_all_of_them(tmp_path, monkeypatch, capsys):
    """``--extend`` adds seeds to a table made earlier: the cells are aggregated over every seed,
    the earlier command is kept; another setting, a seed again, other baselines (other episodes)
    or a failed cell are refused and write nothing."""
    equal = {"missions": {"mean": 80.0, "ci95": [79.0, 81.0], "n": 20}, "score": 0.0}
    ev = {"metric": "missions", "zero": "equal", "one": "equal", "episodes": 20, "seed": 0,
          "policies": {"equal": equal}, "seconds": 3.0}  # fmt: skip
    rows = {"v0-n4": {"evaluation": ev, "notes": {}}}
    _fake_cells(monkeypatch, rows)
    first = tmp_path / "first.json"
    base = ["--learners", "sac_sb3", "--scenarios", "v0-n4", "--episodes", "20", "--runs-dir"]
    assert (
        run_table.main([*base, str(tmp_path / "a"), "--seeds", "0", "1", "--out", str(first)]) == 0
    )
    whole = tmp_path / "whole.json"
    assert run_table.main([*base, str(tmp_path / "w"), "--seeds", "0", "1", "2",
                           "--out", str(whole)]) == 0  # fmt: skip
    ev["seconds"] = 9.0  # timing is not a result
    out = tmp_path / "extended.json"
    argv = [*base, str(tmp_path / "b"), "--seeds", "2", "--extend", str(first), "--out", str(out)]
    assert run_table.main(argv) == 0
    doc, want = json.loads(out.read_text()), json.loads(whole.read_text())
    cell, want_cell = doc["cells"]["sac_sb3"]["v0-n4"], want["cells"]["sac_sb3"]["v0-n4"]
    assert cell["seeds"] == [0, 1, 2] and doc["config"]["seeds"] == [0, 1, 2]
    for key in ("score", "missions", "per_episode", "env_steps", "train_seconds"):
        assert cell[key] == want_cell[key], key
    assert cell["commands"][:2] == json.loads(first.read_text())["cells"]["sac_sb3"]["v0-n4"][
        "commands"]  # fmt: skip
    assert doc["earlier"] == [{"command": json.loads(first.read_text())["command"],
                               "wall_seconds": json.loads(first.read_text())["wall_seconds"],
                               "seeds": [0, 1]}]  # fmt: skip
    refused = {
        ("--seeds", "1"): "has seeds [1] already",
        ("--seeds", "3", "--episodes", "30"): "episodes 20 (this run: 30)",
        ("--seeds", "3", "--steps-scale", "2"): "steps_scale 1.0 (this run: 2.0)",
    }
    for extra, words in refused.items():
        with pytest.raises(SystemExit) as stop:
            run_table.main([*base, str(tmp_path / "c"), "--extend", str(first), *extra,
                            "--out", str(tmp_path / "no.json")])  # fmt: skip
        assert stop.value.code == 2 and words in capsys.readouterr().err, extra
    with pytest.raises(SystemExit) as stop:
        run_table.main([*base, str(tmp_path / "c"), "--extend", str(tmp_path / "none.json"),
                        "--seeds", "3", "--out", str(tmp_path / "no.json")])  # fmt: skip
    assert stop.value.code == 2 and "cannot read a table there" in capsys.readouterr().err
    damaged = json.loads(first.read_text())
    del damaged["cells"]["sac_sb3"]["v0-n4"]["commands"]
    (tmp_path / "damaged.json").write_text(json.dumps(damaged))
    with pytest.raises(SystemExit) as stop:
        run_table.main([*base, str(tmp_path / "c"), "--extend", str(tmp_path / "damaged.json"),
                        "--seeds", "3", "--out", str(tmp_path / "no.json")])  # fmt: skip
    assert stop.value.code == 2 and "damaged cell sac_sb3/v0-n4" in capsys.readouterr().err
    equal["failures"] = 1.0
    with pytest.raises(SystemExit) as stop:
        run_table.main([*base, str(tmp_path / "d"), "--seeds", "3", "--extend", str(first),
                        "--out", str(tmp_path / "no.json")])  # fmt: skip
    assert stop.value.code == 1 and "its baselines are not this run's" in capsys.readouterr().err
    monkeypatch.setattr(run_table, "run_cell", lambda *a: (Path("x"), "exit status 1: boom"))
    with pytest.raises(SystemExit) as stop:
        run_table.main([*base, str(tmp_path / "e"), "--seeds", "4", "--extend", str(first),
                        "--out", str(tmp_path / "no.json")])  # fmt: skip
    assert stop.value.code == 1 and "boom" in capsys.readouterr().err
    assert not (tmp_path / "no.json").exists()


def test_baseline_rows_say_which_allocator_did_not_fly(monkeypatch):
    def broken():
        raise RuntimeError("no such checkpoint")

    monkeypatch.setattr(run_table, "allocators", lambda scenario: {"broken": broken})
    rows = run_table.baseline_rows(common.SCENARIOS["v0-n4"], 4, 0)
    assert rows["notes"] == {"broken": "not evaluated: RuntimeError: no such checkpoint"}
    assert "broken" not in rows["evaluation"]["policies"]


@pytest.mark.slow  # ~15 s: the planners and the bound on the scenario's 300-mission episodes
def test_prescriptive_rows_are_scored_on_the_bound_with_the_shipped_allocator():
    """On ``prescriptive`` the score's 1 is the upper bound of the same episodes, and the shipped
    hybrid allocator flies next to the baselines (its shares and requests)."""
    sc = common.SCENARIOS["v1-prescriptive-n8"]
    assert sc.one == "bound" and sc.zero == "equal+rtf"
    ev = run_table.baseline_rows(sc, 2, 0)["evaluation"]
    rows = ev["policies"]
    assert ev["one"] == "bound" and rows["bound"]["score"] == 1.0
    assert set(sc.baselines()) | {run_table.PRESCRIPTIVE} == set(rows)
    for name, row in rows.items():  # nothing above the bound on its own episodes
        assert row["score"] <= 1.0 + 1e-9, name
    assert rows[run_table.PRESCRIPTIVE]["failures"] < rows["equal+rtf"]["failures"]


def test_script_budgets_are_the_tables():
    """Each learner script's default --steps is its full budget in the table (read from the
    source: the scripts import libraries this environment may lack)."""
    for lr in run_table.LEARNERS.values():
        src = (REPO / (lr.module.replace(".", "/") + ".py")).read_text()
        assert f"DEFAULT_STEPS = {lr.full_steps:_}\n" in src, lr.name


def test_run_table_default_learners():
    """RLlib lives in its own venv: the default table (the integ venv, no ray) leaves it out
    unless ``--python ppo_rllib=PATH`` gives its interpreter."""
    assert run_table.LEARNERS["ppo_rllib"].library == "ray.rllib"
    default = run_table.default_learners({})
    assert "ppo_rllib" not in default and {"ippo_sb3", "mappo_torchrl", "sac_sb3"} <= set(default)
    with_rllib = run_table.default_learners(run_table.parse_python(["ppo_rllib=/x/python"]))
    assert set(with_rllib) == {*default, "ppo_rllib"}


def test_rllib_adapter_is_rllibs_own_inference():
    """ppo_rllib's harness adapter gives, on the observations RLlib's env runner saw, exactly the
    actions RLlib's deterministic inference (``explore=False``) computed, clipped to the Box as
    its connector does; the module it reads holds the learner's policy."""
    pytest.importorskip("ray.rllib", reason="RLlib not installed (the rllib venv)")
    import argparse

    import ray
    from ray.tune.registry import register_env

    from benchmarks.marl import ppo_rllib

    sc = common.SCENARIOS["v1-maintenance-n4"]
    args = argparse.Namespace(steps=256, train_batch=256, num_envs=2, seed=0,
                              action_encoding="logit")  # fmt: skip
    register_env(ppo_rllib.ENV_NAME, ppo_rllib.env_creator)
    config, hyper = ppo_rllib.build_config(args, sc)
    assert (hyper["normalize_actions"], hyper["clip_actions"]) == (False, True)
    started = not ray.is_initialized()
    if started:
        ray.init(num_cpus=1, include_dashboard=False, log_to_driver=False)
    try:
        algo = config.build_algo()
        algo.train()
        module = algo.get_module(ppo_rllib.MODULE_ID)
        learned = algo.learner_group.get_weights()[ppo_rllib.MODULE_ID]
        # the policy's parameters (the env runner's critic is not synced: inference only)
        policy_keys = [k for k in module.get_state() if k.startswith(("encoder.actor", "pi."))]
        assert len(policy_keys) >= 4
        for k in policy_keys:
            np.testing.assert_array_equal(module.get_state()[k], learned[k])
        space = ppo_rllib.env_creator(config.env_config).action_space["uav_0"]
        assert space.low.tolist() == [-5.0, 0.0] and space.high.tolist() == [5.0, 1.0]
        act = ppo_rllib.module_act(module, space, False, True)
        clipped = 0
        for episode in algo.env_runner.sample(num_episodes=1, explore=False):
            for sa in episode.agent_episodes.values():
                obs = np.asarray(sa.get_observations(slice(0, len(sa))))
                raw = np.asarray(sa.get_actions())
                sent = np.clip(raw, space.low, space.high)
                np.testing.assert_array_equal(act(obs), sent)
                clipped += int((raw != sent).sum())
        assert clipped > 0  # the clipping was exercised
        algo.stop()
    finally:
        if started:
            ray.shutdown()


# -- the reduced table, end to end ------------------------------------------------------------
def _importable(lib: str) -> bool:
    """``lib`` imports (a ``ray.rllib`` that ``ray[tune]`` ships without RLlib's dependencies,
    the core environment's, does not; ``find_spec`` would find it)."""
    import importlib

    try:
        importlib.import_module(lib)
    except ImportError:
        return False
    return True


def _available() -> list[str]:
    return [n for n, lib in LIBRARY.items() if _importable(lib)]


@pytest.fixture(scope="module")
def reduced(tmp_path_factory):
    learners = _available()
    if not learners:
        pytest.skip("no learning library installed (stable-baselines3, torchrl, RLlib)")
    runs = tmp_path_factory.mktemp("marl")
    out = runs / "table.json"
    argv = ["--reduced", "--learners", *learners, "--runs-dir", str(runs), "--out", str(out),
            "--episodes", "6", "--jobs", "2"]  # fmt: skip
    assert run_table.main(argv) == 0
    return learners, runs, out, argv


def test_reduced_table_records(reduced):
    learners, runs, out, _ = reduced
    doc = json.loads(out.read_text())
    assert doc["config"]["reduced"] and doc["config"]["seeds"] == [0]
    for name in learners:
        learner = run_table.LEARNERS[name]
        for sc_name, sc in common.SCENARIOS.items():
            if sc_name in learner.not_run:
                assert doc["not_run"][name][sc_name] == learner.not_run[sc_name]
                continue
            rec = json.loads(run_table.cell_path(runs, name, sc_name, 0).read_text())
            assert rec["learner"] == name and rec["scenario"] == sc_name and rec["seed"] == 0
            assert rec["env_steps"] >= learner.reduced_steps
            assert rec["agent_steps"] == rec["env_steps"] * (1 if name == "sac_sb3" else sc.n_uavs)
            # durations, not speeds: a fast machine's rounded times can be 0
            assert rec["train_seconds"] >= 0 and rec["eval_seconds"] >= 0
            assert rec["command"].startswith(f"python -m {learner.module} --scenario {sc_name}")
            assert rec["versions"]["torch"] and rec["metric"] == sc.metric
            ev = rec["evaluation"]
            assert ev["episodes"] == 6 and ev["seed"] == 0
            assert set(ev["policies"]) == {name, sc.zero, sc.one}
            assert math.isfinite(rec["score"]) and math.isfinite(rec[f"{sc.metric}_mean"])
            assert ev["policies"][sc.zero]["score"] == 0.0
            assert ev["policies"][sc.one]["score"] == 1.0
            # the learner met the baselines' episodes: the table's equal on the same 6 episodes
            base = doc["baselines"][sc_name]["evaluation"]["policies"]
            assert base[sc.zero][sc.metric] == ev["policies"][sc.zero][sc.metric]
            assert set(sc.baselines()) <= set(base)
            assert not doc["baselines"][sc_name]["notes"]  # every pretrained allocator flew
            cell = doc["cells"][name][sc_name]
            assert cell["score"]["values"] == [rec["score"]] and cell["seeds"] == [0]


def test_reduced_table_resumes_and_cells_refuse_to_overwrite(reduced, capsys):
    learners, runs, _, _ = reduced
    path = run_table.cell_path(runs, learners[0], "v0-n4", 0)
    before = path.read_text()
    capsys.readouterr()
    again = ["--reduced", "--learners", learners[0], "--runs-dir", str(runs), "--out",
             str(runs / "again.json"), "--episodes", "6"]  # fmt: skip
    assert run_table.main(again) == 0
    assert "$ " not in capsys.readouterr().out  # every cell existed: nothing ran again
    assert path.read_text() == before
    done = _cli(run_table.LEARNERS[learners[0]].module, "--scenario", "v0-n4", "--steps", "1",
                "--out", str(path))  # fmt: skip
    assert done.returncode == 2 and "exists" in done.stderr and path.read_text() == before


def test_markdown_table_names_every_row(reduced):
    learners, _, out, _ = reduced
    text = run_table.markdown(json.loads(out.read_text()))
    # our pretrained allocators sit next to the baselines: the MLP and set ones on v0, set on v1
    for name in [*learners, "equal", "oracle", "equal+rtf", "oracle+life10", "allocator",
                 "set allocator", "set+life10"]:  # fmt: skip
        assert f"| {name} |" in text
    costs = run_table.costs_markdown(json.loads(out.read_text()))
    for name in learners:
        assert re.search(rf"\| {name} \| [\d,]+ steps; \d+ s \|", costs), costs
    upkeep = run_table.upkeep_markdown(json.loads(out.read_text()))
    for name in [*learners, "equal+rtf", "oracle+life10", "set+life10"]:
        assert re.search(rf"\| {re.escape(name)} \| \d+\.\d / \d+\.\d / [01]\.\d\d \|", upkeep), (
            name
        )


def test_rllib_cell_is_reproducible(reduced, tmp_path):
    """The same command gives the same policy: RLlib's seed, and ``PYTHONHASHSEED`` fixed by the
    script (RLlib batches agents in the order of sets of their string ids)."""
    learners, runs, _, _ = reduced
    if "ppo_rllib" not in learners:
        pytest.skip("RLlib not installed (the rllib venv)")
    sc = "v1-maintenance-n4"
    first = json.loads(run_table.cell_path(runs, "ppo_rllib", sc, 0).read_text())
    out = tmp_path / "again.json"
    steps = str(run_table.LEARNERS["ppo_rllib"].reduced_steps)
    done = _cli("benchmarks.marl.ppo_rllib", "--scenario", sc, "--steps", steps, "--episodes", "6",
                "--out", str(out))  # fmt: skip
    assert done.returncode == 0, done.stderr[-2000:]
    again = json.loads(out.read_text())
    assert again["config"]["pythonhashseed"] == first["config"]["pythonhashseed"] == "0"
    assert again["env_steps"] == first["env_steps"]
    assert again["evaluation"]["policies"] == first["evaluation"]["policies"]
