"""Tune the rules and the planner of ``uav_fleet_v1``'s ``prescriptive`` scenario, and read its
headroom off the paired evaluation.

    python scripts/calibrate_prescriptive.py --out results/prescriptive_calibration.json
    python -m baselines.evaluate --env uav_fleet_v1 --scenario prescriptive \\
        --episodes 1000 --seed 0 --out results/baselines-prescriptive.json
    python scripts/calibrate_prescriptive.py --headroom results/baselines-prescriptive.json

1. (``--out``) For each setting of :data:`CANDIDATES`, every family of :data:`FAMILIES` is
   tuned on ``--tune-episodes`` held-out episodes of ``--tune-seed`` (default 1; never the
   reporting seed 0) at 4, 8 and 12 UAVs: one knob per family for every fleet size, the one
   with the lowest controllable cost summed over the sizes. The same episodes *screen* the
   settings: the best planner's gain over the best rule on the grid, at 8 UAVs; the setting
   with the largest is chosen. The JSON holds every grid, the screening and the chosen
   setting's picks, which ``baselines.registry.TUNED_POLICIES["prescriptive"]`` lists and whose
   parameters ``SCENARIOS["prescriptive"]`` holds (a test checks both).
2. The evaluation (the second command) runs the picks, the untuned policies and the ``bound``
   on 1000 paired episodes of seed 0.
3. (``--headroom``) From its JSON, per fleet size: the best rule (every non-privileged policy
   that is not a planner), the best planner (``lookahead...``, ``rollout...``), the planner's
   gain as a share of the rule's controllable cost with its paired 95 % CI, and how far each
   is from the bound. The issue's goal, at 8 UAVs: the planner >= 10 % below the rule's cost,
   its CI above 0.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import shlex
import sys
import time
from pathlib import Path
from typing import Any

from baselines.harness import evaluate_availability
from baselines.registry import make_fleet_policy
from baselines.results_io import at_least, output_problem, write_file
from uav_fleet_env.core.maintenance import MaintenanceParams, scenario_params

SCENARIO = "prescriptive"
FLEET_SIZES = (4, 8, 12)
CANDIDATES: dict[str, dict[str, Any]] = {
    "probe costs": {"maintenance_cost": 300.0},
    "cheap visits": {"maintenance_cost": 100.0},
}
"""Settings of ``prescriptive`` screened (overrides of ``SCENARIOS["prescriptive"]``, spelled
out so the script screens the same settings whatever that holds now): the probe's costs
(``maintenance``'s, where a visit costs five times the distance its downtime loses in a surge),
and a visit that costs about what its downtime in a surge does, where its timing matters as
much as its count."""
FAMILIES: dict[str, tuple[str, ...]] = {
    "wear_aware+life": tuple(f"{k}" for k in (10, 15, 20, 25, 30, 35)),
    "stagger+life": tuple(f"{k}" for k in (15, 20, 25, 30)),
    "wear_aware+deadline": tuple(f"{k}" for k in (2, 3, 5, 8, 10, 15, 20)),
    "wear_aware+lull": tuple(f"{a}/surge{b}" for a in (5, 10, 20, 30) for b in (5, 10, 20, 30)),
    "wear_aware+group": tuple(f"{a}/{a + d}" for a in (5, 10, 15, 20) for d in (5, 10, 20)),
    "lookahead+margin": tuple(f"{k}" for k in (1, 2, 3, 4, 6)),
    "oracle+life": tuple(f"{k}" for k in (2, 4, 6, 10, 15)),
    "oracle_lookahead+margin": tuple(f"{k}" for k in (0.5, 1, 2, 3)),
}
"""The families tuned and their knobs (the text after the family's name)."""
PLANNERS = ("lookahead", "rollout")
"""Policy name prefixes of planners (every other non-privileged policy is a rule)."""
GOAL = 0.10
GOAL_FLEET = 8
"""The fleet size of the goal, and of the screening that chooses the setting."""


def tune(params: MaintenanceParams, episodes: int, seed: int) -> dict[str, Any]:
    """The grid (mean controllable cost by family, policy and fleet size) and the picks."""
    grid: dict[str, dict[str, dict[int, float]]] = {}
    picks: dict[str, str] = {}
    for fam, knobs in FAMILIES.items():
        names = [f"{fam}{k}" for k in knobs]
        grid[fam] = {name: {} for name in names}
        for n in FLEET_SIZES:
            t0 = time.perf_counter()
            res = evaluate_availability(names, n, params, episodes, seed)
            for name in names:
                grid[fam][name][n] = float(res[name].controllable_cost.mean())
            print(f"  {fam} N={n}: {time.perf_counter() - t0:.0f} s", flush=True)
        picks[fam] = min(names, key=lambda name: sum(grid[fam][name].values()))
        print(f"{fam}: {picks[fam]}", flush=True)
    return {"grid": grid, "picks": picks, "screening": screen(grid)}


def screen(grid: dict[str, dict[str, dict[int, float]]]) -> dict[int, dict[str, Any]]:
    """Per fleet size, the best rule and the best planner of the tuning grid and the planner's
    gain as a share of the rule's cost."""
    out: dict[int, dict[str, Any]] = {}
    for n in FLEET_SIZES:
        cost = {name: by_n[n] for fam in grid.values() for name, by_n in fam.items()}
        public = [x for x in cost if not make_fleet_policy(x).privileged]
        rule = min((x for x in public if not is_planner(x)), key=cost.__getitem__)
        planner = min((x for x in public if is_planner(x)), key=cost.__getitem__)
        out[n] = {"rule": rule, "planner": planner,
                  "gain": (cost[rule] - cost[planner]) / cost[rule]}  # fmt: skip
    return out


def is_planner(name: str) -> bool:
    return name.split("+")[0].removeprefix("oracle_") in PLANNERS


def headroom(doc: dict[str, Any]) -> dict[int, dict[str, Any]]:
    """Per fleet size of a ``baselines.evaluate`` document: the best rule and planner, the
    planner's gain in controllable cost (paired, as a share of the rule's) and the bound."""
    out: dict[int, dict[str, Any]] = {}
    for n in sorted({r["n_uavs"] for r in doc["results"]}):
        rows = {r["policy"]: r for r in doc["results"] if r["n_uavs"] == n}
        cost = {name: r["controllable_cost_mean"] for name, r in rows.items()}
        public = [x for x in rows if not rows[x]["privileged"]]
        rules = [x for x in public if not is_planner(x)]
        planners = [x for x in public if is_planner(x)]
        if not rules or not planners or "bound" not in rows:
            raise ValueError(f"N={n}: the document needs rules, a planner and the bound")
        rule = min(rules, key=cost.__getitem__)
        planner = min(planners, key=cost.__getitem__)
        pair = next(
            p for p in doc["paired"]
            if p["n_uavs"] == n and p["policy"] == planner and p["vs"] == rule
        )  # fmt: skip
        # the missions' distance is the same for every policy: a return gained is a cost saved
        lo, hi = pair["diff_ci95"]
        out[n] = {
            "rule": rule,
            "rule_cost": cost[rule],
            "planner": planner,
            "planner_cost": cost[planner],
            "bound_cost": cost["bound"],
            "gain": pair["diff_mean"] / cost[rule],
            "gain_ci95": [lo / cost[rule], hi / cost[rule]],
            "rule_above_bound": cost[rule] / cost["bound"] - 1,
            "planner_above_bound": cost[planner] / cost["bound"] - 1,
        }
    return out


def headroom_table(rows: dict[int, dict[str, Any]]) -> str:
    lines = [
        "| UAVs | best rule | its cost | best planner | its cost | planner's gain [95 % CI] "
        "| bound's cost |",
        "|---|---|---|---|---|---|---|",
    ]
    for n, r in rows.items():
        lo, hi = r["gain_ci95"]
        lines.append(
            f"| {n} | `{r['rule']}` | {r['rule_cost']:.0f} | `{r['planner']}` | "
            f"{r['planner_cost']:.0f} | {100 * r['gain']:+.1f} % [{100 * lo:+.1f}, "
            f"{100 * hi:+.1f}] | {r['bound_cost']:.0f} |"
        )
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    group = parser.add_mutually_exclusive_group(required=True)
    group.add_argument("--out", type=Path, help="tune, and write the grid and picks here")
    group.add_argument("--headroom", type=Path, help="a baselines.evaluate JSON: its headroom")
    parser.add_argument("--tune-episodes", type=at_least(1), default=200)
    parser.add_argument("--tune-seed", type=at_least(1), default=1, help=">= 1 (0 reports)")
    parser.add_argument("--overwrite", action="store_true")
    args = parser.parse_args(argv)
    if args.headroom is not None:
        try:
            rows = headroom(json.loads(args.headroom.read_text()))
        except (OSError, UnicodeDecodeError, json.JSONDecodeError) as err:
            parser.error(f"--headroom {args.headroom}: not a readable JSON document ({err})")
        except (KeyError, TypeError, ValueError) as err:
            parser.error(f"--headroom {args.headroom}: not a baselines.evaluate document ({err})")
        print(headroom_table(rows))
        r8 = rows.get(GOAL_FLEET)
        if r8 is not None:
            met = r8["gain"] >= GOAL and r8["gain_ci95"][0] > 0
            print(f"goal (8 UAVs: planner >= {GOAL:.0%} below the rule, CI above 0): "
                  f"{'met' if met else 'not met'}")  # fmt: skip
        return
    problem = output_problem(args.out, args.overwrite)
    if problem:
        parser.error(f"--out {problem}")
    for fam, knobs in FAMILIES.items():
        for k in knobs:
            make_fleet_policy(f"{fam}{k}")  # a typo in the grid fails before hours of work
    t0 = time.perf_counter()
    candidates: dict[str, Any] = {}
    for name, overrides in CANDIDATES.items():
        print(f"{name}: {overrides}", flush=True)
        params = scenario_params(SCENARIO, **overrides)
        candidates[name] = {"params": dataclasses.asdict(params),
                            **tune(params, args.tune_episodes, args.tune_seed)}  # fmt: skip
        shown = {n: f"{100 * r['gain']:+.1f} %" for n, r in candidates[name]["screening"].items()}
        print(f"{name}: screened planner gain {shown}", flush=True)
    chosen = max(candidates, key=lambda c: candidates[c]["screening"][GOAL_FLEET]["gain"])
    doc = {
        "command": shlex.join(["python", "scripts/calibrate_prescriptive.py", *sys.argv[1:]]),
        "scenario": SCENARIO,
        "n_uavs_list": list(FLEET_SIZES),
        "tune_episodes": args.tune_episodes,
        "tune_seed": args.tune_seed,
        "metric": "mean controllable cost (distance not flown + repair + maintenance costs)",
        "candidates": candidates,
        "chosen": chosen,
        "picks": candidates[chosen]["picks"],
        "wall_seconds": round(time.perf_counter() - t0, 1),
    }
    write_file(args.out, json.dumps(doc, indent=1) + "\n", replace=args.overwrite)
    print(f"chosen: {chosen}; picks: {list(candidates[chosen]['picks'].values())}")


if __name__ == "__main__":
    main()
