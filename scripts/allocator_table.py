"""The README's allocator tables from the JSON files of scripts/evaluate_allocators.sh.

python scripts/allocator_table.py
"""

from __future__ import annotations

import json
from pathlib import Path

RESULTS = Path("results")
POLICIES = ("equal", "proportional", "softmax_min", "wear_aware", "oracle")


def cell(r: dict) -> str:
    lo, hi = r["missions_ci95"]
    return f"{r['missions_mean']:.1f} ± {(hi - lo) / 2:.1f}"


def diff(doc: dict, a: str, b: str) -> str:
    p = next(p for p in doc["paired"] if p["policy"] == a and p["vs"] == b)
    lo, hi = p["diff_ci95"]
    return f"{p['diff_mean']:+.2f} [{lo:+.2f}, {hi:+.2f}]"


def main() -> None:
    head = ["fleet", "allocator", *POLICIES, "allocator − best baseline", "allocator − equal",
            "gap to the oracle closed"]  # fmt: skip
    print("| " + " | ".join(head) + " |\n|" + "---|" * len(head))
    for n in (4, 8, 12):
        doc = json.loads((RESULTS / f"allocator-n{n}.json").read_text())
        by = {r["policy"]: r for r in doc["results"]}
        vs = doc["versus_best_baseline"][0]
        closed = vs["gap_closed"]
        below = closed is not None and closed < 0
        share = "below the best baseline" if below else f"{closed:.0%}"
        row = [str(n), cell(by["allocator"]), *(cell(by[p]) for p in POLICIES),
               f"{diff(doc, 'allocator', vs['best_baseline'])} (vs {vs['best_baseline']})",
               diff(doc, "allocator", "equal"),
               share]  # fmt: skip
        print("| " + " | ".join(row) + " |")
    doc = json.loads((RESULTS / "allocator-n4-families.json").read_text())
    by = {r["policy"]: r for r in doc["results"]}
    print("\n| policy family (N = 4) | missions | − proportional | − wear_aware | − dirichlet |")
    print("|---|---|---|---|---|")
    for fam in ("dirichlet", "gaussian-softmax", "logistic-normal"):
        vs_d = "" if fam == "dirichlet" else diff(doc, fam, "dirichlet")
        print(f"| {fam} | {cell(by[fam])} | {diff(doc, fam, 'proportional')} | "
              f"{diff(doc, fam, 'wear_aware')} | {vs_d} |")  # fmt: skip


if __name__ == "__main__":
    main()
