"""The learned allocators on ``prescriptive`` against the best tuned rule and the planner, over
training seeds (issue 30; docs/set_allocator.md#prescriptive).

    python -m allocator.evaluate runs/presc/s0/best.pt ... runs/presc/s4/best.pt \\
        --names learned0 ... learned4 --n-uavs 8 --episodes 1000 --seed 1 \\
        --out results/prescriptive-learner.json
    python scripts/prescriptive_learner_table.py results/prescriptive-learner.json

Reads the paired evaluation ``allocator.evaluate`` writes (every learned policy and every
baseline of the scenario on the same episodes). Per training seed and fleet size: its return,
controllable cost, visits and failures, and its paired difference with the best tuned rule
(:func:`allocator.maintained.reference_policy`) and with the non-privileged planner
(:data:`allocator.maintained.PLANNERS`), each with the 95 % CI over the episodes; the share of
the rule-to-planner gap it closes. Over the seeds: the mean differences with the rule and with
the planner, each with its 95 % t interval (the seeds are the replicates), and the mean share
of the gap. A learner whose residual actions correct the planner (``features.v1_prior``) closes
the gap by its prior: its own gain is its difference with the planner. Prints the markdown
table; nothing is written.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path
from typing import Any

if __package__ in (None, ""):
    sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import numpy as np

from allocator.maintained import PLANNERS, reference_policy
from baselines.stats import mean_ci


def seed_rows(doc: dict[str, Any]) -> list[dict[str, Any]]:
    """One row per learned policy and fleet size (the policies not of the registry)."""
    scenario = doc["config"]["scenario"]
    rule, planner = reference_policy(scenario), PLANNERS.get(scenario)
    learned = list(doc["config"].get("checkpoints", {}))
    if not learned:
        raise ValueError("not an allocator.evaluate document of uav_fleet_v1 checkpoints")
    res = {(r["n_uavs"], r["policy"]): r for r in doc["results"]}
    pair = {(p["n_uavs"], p["policy"], p["vs"]): p for p in doc["paired"]}
    rows = []
    for n in doc["config"]["n_uavs_list"]:
        for name in learned:
            mine, base, plan = res[n, name], res[n, rule], res.get((n, planner))
            vs_rule = pair[n, name, rule]
            row = {
                "n_uavs": n, "policy": name, "ret": mine["ret_mean"],
                "controllable_cost": mine["controllable_cost_mean"],
                "rule_controllable_cost": base["controllable_cost_mean"],
                "visits": mine["maintenance_mean"], "failures": mine["failures_mean"],
                "vs_rule": vs_rule["diff_mean"], "vs_rule_ci95": vs_rule["diff_ci95"],
            }  # fmt: skip
            if plan is not None:
                gap = plan["ret_mean"] - base["ret_mean"]
                vs_plan = pair[n, name, planner]
                row.update(vs_planner=vs_plan["diff_mean"], vs_planner_ci95=vs_plan["diff_ci95"])
                row["gap_closed"] = vs_rule["diff_mean"] / gap if gap > 0 else None
            rows.append(row)
    return rows


def _ci(mean: float, ci95: Any) -> str:
    return f"{mean:+.0f} [{ci95[0]:+.0f}, {ci95[1]:+.0f}]"


def table(doc: dict[str, Any]) -> str:
    scenario = doc["config"]["scenario"]
    rule, planner = reference_policy(scenario), PLANNERS.get(scenario, "planner")
    rows = seed_rows(doc)
    lines = [
        f"| fleet | policy | return | controllable cost | visits | failures | − {rule} "
        f"[95 % CI] | − {planner} [95 % CI] | gap closed |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    for r in rows:
        gap = r.get("gap_closed")
        vs_plan = _ci(r["vs_planner"], r["vs_planner_ci95"]) if "vs_planner" in r else "n/a"
        lines.append(
            f"| {r['n_uavs']} | {r['policy']} | {r['ret']:.0f} | {r['controllable_cost']:.0f} "
            f"(rule {r['rule_controllable_cost']:.0f}) | {r['visits']:.1f} | "
            f"{r['failures']:.2f} | {_ci(r['vs_rule'], r['vs_rule_ci95'])} | {vs_plan} | "
            f"{'n/a' if gap is None else f'{gap:.0%}'} |"
        )
    for n in doc["config"]["n_uavs_list"]:
        mine = [r for r in rows if r["n_uavs"] == n]
        if len(mine) < 2:
            continue
        diff = mean_ci(np.array([r["vs_rule"] for r in mine]))
        plans = [r["vs_planner"] for r in mine if "vs_planner" in r]
        plan = "n/a"
        if len(plans) == len(mine):
            p = mean_ci(np.array(plans))
            plan = f"**{_ci(p.mean, p.ci95)}** (t over seeds)"
        gaps = [r["gap_closed"] for r in mine if r.get("gap_closed") is not None]
        gap = f"{np.mean(gaps):.0%}" if gaps else "n/a"
        lines.append(
            f"| {n} | **{len(mine)} seeds** | | | | | **{_ci(diff.mean, diff.ci95)}** (t over "
            f"seeds) | {plan} | {gap} |"
        )
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("document", type=Path, help="allocator.evaluate's JSON")
    args = parser.parse_args(argv)
    try:
        doc = json.loads(args.document.read_text())
        print(table(doc))
    except (OSError, ValueError, KeyError) as err:
        parser.error(f"{args.document}: {err!r}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
