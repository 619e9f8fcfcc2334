"""Measure the headroom of ``uav_fleet_v1`` before anything trains on it.

    python scripts/calibrate_v1.py --out results/v1_calibration.json

For every scenario (and, for ``maintenance``, every candidate parameter setting of
``CANDIDATES``) and fleet size 4, 8 and 12:

1. tune each family of :data:`baselines.registry.FAMILIES` (its knob grid) on held-out
   episodes of ``--tune-seed`` (default 1; never the reporting seed 0): one knob per family
   for every fleet size, the one with the largest return summed over the fleet sizes. The same
   episodes *screen* the candidate settings: their headroom is read off the tuning grid (the
   best privileged policy of the grid against the best non-privileged one), and the setting with
   the largest screened headroom at 8 UAVs is the one chosen;
2. report, for each scenario's (chosen) setting, on ``--episodes`` paired episodes of seed 0,
   the best non-privileged policy, the
   privileged "ceiling" (the best ``oracle...`` policy: allocation and maintenance on the true
   remaining distance) and run-to-failure ``equal+rtf``, with the paired differences and their
   95 % CIs: *headroom* = (ceiling - best) / |best| and *gain* = (best - equal+rtf) /
   |equal+rtf| (where run-to-failure's return is near zero or negative, the gain's ratio says
   little: the paired difference is reported beside it).

The issue's goal (``maintenance`` at 8 UAVs): headroom >= 10 % with its CI above 0, and gain >=
10 %. The JSON records every setting tried, the tuning grid's returns, the picks and the
figures; ``baselines.registry.TUNED_KNOBS`` and ``uav_fleet_env.core.maintenance.SCENARIOS``
hold what was chosen.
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

from baselines.harness import evaluate_availability, paired
from baselines.registry import FAMILIES, UNTUNED, make_fleet_policy
from baselines.results_io import at_least, output_problem, write_file
from uav_fleet_env.core.maintenance import SCENARIOS, MaintenanceParams

FLEET_SIZES = (4, 8, 12)
CANDIDATES: dict[str, dict[str, Any]] = {
    # the values the scenario had before this calibration chose its costs (SCENARIOS holds the
    # chosen ones now): spelled out, so the script screens the same four settings as ever
    "placeholder": {"repair_cost": 400.0, "maintenance_cost": 50.0},
    "costly visits": {"repair_cost": 2000.0, "maintenance_cost": 300.0},
    "slow hangar": {
        "repair_time": 20,
        "maintenance_time": 6,
        "repair_cost": 1000.0,
        "maintenance_cost": 200.0,
    },
    "short range": {"uav_range": 40.0, "repair_cost": 1000.0, "maintenance_cost": 200.0},
}
"""Settings of ``maintenance`` tried (overrides of ``SCENARIOS["maintenance"]``)."""
GOAL = 0.10
CALIBRATED = ("attrition", "repair", "maintenance")
"""The scenarios this script calibrates (``prescriptive``: scripts/calibrate_prescriptive.py)."""


def tune(params: MaintenanceParams, episodes: int, seed: int) -> tuple[dict, dict]:
    """(knob per family, the grid's mean returns by family, knob and fleet size; the untuned
    policies as the family ``untuned``)."""
    grid: dict[str, dict[str, dict[int, float]]] = {"untuned": {name: {} for name in UNTUNED}}
    for n in FLEET_SIZES:
        res = evaluate_availability(list(UNTUNED), n, params, episodes, seed)
        for name in UNTUNED:
            grid["untuned"][name][n] = float(res[name].ret.mean())
    picks: dict[str, float] = {}
    for fam, (_, knobs) in FAMILIES.items():
        names = [f"{fam}{k:g}" for k in knobs]
        grid[fam] = {name: {} for name in names}
        for n in FLEET_SIZES:
            res = evaluate_availability(names, n, params, episodes, seed)
            for name in names:
                grid[fam][name][n] = float(res[name].ret.mean())
        best = max(names, key=lambda name: sum(grid[fam][name].values()))
        picks[fam] = knobs[names.index(best)]
    return picks, grid


def report(params: MaintenanceParams, names: list[str], episodes: int) -> dict[int, dict]:
    out: dict[int, dict] = {}
    for n in FLEET_SIZES:
        res = evaluate_availability(names, n, params, episodes, seed=0)
        mean = {name: float(m.ret.mean()) for name, m in res.items()}
        public = [x for x in names if not make_fleet_policy(x).privileged]
        ceilings = [x for x in names if make_fleet_policy(x).privileged]
        best = max(public, key=mean.__getitem__)
        ceiling = max(ceilings, key=mean.__getitem__)
        head, gain = paired(res[ceiling], res[best]), paired(res[best], res["equal+rtf"])
        out[n] = {
            "returns": mean,
            "failures": {x: float(m.failures.mean()) for x, m in res.items()},
            "maintenance": {x: float(m.maintenance.mean()) for x, m in res.items()},
            "availability": {x: float(m.availability.mean()) for x, m in res.items()},
            "seconds_per_decision": {x: m.seconds_per_decision for x, m in res.items()},
            "best": best,
            "ceiling": ceiling,
            "ceiling_minus_best": [head.mean, *head.ci95],
            "headroom": head.mean / abs(mean[best]),
            "best_minus_equal_rtf": [gain.mean, *gain.ci95],
            "gain": gain.mean / abs(mean["equal+rtf"]),
        }
        print(f"  N={n}: best {best} {mean[best]:.0f}, ceiling {ceiling} {mean[ceiling]:.0f} "
              f"(headroom {100 * out[n]['headroom']:+.1f} %, CI [{head.ci95[0]:+.0f}, "
              f"{head.ci95[1]:+.0f}]), equal+rtf {mean['equal+rtf']:.0f} (gain "
              f"{100 * out[n]['gain']:+.0f} %)", flush=True)  # fmt: skip
    return out


def screen(grid: dict) -> dict[int, dict[str, Any]]:
    """Per fleet size, the best privileged and non-privileged policy of the tuning grid."""
    out: dict[int, dict[str, Any]] = {}
    for n in FLEET_SIZES:
        scores = {name: by_n[n] for fam in grid.values() for name, by_n in fam.items()}
        public = {x: v for x, v in scores.items() if not make_fleet_policy(x).privileged}
        private = {x: v for x, v in scores.items() if make_fleet_policy(x).privileged}
        best, ceiling = max(public, key=public.__getitem__), max(private, key=private.__getitem__)
        out[n] = {"best": best, "ceiling": ceiling,
                  "headroom": (private[ceiling] - public[best]) / abs(public[best])}  # fmt: skip
    return out


def candidate(params: MaintenanceParams, tune_episodes: int, tune_seed: int) -> dict:
    """Tuning and screening of one setting (no report yet)."""
    if params.preventive:
        picks, grid = tune(params, tune_episodes, tune_seed)
        names = [*UNTUNED, *(f"{fam}{picks[fam]:g}" for fam in FAMILIES)]
        screened = screen(grid)
    else:  # requests are ignored: nothing to tune
        picks, grid, names, screened = {}, {}, list(UNTUNED), {}
    shown = {n: round(100 * s["headroom"], 1) for n, s in screened.items()}
    print(f"  tuned: {picks}; screened headroom (%): {shown}", flush=True)
    return {"params": dataclasses.asdict(params), "tuned_knobs": picks, "tuning": grid,
            "screening": screened, "policies": names}  # fmt: skip


def headroom_table(doc: dict[str, Any]) -> str:
    """Markdown: per scenario, setting and fleet size, equal+rtf, the best non-privileged policy,
    the ceiling, and the paired headroom and gain (means, the headroom's 95 % CI)."""
    head = ["scenario", "setting", "fleet", "equal+rtf", "best non-privileged", "ceiling",
            "ceiling − best [95 % CI]", "headroom", "best − equal+rtf (gain)"]  # fmt: skip
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for scenario, settings in doc["scenarios"].items():
        for label, entry in settings.items():
            for n, r in entry.get("report", {}).items():
                ret = r["returns"]
                diff, lo, hi = r["ceiling_minus_best"]
                best, ceiling, gain = r["best"], r["ceiling"], r["best_minus_equal_rtf"][0]
                row = [scenario, label, str(n), f"{ret['equal+rtf']:.0f}",
                       f"{best} {ret[best]:.0f}", f"{ceiling} {ret[ceiling]:.0f}",
                       f"{diff:+.0f} [{lo:+.0f}, {hi:+.0f}]", f"{100 * r['headroom']:+.1f} %",
                       f"{gain:+.0f} ({100 * r['gain']:+.0f} %)"]  # fmt: skip
                lines.append("| " + " | ".join(row) + " |")
    head = ["scenario", "setting", "fleet", "best non-privileged (seed 1)",
            "best privileged (seed 1)", "screened headroom"]  # fmt: skip
    screened = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for scenario, settings in doc["scenarios"].items():
        for label, entry in settings.items():
            for n, r in entry["screening"].items():
                row = [scenario, label, str(n), r["best"], r["ceiling"],
                       f"{100 * r['headroom']:+.1f} %"]  # fmt: skip
                screened.append("| " + " | ".join(row) + " |")
    return "\n".join(lines) + "\n\n" + "\n".join(screened)


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--out", type=Path, required=True)
    parser.add_argument("--table", action="store_true", help="print the table of --out and exit")
    parser.add_argument("--episodes", type=at_least(1), default=1000)
    parser.add_argument("--tune-episodes", type=at_least(1), default=100)
    parser.add_argument("--tune-seed", type=at_least(0), default=1)
    parser.add_argument("--overwrite", action="store_true")
    args = parser.parse_args(argv)
    if args.table:
        if not args.out.is_file():
            parser.error(f"--table reads --out, and {args.out} is not a file")
        try:
            doc = json.loads(args.out.read_text())
        except ValueError as err:  # a cut write, or not UTF-8
            parser.error(f"--table: {args.out} is not JSON ({err})")
        try:
            table = headroom_table(doc)
        except (KeyError, TypeError, AttributeError, ValueError) as err:
            parser.error(
                f"--table: {args.out} is not a calibration of scripts/calibrate_v1.py (reading "
                f"its scenarios: {type(err).__name__} {err})"
            )
        print(table)
        return
    if args.tune_seed == 0:
        parser.error("--tune-seed 0 is the reporting seed: tune on other episodes")
    if problem := output_problem(args.out, args.overwrite):
        parser.error(problem)
    t0 = time.perf_counter()
    doc: dict[str, Any] = {
        "command": shlex.join(["python", "scripts/calibrate_v1.py", *(argv or sys.argv[1:])]),
        "goal": f"maintenance at 8 UAVs: headroom >= {GOAL:.0%} (CI above 0), gain >= {GOAL:.0%}",
        "scenarios": {},
    }
    for name in CALIBRATED:
        base = SCENARIOS[name]
        settings = CANDIDATES if name == "maintenance" else {"as defined": {}}
        tried = doc["scenarios"][name] = {}
        for label, overrides in settings.items():
            params = dataclasses.replace(base, **overrides)
            print(f"{name} / {label}: {params}", flush=True)
            tried[label] = candidate(params, args.tune_episodes, args.tune_seed)
        label = max(tried, key=lambda k: tried[k]["screening"].get(8, {}).get("headroom", 0.0))
        print(f"{name}: reporting {label!r} on {args.episodes} episodes of seed 0", flush=True)
        params = dataclasses.replace(base, **settings[label])
        tried[label]["report"] = report(params, tried[label]["policies"], args.episodes)
        doc.setdefault("chosen", {})[name] = label
    chosen = doc["scenarios"]["maintenance"][doc["chosen"]["maintenance"]]
    r8 = chosen["report"][8]
    doc["goal"] = {
        "text": doc.pop("goal"),
        "headroom_at_8": r8["headroom"],
        "gain_at_8": r8["gain"],
        "goal_met": bool(
            r8["headroom"] >= GOAL and r8["ceiling_minus_best"][1] > 0 and r8["gain"] >= GOAL
        ),
    }
    doc["wall_seconds"] = round(time.perf_counter() - t0, 1)
    write_file(args.out, json.dumps(doc, indent=1) + "\n")
    print(headroom_table(json.loads(args.out.read_text())))
    print(f"chosen: {doc['chosen']}\nwrote {args.out}")


if __name__ == "__main__":
    main()
