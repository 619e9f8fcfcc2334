"""Command line: paired evaluation of the baselines over fleet sizes and mission distances.

    python -m baselines.evaluate --n-uavs-list 4 8 12 --max-distances 200 100 \\
        --episodes 1000 --seed 0 --out results/baselines.json [--policies ...] [--overwrite]
        [--plots DIR]
    python -m baselines.evaluate --env uav_fleet_v1 --scenario maintenance \\
        --n-uavs-list 4 8 12 --episodes 1000 --seed 0 --out results/baselines-v1-maintenance.json

Writes one JSON file: ``config``, ``version`` (``uav_fleet_env.__version__``), ``command``, and
``results`` (one record per fleet size x max distance x policy: ``missions_mean``,
``missions_std``, ``missions_ci95``, the paper's count, distance, first-failure shares) and
``paired`` (every ordered pair of policies: ``diff_mean`` = policy - vs in successful missions,
``diff_ci95``), and prints the markdown table of the README. An existing output file is never
overwritten without ``--overwrite``; the committed ``results/*.json`` of the repository are
refused with a pointer to ``--out runs/<name>.json`` instead. Also installed as
``uav-fleet-baselines``.

With ``--env uav_fleet_v1`` the policies are ``<allocation>+<maintenance rule>`` names of
:mod:`baselines.availability` (default: its tuned set for ``--scenario``; the privileged ones
start with ``oracle``), each record holds the episode ``return`` (distance flown on completed
missions minus repair and maintenance costs) and its parts, failures, maintenance visits,
availability and the policy's compute time per decision, and ``paired`` the paired differences
of the returns.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import re
import shlex
import sys
import time
from collections.abc import Callable, Mapping, Sequence
from functools import partial
from pathlib import Path
from typing import Any

import numpy as np

import uav_fleet_env
from uav_fleet_env.core.maintenance import scenario_params
from uav_fleet_env.core.params import MissionParams

from .availability import FORECAST_RULES, FleetPolicy
from .bound import BOUND
from .harness import (
    DEFAULT_MAX_CYCLES,
    AvailabilityMetrics,
    EvaluationResult,
    evaluate,
    evaluate_availability,
    paired,
    summary_records,
)
from .registry import DEFAULT_POLICIES, POLICIES, default_policies, make_fleet_policy, make_policies
from .results_io import output_problem, write_file

ENVS = ("uav_fleet_v0", "uav_fleet_v1")
TABLE_PAIRS = (
    ("wear_aware", "proportional"),
    ("wear_aware_tuned", "wear_aware"),
    ("oracle", "wear_aware_tuned"),
)
"""Paired differences printed next to the table (the README's), where both policies ran."""


def _positive_int(text: str) -> int:
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not an integer") from None
    if value < 1:
        raise argparse.ArgumentTypeError(f"{value} must be >= 1")
    return value


def _seed(text: str) -> int:
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not an integer") from None
    if value < 0:  # np.random.SeedSequence takes non-negative integers only
        raise argparse.ArgumentTypeError(f"{value} must be >= 0")
    return value


def _positive_float(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not a number") from None
    if not value > 0 or value == float("inf"):
        raise argparse.ArgumentTypeError(f"{value} must be a positive finite distance")
    return value


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog=_console_prog("python -m baselines.evaluate"),
        description="Paired evaluation of UAV fleet allocation policies (common random numbers). "
        "Prints the results table and writes the JSON. Also installed as uav-fleet-baselines.",
    )
    p.add_argument(
        "--env",
        choices=ENVS,
        default=ENVS[0],
        help="uav_fleet_v0 (the paper's task) or uav_fleet_v1 (availability changes); "
        "default: %(default)s",
    )
    p.add_argument(
        "--scenario",
        default=None,
        help="uav_fleet_v1 only: attrition, repair, maintenance or prescriptive (default: "
        "maintenance)",
    )
    p.add_argument("--n-uavs-list", type=_positive_int, nargs="+", default=[4, 8, 12],
                   help="UAVs per fleet, one evaluation each (default: 4 8 12)")  # fmt: skip
    p.add_argument(
        "--max-distances",
        type=_positive_float,
        nargs="+",
        default=None,
        help="upper ends of the mission distance (distance units; default: 200 100 for "
        "uav_fleet_v0, 200 for uav_fleet_v1)",
    )
    p.add_argument(
        "--episodes",
        type=_positive_int,
        default=1000,
        help="paired episodes per fleet size (default: 1000)",
    )
    p.add_argument(
        "--seed", type=_seed, default=0, help="root seed of the episode seeds (>= 0; default: 0)"
    )
    p.add_argument(
        "--policies",
        nargs="+",
        default=None,
        help=f"uav_fleet_v0: registry names (default: {' '.join(DEFAULT_POLICIES)}; known: "
        f"{', '.join(POLICIES)}); uav_fleet_v1: <allocation>+<rule> names (default: the "
        "scenario's tuned set, baselines.availability)",
    )
    p.add_argument(
        "--max-cycles",
        type=_positive_int,
        default=None,
        help=f"uav_fleet_v0: truncate episodes after this many missions (default: "
        f"{DEFAULT_MAX_CYCLES}); uav_fleet_v1 episodes end at the scenario's horizon",
    )
    p.add_argument("--out", type=Path, required=True, help="JSON file to write")
    p.add_argument("--overwrite", action="store_true", help="replace an existing --out file")
    p.add_argument("--plots", type=Path, default=None, help="also write PNG figures here")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    return p


def _check_args(parser: argparse.ArgumentParser, args: argparse.Namespace) -> None:
    if args.env == "uav_fleet_v0":
        if args.scenario is not None:
            parser.error("--scenario is for --env uav_fleet_v1 (uav_fleet_v0 has no scenarios)")
        args.max_distances = args.max_distances or [200.0, 100.0]
        args.policies = args.policies or list(DEFAULT_POLICIES)
        args.max_cycles = args.max_cycles or DEFAULT_MAX_CYCLES
        unknown = [n for n in args.policies if n not in POLICIES]
        if unknown:
            parser.error(f"unknown policy name(s) {unknown}; known: {sorted(POLICIES)}")
    else:
        from uav_fleet_env.core.maintenance import scenario_params

        args.scenario = args.scenario or "maintenance"
        try:
            params = scenario_params(args.scenario)
            args.policies = args.policies or default_policies(args.scenario, params.preventive)
            for name in args.policies:
                if name == BOUND:
                    if not params.repairable:
                        raise ValueError(f"{BOUND}: scenario {args.scenario!r} renews no UAV")
                    continue
                rule = make_fleet_policy(name)
                if getattr(rule, "rule", None) in FORECAST_RULES and params.demand is None:
                    raise ValueError(
                        f"{name} reads the demand forecast; scenario {args.scenario!r} has none "
                        "(use --scenario prescriptive)"
                    )
        except (ValueError, TypeError) as err:
            parser.error(str(err))
        args.max_distances = args.max_distances or [200.0]
        if args.max_cycles is not None:
            parser.error("--max-cycles is for uav_fleet_v0 (a v1 episode lasts its horizon)")
        if args.plots is not None:
            parser.error("--plots is for uav_fleet_v0 (notebooks/availability_comparison.ipynb "
                         "plots uav_fleet_v1)")  # fmt: skip
    if len(set(args.policies)) != len(args.policies):
        parser.error(f"--policies lists a name twice: {args.policies}")
    problem = output_problem(args.out, args.overwrite)
    if problem:
        parser.error(f"--out {problem}")
    if args.plots is not None:
        problem = output_problem(args.plots, directory=True)
        if problem:
            parser.error(f"--plots {problem}")


def _console_prog(default: str) -> str:
    """``uav-fleet-baselines`` in ``--help`` when started as that console script."""
    name = Path(sys.argv[0]).name if sys.argv and sys.argv[0] else ""
    return name if name.startswith("uav-fleet-") else default


def run(args: argparse.Namespace, command: str) -> tuple[dict[str, Any], list[EvaluationResult]]:
    """Evaluate every configuration of ``args``: the JSON document and the full results."""
    from tqdm.auto import tqdm

    if args.env == "uav_fleet_v1":
        return availability_document(args, command), []

    configs = [(n, d) for n in args.n_uavs_list for d in args.max_distances]
    total = len(configs) * len(args.policies) * args.episodes
    results: list[EvaluationResult] = []
    t0 = time.perf_counter()
    with tqdm(total=total, unit="episode", disable=args.no_progress) as bar:
        for n, d in configs:
            bar.set_description(f"N={n} D<{d:g}")
            results.append(
                evaluate(
                    make_policies(args.policies),
                    n_uavs=n,
                    max_distance=d,
                    episodes=args.episodes,
                    seed=args.seed,
                    max_cycles=args.max_cycles,
                    progress=bar.update,
                )
            )
    return document(results, args, command, time.perf_counter() - t0), results


def document(
    results: Sequence[EvaluationResult], args: argparse.Namespace, command: str, seconds: float
) -> dict[str, Any]:
    return {
        "config": {
            "n_uavs_list": list(args.n_uavs_list),
            "max_distances": list(args.max_distances),
            "episodes": args.episodes,
            "seed": args.seed,
            "policies": list(args.policies),
            "max_cycles": args.max_cycles,
            "missions": "successful missions; the paper's count (adds the failing one) is "
            "missions_paper_*",
        },
        "version": uav_fleet_env.__version__,
        "command": command,
        "wall_seconds": round(seconds, 1),
        **records(results),
    }


def records(results: Sequence[EvaluationResult]) -> dict[str, list[dict[str, Any]]]:
    """``{"results": [...], "paired": [...]}`` of several configurations (for markdown_table)."""
    return {
        "results": [rec for r in results for rec in r.results_records()],
        "paired": [rec for r in results for rec in r.paired_records()],
    }


def markdown_table(doc: dict[str, Any], key_pairs: Sequence[tuple[str, str]] = ()) -> str:
    """README table: missions (successful) mean ± 95 % CI half-width per policy and config.

    ``key_pairs``: ``(policy, vs)`` paired differences to add as columns, when present.
    """
    rows: dict[tuple[int, float], dict[str, str]] = {}
    policies: list[str] = []
    for r in doc["results"]:
        lo, hi = r["missions_ci95"]
        cell = f"{r['missions_mean']:.1f}" + ("" if lo is None else f" ± {(hi - lo) / 2:.1f}")
        rows.setdefault((r["n_uavs"], r["max_distance"]), {})[r["policy"]] = cell
        if r["policy"] not in policies:
            policies.append(r["policy"])
    diffs = {(p["n_uavs"], p["max_distance"], p["policy"], p["vs"]): p for p in doc["paired"]}
    heads = ["fleet", "max distance", *policies, *(f"{a} − {b}" for a, b in key_pairs)]
    lines = ["| " + " | ".join(heads) + " |", "|" + "---|" * len(heads)]
    for (n, d), cells in sorted(rows.items(), key=lambda kv: (-kv[0][1], kv[0][0])):
        extra = []
        for a, b in key_pairs:
            p = diffs.get((n, d, a, b))
            if p is None:
                extra.append("")
            else:
                lo, hi = p["diff_ci95"]
                extra.append(f"{p['diff_mean']:+.2f} [{lo:+.2f}, {hi:+.2f}]" if lo is not None
                             else f"{p['diff_mean']:+.2f}")  # fmt: skip
        row = [str(n), f"{d:g}", *(cells.get(p, "") for p in policies), *extra]
        lines.append("| " + " | ".join(row) + " |")
    return "\n".join(lines)


def main(argv: Sequence[str] | None = None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    parser = build_parser()
    args = parser.parse_args(argv)
    _check_args(parser, args)
    command = shlex.join(["python", "-m", "baselines.evaluate", *argv])
    try:
        doc, results = run(args, command)
    except ValueError as err:  # the simulator's and harness's limits (memory), named
        parser.error(str(err))
    try:
        write_file(args.out, json.dumps(doc, indent=1) + "\n")
    except OSError as err:
        parser.error(str(err))
    if args.env == "uav_fleet_v1":
        print(availability_table(doc))
    else:
        pairs = [(a, b) for a, b in TABLE_PAIRS if a in args.policies and b in args.policies]
        print(markdown_table(doc, pairs))
    print(f"wrote {args.out}")
    if args.plots is not None:
        from .plots import save_all

        for path in save_all(results, args.plots):
            print(f"wrote {path}")
    return 0


# -- the command line's document (``python -m baselines.evaluate --env uav_fleet_v1``) ----------
def family(name: str) -> str:
    """A policy name without its knob (``wear_aware+life10`` -> ``wear_aware+life``)."""
    return re.sub(r"[0-9.]+(?:/(?:surge)?[0-9.]+)?$", "", name)


def availability_records(
    results: Mapping[str, AvailabilityMetrics], n_uavs: int, scenario: str, max_distance: float,
    policies: Mapping[str, FleetPolicy | str] | None = None,
) -> dict[str, list[dict[str, Any]]]:  # fmt: skip
    """``{"results": [...], "paired": [...]}`` of one configuration (every ordered pair);
    ``policies``: the ones flown, where a name is not the registry's (a trained allocator)."""
    key = {"n_uavs": n_uavs, "scenario": scenario, "max_distance": max_distance}
    rows = []
    for row in summary_records(results):
        name = row.pop("policy")
        flown = policies.get(name) if policies is not None else None
        if name == BOUND or isinstance(flown, str):  # the bound reads the hidden state
            privileged = True
        else:
            privileged = (flown if flown is not None else make_fleet_policy(name)).privileged
        rows.append({**key, "policy": name, "family": family(name),
                     "privileged": privileged, **row})  # fmt: skip
    if BOUND in results and "equal+rtf" in results:
        # normalised on the bound: run-to-failure 0, the bound 1
        floor, top = results["equal+rtf"].ret.mean(), results[BOUND].ret.mean()
        for row in rows:
            row["score"] = (row["ret_mean"] - floor) / (top - floor)
    pairs = []
    for a, ma in results.items():
        for b, mb in results.items():
            if a != b:
                d = paired(ma, mb)
                pairs.append({**key, "policy": a, "vs": b, "diff_mean": d.mean,
                              "diff_ci95": list(d.ci95)})  # fmt: skip
    return {"results": rows, "paired": pairs}


def _done(n: int, d: float, t0: float, name: str) -> None:
    print(f"N={n} D<{d:g}: {name} done ({time.perf_counter() - t0:.0f} s)", flush=True)


def availability_document(
    args: Any, command: str, more: Callable[[int], dict[str, FleetPolicy]] | None = None
) -> dict[str, Any]:
    """The JSON document of ``baselines.evaluate --env uav_fleet_v1`` (same shape as v0's);
    ``more(n)``: policies of fleet size ``n`` (trained allocators, ``allocator.evaluate``) on the
    same episodes, each also named in ``args.policies`` (its place in the document)."""
    params = scenario_params(args.scenario)
    t0 = time.perf_counter()
    out: dict[str, list[dict[str, Any]]] = {"results": [], "paired": []}
    for n in args.n_uavs_list:
        for d in args.max_distances:
            mission = MissionParams(max_distance=d)
            extra = more(n) if more is not None else {}
            rules: dict[str, FleetPolicy | str] = {
                name: extra.get(name) or (BOUND if name == BOUND else make_fleet_policy(name))
                for name in args.policies
            }
            res = evaluate_availability(
                rules,
                n,
                params,
                args.episodes,
                args.seed,
                mission=mission,
                progress=None if args.no_progress else partial(_done, n, d, time.perf_counter()),
            )
            recs = availability_records(res, n, args.scenario, d, rules)
            out["results"] += recs["results"]
            out["paired"] += recs["paired"]
    return {
        "config": {
            "env": "uav_fleet_v1",
            "scenario": args.scenario,
            "scenario_params": dataclasses.asdict(params),
            "n_uavs_list": list(args.n_uavs_list),
            "max_distances": list(args.max_distances),
            "episodes": args.episodes,
            "seed": args.seed,
            "policies": list(args.policies),
            "return": "distance flown on completed missions minus repair and maintenance costs",
        },
        "version": uav_fleet_env.__version__,
        "command": command,
        "wall_seconds": round(time.perf_counter() - t0, 1),
        **out,
    }


def availability_table(doc: Mapping[str, Any]) -> str:
    """Markdown: return mean ± 95 % CI half-width per fleet size and policy family."""
    fams: list[str] = []
    rows: dict[tuple[int, float], dict[str, str]] = {}
    for r in doc["results"]:
        lo, hi = r["ret_ci95"]
        cell = (
            f"{r['ret_mean']:.0f} ± {(hi - lo) / 2:.0f}"
            if np.isfinite(lo)
            else f"{r['ret_mean']:.0f}"
        )
        rows.setdefault((r["n_uavs"], r["max_distance"]), {})[r["policy"]] = cell
        if r["policy"] not in fams:
            fams.append(r["policy"])
    head = ["fleet", "max distance", *fams]
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for (n, d), cells in sorted(rows.items()):
        lines.append(
            "| " + " | ".join([str(n), f"{d:g}", *(cells.get(f, "") for f in fams)]) + " |"
        )
    return "\n".join(lines)


if __name__ == "__main__":
    raise SystemExit(main())
