"""The MARL benchmark table: every (learner, scenario, seed) cell, then the aggregate and its
markdown table.

    python -m benchmarks.marl.run_table --jobs 2           # the full table (hours; resumable)
    python -m benchmarks.marl.run_table --reduced          # CI: tiny budgets, one seed

Each cell is one subprocess ``python -m benchmarks.marl.<learner> ... --out
<runs-dir>/<learner>/<scenario>-s<seed>.json``, run with the interpreter of ``--python
LEARNER=PATH`` (default: this one; RLlib lives in its own environment), ``--jobs`` of them at a
time. The default ``--learners`` are those of this interpreter's environment (``ippo_sb3``,
``mappo_torchrl``, ``sac_sb3``: the integ venv), plus ``ppo_rllib`` when ``--python
ppo_rllib=PATH`` names its interpreter (``.venvs/rllib/bin/python``); ``--learners ppo_rllib``
runs it with this one (the rllib venv). A cell whose JSON exists is not run again, so an
interrupted table resumes where it stopped. The aggregate (``--out``; an existing one is refused
before any cell runs, unless ``--overwrite``) holds, per learner and scenario, the seeds' scores
and metrics with their mean and 95 % t interval over seeds (:func:`baselines.stats.mean_ci`),
the environment steps and wall times of every run, and every baseline and our pretrained
allocators (:func:`allocators`), evaluated by the same harness on the same episodes. Cells a
learner cannot run are listed with the reason.

``--extend TABLE`` adds ``--seeds`` to a table made earlier (its cells' JSONs need not exist: the
table holds every seed's figures): same learners, scenarios, budgets and evaluation, none of its
seeds again, and the baselines, evaluated again, must be its own (the same episodes); its commands
are kept under ``earlier``.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import shlex
import shutil
import subprocess
import sys
import time
from collections.abc import Mapping, Sequence
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from baselines.results_io import output_problem, write_file
from baselines.stats import mean_ci
from benchmarks.marl import common

REPO = Path(__file__).resolve().parents[2]


@dataclass(frozen=True)
class Learner:
    name: str
    module: str
    full_steps: int
    reduced_steps: int
    library: str
    """The module the learner needs (``ray.rllib``: ``ray[tune]`` alone is not RLlib)."""
    not_run: dict[str, str] = field(default_factory=dict)
    """scenario -> why the learner cannot run it."""
    default: bool = True
    """In the default ``--learners``; False (RLlib, its own venv): only when ``--learners`` or
    ``--python NAME=PATH`` names it, so that the default table runs where ray is missing."""


LEARNERS: dict[str, Learner] = {
    lr.name: lr
    for lr in (
        Learner("ippo_sb3", "benchmarks.marl.ippo_sb3", 1_000_000, 2_048, "stable_baselines3"),
        Learner("mappo_torchrl", "benchmarks.marl.mappo_torchrl", 50_000, 400, "torchrl"),
        Learner("sac_sb3", "benchmarks.marl.sac_sb3", 15_000, 300, "stable_baselines3"),
        Learner(
            "ppo_rllib", "benchmarks.marl.ppo_rllib", 500_000, 1_024, "ray.rllib", default=False
        ),
    )
}
SET = "uav_fleet_v0-set"
"""The pretrained set allocator (issue 17: one policy for every fleet size and for v1)."""
PRESCRIPTIVE = "uav_fleet_v1-prescriptive"
"""The pretrained hybrid set SAC of the ``prescriptive`` scenario (issue 30)."""
REDUCED_EPISODES = 20
FULL_SEEDS = (0, 1, 2)
TABLE_SCENARIOS = ("v0-n4", "v0-n8", "v1-maintenance-n4", "v1-maintenance-n8")
"""The scenarios of ``results/marl_learners.json``; ``v1-prescriptive-n8`` has a table of its own
(``results/marl_learners-prescriptive.json``, docs/marl_benchmark.md)."""


def cell_path(runs: Path, learner: str, scenario: str, seed: int) -> Path:
    return runs / learner / f"{scenario}-s{seed}.json"


def cell_args(
    scenario: str, seed: int, steps: int, out: Path, args: argparse.Namespace
) -> list[str]:
    """The arguments of the table's command for one cell (after ``python -m <module>``)."""
    return ["--scenario", scenario, "--seed", str(seed), "--steps", str(steps),
            "--episodes", str(args.episodes), "--eval-seed", str(args.eval_seed),
            "--out", str(out), "--action-encoding", args.action_encoding]  # fmt: skip


def run_cell(
    python: str, learner: Learner, scenario: str, seed: int, steps: int, args: argparse.Namespace
) -> tuple[Path, str | None]:
    """(the cell's JSON, None) or (path, why it failed); an existing JSON is kept."""
    out = cell_path(args.runs_dir, learner.name, scenario, seed)
    if out.exists():
        return out, None
    cmd = [python, "-m", learner.module, *cell_args(scenario, seed, steps, out, args)]
    env = {**os.environ, "PYTHONPATH": os.pathsep.join(filter(None, [str(REPO),
           os.environ.get("PYTHONPATH")]))}  # fmt: skip
    print("$", shlex.join(cmd), flush=True)
    t0 = time.perf_counter()
    # in the driver's directory, so that a relative --runs-dir means the same to both
    done = subprocess.run(cmd, env=env, capture_output=True, text=True)
    if done.returncode != 0:
        tail = "\n".join(done.stderr.strip().splitlines()[-5:])
        print(f"  FAILED ({done.returncode}) after {time.perf_counter() - t0:.0f} s:\n{tail}")
        return out, f"exit status {done.returncode}: {tail}"
    print(" ", done.stdout.strip().splitlines()[-1] if done.stdout.strip() else "done", flush=True)
    return out, None


def without_out(argv: list[str]) -> list[str]:
    i = argv.index("--out") if "--out" in argv else len(argv)
    return argv[:i] + argv[i + 2 :]


CELL_KEYS = ("learner", "scenario", "seed", "command", "metric", "score", "env_steps",
             "agent_steps", "train_seconds", "eval_seconds", "evaluation")  # fmt: skip
"""What the table reads of a cell record (:func:`benchmarks.marl.common.cell_record`)."""


def read_cell(path: Path) -> dict[str, Any]:
    """The cell record in ``path``; ``ValueError`` naming the file if it is not JSON (a cut
    write), not an object, or lacks what the table reads of it."""
    try:
        text = path.read_text()
    except OSError as err:
        raise ValueError(f"cannot read cell {path}: {err.strerror or err}") from None
    try:
        record = json.loads(text)
    except ValueError as err:  # a cut write, or not UTF-8
        raise ValueError(f"cell {path} is not JSON ({err})") from None
    if not isinstance(record, dict):
        raise ValueError(f"cell {path} is not a cell record (a JSON object)")
    missing = [k for k in CELL_KEYS if k not in record]
    if not missing and f"{record['metric']}_mean" not in record:
        missing = [f"{record['metric']}_mean"]
    if missing:
        raise ValueError(
            f"cell {path} is not a complete cell record: it has no {', '.join(map(repr, missing))}"
        )
    try:
        row = record["evaluation"]["policies"][record["learner"]]
    except (TypeError, KeyError):
        row = None
    if not isinstance(row, dict):
        raise ValueError(
            f"cell {path} has no evaluation of its learner {record['learner']!r} "
            "(evaluation.policies)"
        )
    return record


def cell_mismatch(
    record: dict[str, Any], learner: Learner, scenario: str, seed: int, steps: int,
    args: argparse.Namespace,
) -> str | None:  # fmt: skip
    """Why an existing cell does not belong in this table (None if it does): a record of another
    learner, scenario or seed than its path says, or one whose command is not the table's (another
    budget, evaluation, encoding or any other option; where it was written aside)."""
    ident = (record.get("learner"), record.get("scenario"), record.get("seed"))
    if ident != (learner.name, scenario, seed):
        return f"it is the record of {ident}, not of {(learner.name, scenario, seed)}"
    ran = shlex.split(record["command"])
    expected = ["python", "-m", learner.module, *cell_args(scenario, seed, steps, Path(), args)]
    if without_out(ran) != without_out(expected):
        return (
            f"it was made by `{record['command']}`, not by this table's "
            f"`{shlex.join(without_out(expected))} --out ...` (another --steps, --episodes, "
            "--eval-seed, --action-encoding or option)"
        )
    return None


def allocators(scenario: common.Scenario) -> dict[str, Any]:
    """Our pretrained allocators for the scenario (name -> constructor): on v0 the residual MLP
    of that fleet size and the set allocator; on v1 ``maintenance`` the set allocator's shares
    with the ``life10`` maintenance rule (``set+life10``: against ``wear_aware+life10`` the
    allocation is the only difference); on ``prescriptive`` its shipped hybrid set SAC, shares
    and requests (``uav_fleet_v1-prescriptive``)."""
    from allocator.policy import AllocatorPolicy, SetFleetPolicy

    n = scenario.n_uavs
    if scenario.v1_scenario == "prescriptive":
        return {PRESCRIPTIVE: lambda: prescriptive_policy(n)}
    if scenario.is_v1:
        return {"set+life10": lambda: SetFleetPolicy(AllocatorPolicy.from_pretrained(SET, n))}
    return {
        "allocator": lambda: AllocatorPolicy.from_pretrained(f"uav_fleet_v0-n{n}"),
        "set allocator": lambda: AllocatorPolicy.from_pretrained(SET, n),
    }


def prescriptive_policy(n_uavs: int) -> Any:
    """The shipped ``prescriptive`` allocator at ``n_uavs`` UAVs, as ``allocator.evaluate``
    flies it (its own shares and requests, residual on the scenario's planner)."""
    from allocator import pretrained
    from allocator.checkpoint import load_actor
    from allocator.maintained import MaintenanceHeadPolicy, residual_prior

    with pretrained.checkpoint(PRESCRIPTIVE) as path:
        actor, features, cfg = load_actor(path)
    prior = residual_prior(features, cfg["scenario"])
    return MaintenanceHeadPolicy(actor, features.for_fleet(n_uavs), prior=prior)


def baseline_rows(scenario: common.Scenario, episodes: int, seed: int) -> dict[str, Any]:
    """Every baseline and our pretrained allocators on the cells' episodes."""
    names = scenario.baselines()
    policies = scenario.policies(names)
    notes = {}
    for name, make in allocators(scenario).items():
        try:
            policies[name] = make()
        except Exception as e:  # the table stands without it; say why it is missing
            notes[name] = f"not evaluated: {type(e).__name__}: {e}"
    # the last minute or so of a table: say what it is doing (issue 28: no silent long steps)
    print(f"{scenario.name}: evaluating {len(policies)} baselines and allocators on {episodes} "
          "paired episodes ...", flush=True)  # fmt: skip
    t0 = time.perf_counter()
    ev = common.evaluate_policies(scenario, policies, episodes, seed)
    print(f"  {scenario.name}: done in {time.perf_counter() - t0:.0f} s", flush=True)
    return {"evaluation": ev, "notes": notes}


def aggregate(records: list[dict[str, Any]]) -> dict[str, Any]:
    """Seeds of one (learner, scenario): their values and mean with a 95 % t interval."""
    metric = records[0]["metric"]
    out: dict[str, Any] = {"seeds": [r["seed"] for r in records], "metric": metric}
    for key in ("score", f"{metric}_mean"):
        values = [r[key] for r in records]
        s = mean_ci(values)
        name = "score" if key == "score" else metric
        out[name] = {
            "values": values,
            "mean": s.mean,
            "ci95": [common._finite(v) for v in s.ci95],
        }
    rows = [r["evaluation"]["policies"][r["learner"]] for r in records]
    # per seed, the episode means the harness adds (v1: failures, maintenance, availability)
    out["per_episode"] = {
        k: [row[k] for row in rows]
        for k, v in rows[0].items()
        if isinstance(v, float) and k != "score"
    }
    out["env_steps"] = [r["env_steps"] for r in records]
    out["agent_steps"] = [r["agent_steps"] for r in records]
    out["train_seconds"] = [r["train_seconds"] for r in records]
    out["eval_seconds"] = [r["eval_seconds"] for r in records]
    out["commands"] = [r["command"] for r in records]
    return out


EXTEND_KEYS = ("learners", "scenarios", "episodes", "eval_seed", "reduced", "steps_scale",
               "action_encoding")  # fmt: skip
"""The settings a table extended with more seeds must share with the run extending it."""


def extend_problem(prev: Mapping[str, Any], config: Mapping[str, Any]) -> str | None:
    """Why the table ``prev`` cannot take this run's seeds (None if it can)."""
    try:
        ran = prev["config"]
        cells, not_run, baselines = prev["cells"], prev["not_run"], prev["baselines"]
    except (TypeError, KeyError) as err:
        return f"is not a MARL table (no {err})"
    if not (isinstance(ran, dict) and isinstance(cells, dict) and isinstance(not_run, dict)
            and isinstance(baselines, dict)):  # fmt: skip
        return "is not a MARL table (config, cells, not_run and baselines must be objects)"
    other = [f"{k} {ran.get(k)!r} (this run: {config[k]!r})" for k in EXTEND_KEYS
             if ran.get(k) != config[k]]  # fmt: skip
    if other:
        return "was made with other settings: " + "; ".join(other)
    seeds = ran.get("seeds")
    if not (isinstance(seeds, list) and all(type(x) is int for x in seeds)):
        return f"is not a MARL table (config.seeds is {seeds!r}, not a list of seeds)"
    for lr, d in cells.items():  # read now, not after hours of training
        for sc, cell in d.items() if isinstance(d, dict) else [("?", None)]:
            try:
                if [r["seed"] for r in split(cell)] != cell["seeds"]:
                    raise ValueError
            except (TypeError, KeyError, IndexError, ValueError, AttributeError):
                return f"has a damaged cell {lr}/{sc} (its per-seed figures cannot be read)"
    again = sorted(set(seeds) & set(config["seeds"]))
    if again:
        return f"has seeds {again} already (a seed twice would count twice in its interval)"
    failed = [f"{lr}/{sc}" for lr, d in not_run.items() for sc, why in d.items()
              if str(why).startswith("failed")]  # fmt: skip
    if failed:
        return f"has failed cells ({', '.join(failed)}): re-make it instead"
    return None


def split(cell: Mapping[str, Any]) -> list[dict[str, Any]]:
    """The per-seed records an :func:`aggregate` was made of (what it kept of them), so that
    an extended table aggregates its old seeds and new ones alike."""
    metric = cell["metric"]
    return [
        {"seed": seed, "metric": metric, "score": cell["score"]["values"][i],
         f"{metric}_mean": cell[metric]["values"][i], "learner": "_",
         "evaluation": {"policies": {"_": {k: v[i] for k, v in cell["per_episode"].items()}}},
         **{k: cell[k][i] for k in ("env_steps", "agent_steps", "train_seconds",
                                    "eval_seconds")},
         "command": cell["commands"][i]}
        for i, seed in enumerate(cell["seeds"])
    ]  # fmt: skip


def _without_timing(baselines: Mapping[str, Any]) -> dict[str, Any]:
    return {sc: {**row, "evaluation": {k: v for k, v in row["evaluation"].items()
                                       if k != "seconds"}}
            for sc, row in baselines.items()}  # fmt: skip


def fmt(value: float | None, digits: int) -> str:
    return "nan" if value is None else f"{value:+.{digits}f}" if digits == 2 else f"{value:.0f}"


MARKDOWN_POLICY = "policy [95 % CI: learners over seeds, the others over episodes]"


def markdown(doc: dict[str, Any]) -> str:
    """Score mean [95 % CI over seeds] and the metric per learner and scenario; below, baselines
    and allocators (one evaluation, no seeds), score [95 % CI over episodes]: their paired
    difference to the normaliser's 1 over the 1 - 0 gap, so that rows whose intervals overlap
    read as the tie they may be rather than as a lead of the rounding."""
    scenarios = doc["config"]["scenarios"]
    head = [MARKDOWN_POLICY, *scenarios]
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for learner in doc["config"]["learners"]:
        cells = []
        for sc in scenarios:
            cell = doc["cells"].get(learner, {}).get(sc)
            if cell is None:
                why = doc["not_run"].get(learner, {}).get(sc, "not run")
                cells.append(f"not run ({why.split(':')[0].split(';')[0]})")
                continue
            s, m = cell["score"], cell[cell["metric"]]
            lo, hi = s["ci95"]
            ci = f" [{fmt(lo, 2)}, {fmt(hi, 2)}]" if lo is not None else ""
            digits = 0 if cell["metric"] == "return" else 1
            n = len(cell["seeds"])
            cells.append(f"{s['mean']:+.2f}{ci} ({m['mean']:.{digits}f}; {n} seed{'s' * (n > 1)})")
        lines.append("| " + " | ".join([learner, *cells]) + " |")
    names: list[str] = []
    for sc in scenarios:
        for name in doc["baselines"][sc]["evaluation"]["policies"]:
            if name not in names:
                names.append(name)
    for name in names:
        cells = []
        for sc in scenarios:
            ev = doc["baselines"][sc]["evaluation"]
            row = ev["policies"].get(name)
            if row is None:
                cells.append("")
                continue
            digits = 0 if ev["metric"] == "return" else 1
            value = row[ev["metric"]]["mean"]
            cells.append(f"{row['score']:+.2f}{episode_ci(ev, name)} ({value:.{digits}f})")
        lines.append("| " + " | ".join([name, *cells]) + " |")
    return "\n".join(lines)


def episode_ci(ev: dict[str, Any], name: str) -> str:
    """`` [lo, hi]``: the 95 % CI over episodes of ``name``'s score, ``1 + d / (one - zero)`` with
    ``d`` its paired difference to the normaliser's 1 and the gap taken as known (1000 episodes
    give it to 3-4 % on v0, 0.2 % on v1; a score ``s`` moves by ``1 - s`` times that, so the
    intervals away from 1 are a little narrow); "" for the normalisers, 0 and 1 by definition."""
    paired = ev["policies"][name].get(f"minus_{ev['one']}")
    if name == ev["zero"] or paired is None or None in paired["ci95"]:  # None: too few episodes
        return ""
    m = ev["metric"]
    gap = ev["policies"][ev["one"]][m]["mean"] - ev["policies"][ev["zero"]][m]["mean"]
    lo, hi = (1 + d / gap for d in paired["ci95"])
    return f" [{fmt(lo, 2)}, {fmt(hi, 2)}]"


def costs_markdown(doc: dict[str, Any]) -> str:
    """Per learner and scenario: the environment steps of a run and the training wall time of
    each seed's run (seconds, on the machine and load of the run)."""
    scenarios = doc["config"]["scenarios"]
    lines = ["| learner | " + " | ".join(scenarios) + " |", "|" + "---|" * (len(scenarios) + 1)]
    for learner in doc["config"]["learners"]:
        cells = []
        for sc in scenarios:
            cell = doc["cells"].get(learner, {}).get(sc)
            if cell is None:
                cells.append("-")
                continue
            steps = ", ".join(f"{s:,}" for s in sorted(set(cell["env_steps"])))
            times = " / ".join(f"{t:.0f}" for t in cell["train_seconds"])
            cells.append(f"{steps} steps; {times} s")
        lines.append("| " + " | ".join([learner, *cells]) + " |")
    return "\n".join(lines)


UPKEEP = ("failures", "maintenance", "availability")
"""Per-episode means of v1 (:func:`baselines.harness.evaluate_availability`)."""


def upkeep_markdown(doc: dict[str, Any]) -> str:
    """On the v1 scenarios: failures and maintenance visits per episode and the availability,
    the learners' as the mean over seeds, next to the baselines': how each one runs the fleet."""
    scenarios = [sc for sc in doc["config"]["scenarios"] if common.SCENARIOS[sc].is_v1]
    if not scenarios:
        return ""
    lines = ["| policy (failures / maintenance / availability) | " + " | ".join(scenarios) + " |",
             "|" + "---|" * (len(scenarios) + 1)]  # fmt: skip

    def text(values: Mapping[str, float]) -> str:
        return (
            f"{values['failures']:.1f} / {values['maintenance']:.1f} / {values['availability']:.2f}"
        )

    for learner in doc["config"]["learners"]:
        cells = []
        for sc in scenarios:
            cell = doc["cells"].get(learner, {}).get(sc)
            per = cell and cell["per_episode"]
            cells.append(
                text({k: float(sum(per[k]) / len(per[k])) for k in UPKEEP}) if per else "-"
            )
        lines.append("| " + " | ".join([learner, *cells]) + " |")
    names: list[str] = []
    for sc in scenarios:
        names += [n for n in doc["baselines"][sc]["evaluation"]["policies"] if n not in names]
    for n in names:
        rows = [doc["baselines"][sc]["evaluation"]["policies"].get(n) for sc in scenarios]
        lines.append("| " + " | ".join([n, *(text(r) if r else "" for r in rows)]) + " |")
    return "\n".join(lines)


def parse_python(values: Sequence[str]) -> dict[str, str]:
    out = {}
    for v in values:
        name, sep, path = v.partition("=")
        if not sep or name not in LEARNERS or not path:
            raise SystemExit(
                f"--python {v!r}: expected LEARNER=PATH with LEARNER in {list(LEARNERS)}"
            )
        out[name] = path
    return out


def default_learners(pythons: Mapping[str, str]) -> list[str]:
    """``--learners`` when not given: every learner of this interpreter's environment, and every
    learner ``--python`` gives an interpreter (``ppo_rllib``: the rllib venv's)."""
    return [n for n, lr in LEARNERS.items() if lr.default or n in pythons]


def main(argv: Sequence[str] | None = None) -> int:
    p = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    p.add_argument("--learners", nargs="+", default=None, choices=list(LEARNERS),
                   help="default: " + " ".join(default_learners({}))
                   + " and every learner --python names")  # fmt: skip
    p.add_argument("--scenarios", nargs="+", default=None, choices=list(common.SCENARIOS),
                   help="default " + " ".join(TABLE_SCENARIOS)
                   + " (reduced: every scenario)")  # fmt: skip
    p.add_argument("--seeds", nargs="+", type=int, default=None, help="default 0 1 2 (reduced: 0)")
    p.add_argument("--steps-scale", type=float, default=1.0,
                   help="multiply every learner's step budget (default 1)")  # fmt: skip
    p.add_argument("--episodes", type=int, default=None, help="default 1000 (reduced: 20)")
    p.add_argument("--eval-seed", type=int, default=common.DEFAULT_EVAL_SEED)
    p.add_argument("--runs-dir", type=Path, default=None,
                   help="cell JSONs (default runs/marl, reduced: runs/marl-reduced)")  # fmt: skip
    p.add_argument("--out", type=Path, default=None,
                   help="aggregate (default results/marl_learners.json, reduced: "
                        "<runs-dir>/marl_learners.json)")  # fmt: skip
    p.add_argument("--overwrite", action="store_true", help="replace an existing --out")
    p.add_argument("--extend", type=Path, default=None, metavar="TABLE",
                   help="add --seeds to this table made earlier (same settings)")  # fmt: skip
    p.add_argument("--jobs", type=int, default=1,
                   help="cells trained at a time, one process each (default 1)")  # fmt: skip
    p.add_argument("--python", nargs="*", default=[], metavar="LEARNER=PATH")
    p.add_argument("--reduced", action="store_true", help="tiny budgets, one seed, 20 episodes")
    p.add_argument("--action-encoding", choices=common.ACTION_ENCODINGS,
                   default=common.DEFAULT_ACTION_ENCODING,
                   help="every cell's --action-encoding (default "
                        f"{common.DEFAULT_ACTION_ENCODING!r})")  # fmt: skip
    args = p.parse_args(argv)
    reduced = args.reduced
    args.seeds = args.seeds or ([0] if reduced else list(FULL_SEEDS))
    args.scenarios = args.scenarios or list(common.SCENARIOS if reduced else TABLE_SCENARIOS)
    if args.episodes is None:  # not `or`: --episodes 0 is refused, not replaced by the default
        args.episodes = REDUCED_EPISODES if reduced else common.DEFAULT_EVAL_EPISODES
    args.runs_dir = args.runs_dir or Path("runs/marl-reduced" if reduced else "runs/marl")
    args.out = args.out or (
        args.runs_dir / "marl_learners.json" if reduced else Path("results/marl_learners.json")
    )
    if min(args.seeds) < 0 or args.eval_seed < 0:
        p.error("seeds and --eval-seed must be >= 0")
    if args.episodes < 1:
        p.error(f"--episodes must be >= 1, got {args.episodes}")
    if not (math.isfinite(args.steps_scale) and args.steps_scale > 0):
        p.error(f"--steps-scale must be a finite number > 0, got {args.steps_scale}")
    if args.jobs < 1:
        p.error(f"--jobs must be >= 1, got {args.jobs}")
    for name in ("learners", "scenarios", "seeds"):
        values = getattr(args, name) or []
        if len(set(values)) != len(values):  # a seed twice would count twice in its interval
            p.error(f"--{name} names {sorted({v for v in values if values.count(v) > 1})} twice")
    problem = output_problem(args.out, args.overwrite)
    if problem:  # before hours of cells, not after
        p.error(f"--out {problem}")
    pythons = parse_python(args.python)
    for name, interpreter in pythons.items():
        if shutil.which(interpreter) is None:
            p.error(f"--python {name}={interpreter}: no executable interpreter there")
    args.learners = args.learners or default_learners(pythons)
    config = {
        "learners": args.learners, "scenarios": args.scenarios, "seeds": args.seeds,
        "episodes": args.episodes, "eval_seed": args.eval_seed, "reduced": reduced,
        "steps_scale": args.steps_scale, "action_encoding": args.action_encoding,
        "score": "(m - m_zero) / (m_one - m_zero) on the same episodes; zero: equal "
        "(v1: equal+rtf), one: oracle (v1: oracle+life10; prescriptive: the bound)",
    }  # fmt: skip
    prev: dict[str, Any] | None = None
    if args.extend is not None:
        try:
            prev = json.loads(args.extend.read_text())
        except (OSError, ValueError) as err:
            p.error(f"--extend {args.extend}: cannot read a table there ({err})")
        why = extend_problem(prev, config)
        if why:
            p.error(f"--extend {args.extend} {why}")
    plan = []  # (learner, scenario, steps), the cells of the runnable ones
    not_run: dict[str, dict[str, str]] = {}
    for name in args.learners:
        learner = LEARNERS[name]
        budget = learner.reduced_steps if reduced else learner.full_steps
        for sc in args.scenarios:
            if sc in learner.not_run:
                not_run.setdefault(name, {})[sc] = learner.not_run[sc]
            else:
                plan.append((learner, sc, max(1, round(budget * args.steps_scale))))
    for learner, sc, steps in plan:  # every existing cell is checked before any cell trains
        for seed in args.seeds:
            path = cell_path(args.runs_dir, learner.name, sc, seed)
            if path.exists():
                try:
                    record = read_cell(path)
                except ValueError as err:
                    p.error(f"{err}; move it away to run the cell again")
                mismatch = cell_mismatch(record, learner, sc, seed, steps, args)
                if mismatch:
                    p.error(f"{path}: {mismatch}; move it away or pass its settings")
    t0 = time.perf_counter()
    tasks = [(lr, sc, steps, seed) for lr, sc, steps in plan for seed in args.seeds]
    with ThreadPoolExecutor(args.jobs) as pool:  # each cell is its own process
        done = list(pool.map(lambda t: run_cell(pythons.get(t[0].name, sys.executable), t[0],
                                                t[1], t[3], t[2], args), tasks))  # fmt: skip
    results = dict(zip([(t[0].name, t[1], t[3]) for t in tasks], done, strict=True))
    cells: dict[str, dict[str, Any]] = {}
    for learner, sc, _ in plan:
        records, failures = [], []
        for seed in args.seeds:
            path, failed = results[learner.name, sc, seed]
            if failed:
                failures.append(f"seed {seed}: {failed}")
                continue
            try:
                records.append(read_cell(path))
            except ValueError as err:  # a learner script that wrote something else
                failures.append(f"seed {seed}: {err}")
        if failures:
            not_run.setdefault(learner.name, {})[sc] = "failed: " + " | ".join(failures)
        elif records:
            if prev is not None and sc in prev["cells"].get(learner.name, {}):
                records = sorted(split(prev["cells"][learner.name][sc]) + records,
                                 key=lambda r: r["seed"])  # fmt: skip
            cells.setdefault(learner.name, {})[sc] = aggregate(records)
    failed = {f"{lr}/{sc}": why for lr, d in not_run.items() for sc, why in d.items()
              if why.startswith("failed")}  # fmt: skip
    if prev is not None and failed:  # the earlier table stays whole; the cells made are kept
        p.exit(1, f"{p.prog}: not extending {args.extend}: {failed}\n")
    baselines = {
        sc: baseline_rows(common.SCENARIOS[sc], args.episodes, args.eval_seed)
        for sc in args.scenarios
    }
    earlier: list[dict[str, Any]] = []
    if prev is not None:
        # through JSON, as the earlier table's floats were written and read
        if _without_timing(json.loads(json.dumps(baselines))) != _without_timing(prev["baselines"]):
            p.exit(
                1,
                f"{p.prog}: not extending {args.extend}: its baselines are not this run's "
                "on the same episodes (another version of the env or the baselines)\n",
            )
        earlier = [*prev.get("earlier", []), {k: prev.get(k) for k in ("command", "wall_seconds")}
                   | {"seeds": prev["config"]["seeds"]}]  # fmt: skip
        config["seeds"] = sorted([*prev["config"]["seeds"], *args.seeds])
    doc = {
        "command": common.command_line("benchmarks.marl.run_table", argv),
        "config": config,
        **({"earlier": earlier} if earlier else {}),
        "cells": cells,
        "not_run": not_run,
        "baselines": baselines,
        "wall_seconds": round(time.perf_counter() - t0, 1),
    }
    # replace=False: never one that appeared since the check
    write_file(args.out, json.dumps(doc, indent=2, allow_nan=False) + "\n", replace=args.overwrite)
    print(markdown(doc))
    print()
    print(costs_markdown(doc))
    print()
    print(upkeep_markdown(doc))
    runs = [t for d in cells.values() for c in d.values() for t in c["train_seconds"]]
    print(f"{len(runs)} runs, {sum(runs) / 3600:.2f} h of training in all (one core each)")
    print(f"wrote {args.out} ({doc['wall_seconds']} s)")
    any_failed = any(v.startswith("failed") for d in not_run.values() for v in d.values())
    notes = [f"{sc}: {n}: {why}" for sc, b in baselines.items() for n, why in b["notes"].items()]
    for note in notes:
        print(f"  allocator {note}", file=sys.stderr)
    return 1 if any_failed or notes else 0


if __name__ == "__main__":
    raise SystemExit(main())
