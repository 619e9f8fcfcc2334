"""The README's allocator tables from the JSON files of scripts/evaluate_allocators.sh.

python scripts/allocator_table.py
"""

from __future__ import annotations

import json
from pathlib import Path

RESULTS = Path("results")
POLICIES = ("equal", "proportional", "softmax_min", "wear_aware", "wear_aware_tuned", "oracle")
PRIOR = "wear_aware_tuned"
"""The residual allocators' prior and the best non-privileged baseline."""


def cell(r: dict) -> str:
    lo, hi = r["missions_ci95"]
    return f"{r['missions_mean']:.1f} ± {(hi - lo) / 2:.1f}"


def diff(doc: dict, a: str, b: str) -> str:
    p = next((p for p in doc["paired"] if p["policy"] == a and p["vs"] == b), None)
    if p is None:
        raise ValueError(f"{doc['command']!r} has no paired difference {a} - {b}")
    lo, hi = p["diff_ci95"]
    return f"{p['diff_mean']:+.2f} [{lo:+.2f}, {hi:+.2f}]"


def fleet_table(prefix: str) -> None:
    head = ["fleet", "allocator", *POLICIES, "allocator − best baseline", "allocator − equal",
            "gap to the oracle closed"]  # fmt: skip
    print("| " + " | ".join(head) + " |\n|" + "---|" * len(head))
    for n in (4, 8, 12):
        doc = json.loads((RESULTS / f"{prefix}-n{n}.json").read_text())
        by = {r["policy"]: r for r in doc["results"]}
        vs = doc["versus_best_baseline"][0]
        lo, hi = vs["diff_ci95"]
        if hi < 0:
            share = "below the best baseline"
        elif lo <= 0:
            share = "none: a tie (the CI includes 0)"
        else:
            share = f"{vs['gap_closed']:.0%}"
        row = [str(n), cell(by["allocator"]), *(cell(by[p]) for p in POLICIES),
               f"{diff(doc, 'allocator', vs['best_baseline'])} (vs {vs['best_baseline']})",
               diff(doc, "allocator", "equal"),
               share]  # fmt: skip
        print("| " + " | ".join(row) + " |")


def family_table(name: str) -> None:
    doc = json.loads((RESULTS / name).read_text())
    by = {r["policy"]: r for r in doc["results"]}
    print("\n| policy family (N = 4) | missions | − proportional | − wear_aware | "
          f"− {PRIOR} | − dirichlet |")  # fmt: skip
    print("|---|---|---|---|---|---|")
    for fam in ("dirichlet", "gaussian-softmax", "logistic-normal"):
        vs_d = "" if fam == "dirichlet" else diff(doc, fam, "dirichlet")
        print(f"| {fam} | {cell(by[fam])} | {diff(doc, fam, 'proportional')} | "
              f"{diff(doc, fam, 'wear_aware')} | {diff(doc, fam, PRIOR)} | {vs_d} |")  # fmt: skip


def seeds_table() -> None:
    print("\n| fleet | actions | " + " | ".join(f"seed {k} − {PRIOR}" for k in range(3))
          + " | mean over seeds |")  # fmt: skip
    print("|---|---|---|---|---|---|")
    rows = [(n, "residual", f"allocator-seeds-n{n}.json", "s") for n in (4, 8, 12)]
    rows += [(4, "direct", "allocator-direct-seeds-n4-families.json", "dirichlet-s")]
    rows += [(n, "direct", f"allocator-direct-seeds-n{n}.json", "s") for n in (8, 12)]
    for n, actions, name, prefix in rows:
        doc = json.loads((RESULTS / name).read_text())
        cells = [diff(doc, f"{prefix}{k}", PRIOR) for k in range(3)]
        mean = seed_mean(doc, prefix)
        print(f"| {n} | {actions} | " + " | ".join(cells) + f" | {mean:+.2f} |")


def seed_mean(doc: dict, prefix: str) -> float:
    """The mean of the seeds' paired differences to the prior (the same episodes for all): what
    a training run gains on average, seed to seed."""
    d = [p["diff_mean"] for p in doc["paired"]
         if p["vs"] == PRIOR and p["policy"] in {f"{prefix}{k}" for k in range(3)}]  # fmt: skip
    if len(d) != 3:
        raise ValueError(f"{doc['command']!r} lacks some of {prefix}0-2")
    return sum(d) / 3


def family_seeds_table() -> None:
    """Every seed of every family at N = 4, so the family comparison does not rest on the
    selected seeds alone."""
    print("\n| family (N = 4) | actions | " + " | ".join(f"seed {k} − {PRIOR}" for k in range(3))
          + " | mean over seeds |")  # fmt: skip
    print("|---|---|---|---|---|---|")
    for actions, name in (("residual", "allocator-seeds-n4-families.json"),
                          ("direct", "allocator-direct-seeds-n4-families.json")):  # fmt: skip
        doc = json.loads((RESULTS / name).read_text())
        for fam in ("dirichlet", "gaussian-softmax", "logistic-normal"):
            cells = [diff(doc, f"{fam}-s{k}", PRIOR) for k in range(3)]
            mean = seed_mean(doc, f"{fam}-s")
            print(f"| {fam} | {actions} | " + " | ".join(cells) + f" | {mean:+.2f} |")


def critic_table() -> None:
    print("\n| fleet | point of the episode | mean true effect | RMS true effect | "
          "RMS critic effect | RMS critic error | correlation | true effect ≠ 0 | "
          "sign agreement where ≠ 0 |")  # fmt: skip
    print("|---|---|---|---|---|---|---|---|---|")
    for n in (4, 8, 12):
        doc = json.loads((RESULTS / f"critic_resolution-n{n}.json").read_text())
        for r in doc["points"]:
            print(f"| {n} | {r['episode_fraction']:.0%} | {r['mean_true_effect']:+.3f} | "
                  f"{r['rms_true_effect']:.3f} | {r['rms_critic_effect']:.3f} | "
                  f"{r['rms_critic_error']:.3f} | {r['correlation']:+.2f} | "
                  f"{r['nonzero_share']:.1%} | {r['sign_agreement']:.0%} |")  # fmt: skip


def main() -> None:
    for title, prefix in (("residual actions (the default)", "allocator"),
                          ("direct actions (the paper)", "allocator-direct")):  # fmt: skip
        print(f"\n### {title}\n")
        fleet_table(prefix)
        family_table(f"{prefix}-n4-families.json")
    print("\n### every seed of the Dirichlet runs (its best.pt)")
    seeds_table()
    print("\n### every seed of every family at N = 4 (its best.pt)")
    family_seeds_table()
    print("\n### the critics' resolution (seed 0)")
    critic_table()


if __name__ == "__main__":
    main()
