"""Tune wear_aware's two knobs with a paired grid search on held-out episodes.

    python scripts/tune_wear_aware.py --out results/wear_aware_tuning.json

Every (lookahead weight, sharpness) pair of the grid flies the same episodes (common random
numbers) as ``wear_aware`` itself, at every fleet size; the pick is the pair whose *smallest*
paired gain over ``wear_aware`` across the fleet sizes is largest (one setting for every fleet,
not one per fleet). The episodes come from ``--seed`` (default 1), never from seed 0: every
table in the README reports seed-0 episodes, and tuning on them would flatter the tuned
baseline. ``baselines.wear_filter.TUNED_LOOKAHEAD_WEIGHT`` / ``TUNED_SHARPNESS`` hold the pick.
"""

from __future__ import annotations

import argparse
import json
import shlex
import sys
from pathlib import Path

from baselines.harness import evaluate
from baselines.results_io import output_problem, write_file
from baselines.wear_filter import TUNED_LOOKAHEAD_WEIGHT, TUNED_SHARPNESS, WearAwarePolicy

REPORTING_SEED = 0


def key(weight: float, sharpness: float) -> str:
    return f"lookahead={weight:g},sharpness={sharpness:g}"


def tune(n_uavs_list, weights, sharpnesses, episodes: int, seed: int, max_distance: float) -> dict:
    grid = [(w, b) for w in weights for b in sharpnesses]
    rows = []
    for n in n_uavs_list:
        policies = {"wear_aware": WearAwarePolicy()}
        policies |= {key(w, b): WearAwarePolicy(w, b) for w, b in grid}
        result = evaluate(policies, n, max_distance, episodes, seed)
        for w, b in grid:
            d = result.paired(key(w, b), "wear_aware")
            rows.append({"n_uavs": n, "lookahead_weight": w, "sharpness": b,
                         "diff_mean": d.mean, "diff_ci95": list(d.ci95)})  # fmt: skip
    worst = {(w, b): min(r["diff_mean"] for r in rows
                         if (r["lookahead_weight"], r["sharpness"]) == (w, b))
             for w, b in grid}  # fmt: skip
    best = max(grid, key=lambda wb: worst[wb])
    return {"grid": rows, "pick": {"lookahead_weight": best[0], "sharpness": best[1],
                                   "smallest_gain": worst[best]}}  # fmt: skip


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--n-uavs-list", type=int, nargs="+", default=[4, 8, 12])
    parser.add_argument("--lookahead-weights", type=float, nargs="+",
                        default=[0.2, 0.3, 0.4, 0.5])  # fmt: skip
    parser.add_argument("--sharpness", type=float, nargs="+",
                        default=[1.0, 1.1, 1.2, 1.3, 1.4, 1.5])  # fmt: skip
    parser.add_argument("--episodes", type=int, default=2000)
    parser.add_argument("--seed", type=int, default=1)
    parser.add_argument("--max-distance", type=float, default=200.0)
    parser.add_argument("--out", type=Path, required=True)
    parser.add_argument("--overwrite", action="store_true")
    args = parser.parse_args(argv)
    if args.seed == REPORTING_SEED:
        parser.error(f"--seed {REPORTING_SEED} gives the episodes the README reports; tune on "
                     "another seed so the tables stay out-of-sample")  # fmt: skip
    if args.episodes < 2:
        parser.error(f"--episodes must be >= 2 (a paired CI needs two), got {args.episodes}")
    if problem := output_problem(args.out, args.overwrite):
        parser.error(problem)
    if min(args.n_uavs_list) < 1:
        parser.error(f"--n-uavs-list must be >= 1, got {args.n_uavs_list}")
    for name in ("n_uavs_list", "lookahead_weights", "sharpness"):
        values = getattr(args, name)
        if len(set(values)) != len(values):
            parser.error(f"--{name.replace('_', '-')} lists a value twice: {values}")
    try:  # every grid value, so a NaN anywhere is caught (min/max would skip it)
        for w in args.lookahead_weights:
            for b in args.sharpness:
                WearAwarePolicy(w, b)
    except ValueError as err:
        parser.error(str(err))
    out = tune(args.n_uavs_list, args.lookahead_weights, args.sharpness, args.episodes,
               args.seed, args.max_distance)  # fmt: skip
    pick = out["pick"]
    for r in out["grid"]:
        lo, hi = r["diff_ci95"]
        print(f"N={r['n_uavs']:>2} lookahead {r['lookahead_weight']:.2f} sharpness "
              f"{r['sharpness']:.2f}: {r['diff_mean']:+.3f} [{lo:+.3f}, {hi:+.3f}]")  # fmt: skip
    committed = (pick["lookahead_weight"], pick["sharpness"]) == (
        TUNED_LOOKAHEAD_WEIGHT,
        TUNED_SHARPNESS,
    )
    print(
        f"pick: lookahead {pick['lookahead_weight']:g}, sharpness {pick['sharpness']:g} "
        f"(smallest gain {pick['smallest_gain']:+.3f}); "
        + ("matches" if committed else "DIFFERS FROM")
        + " wear_aware_tuned "
        f"({TUNED_LOOKAHEAD_WEIGHT:g}, {TUNED_SHARPNESS:g})"
    )
    doc = {"episodes": args.episodes, "seed": args.seed, "max_distance": args.max_distance,
           "command": shlex.join(["python", "scripts/tune_wear_aware.py", *sys.argv[1:]]),
           **out}  # fmt: skip
    write_file(args.out, json.dumps(doc, indent=1, default=float) + "\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
