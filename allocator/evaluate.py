"""Evaluate trained allocators in the paired harness next to every baseline and the oracle.

    python -m allocator.evaluate allocator/pretrained/uav_fleet_v0-n4.pt --episodes 1000 \\
        --seed 0 --out results/allocator-n4.json
    python -m allocator.evaluate runs/set-s0/best.pt --n-uavs 16 --out results/set-n16.json

Writes the harness's JSON format (``baselines.evaluate``) with each checkpoint as a policy
(``allocator`` for one; ``--names`` for several, e.g. to compare policy families), and prints
the markdown table with the paired difference to the best non-privileged baseline and the share
of the gap to the oracle that the allocator closes.
"""

from __future__ import annotations

import argparse
import json
import shlex
import sys
import time
from pathlib import Path
from typing import Any

if __package__ in (None, ""):
    sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import uav_fleet_env
from allocator.cli import console_prog
from allocator.policy import AllocatorPolicy
from allocator.pretrained import file_of
from allocator.sac import set_torch_threads
from baselines.availability import FleetPolicy
from baselines.evaluate import markdown_table
from baselines.harness import DEFAULT_BATCH_SIZE, EvaluationResult, evaluate
from baselines.registry import DEFAULT_POLICIES, POLICIES, make_policies
from baselines.results_io import output_problem, write_file
from uav_fleet_env.core.memory import MAX_BATCH_BYTES, MAX_FLEET_BYTES, fleet_bytes
from uav_fleet_env.core.params import ComponentLayout

NON_PRIVILEGED = tuple(p for p in DEFAULT_POLICIES if p != "oracle")


def gap_closed(result: EvaluationResult, name: str) -> dict[str, Any]:
    """The allocator against the best non-privileged baseline, and the share of the gap to the
    oracle it closes (1 = as good as the oracle, 0 = no better than the best baseline)."""
    best = max(NON_PRIVILEGED, key=lambda p: result.summary(p).mean)
    mine, base = result.summary(name).mean, result.summary(best).mean
    oracle = result.summary("oracle").mean
    diff = result.paired(name, best)
    return {
        "policy": name,
        "best_baseline": best,
        "diff_mean": diff.mean,
        "diff_ci95": list(diff.ci95),
        "gap_closed": (mine - base) / (oracle - base) if oracle != base else None,
    }


def describe_gap(row: dict[str, Any]) -> str:
    """How much of the gap to the oracle a :func:`gap_closed` row closes, in words."""
    lo, hi = row["diff_ci95"]
    if hi < 0:
        return "none (below it)"
    if lo <= 0:  # the share of a gap that may be zero is not a result
        return "none: a tie (the CI includes 0)"
    return "n/a" if row["gap_closed"] is None else f"{row['gap_closed']:.0%}"


def largest_fleet(episodes: int) -> int:
    """The largest fleet an evaluation of ``episodes`` episodes can fly: the harness steps up
    to ``DEFAULT_BATCH_SIZE`` of them at once, and the simulator refuses a fleet above
    ``MAX_FLEET_BYTES`` and a batch above ``MAX_BATCH_BYTES``."""
    per_uav = fleet_bytes(1, ComponentLayout().n_components)
    return min(MAX_FLEET_BYTES, MAX_BATCH_BYTES // min(episodes, DEFAULT_BATCH_SIZE)) // per_uav


def main(argv: list[str] | None = None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    parser = argparse.ArgumentParser(
        prog=console_prog("python -m allocator.evaluate"),
        description=__doc__.split("\n\n")[0] + " Also installed as uav-fleet-evaluate.",
    )
    parser.add_argument(
        "checkpoints",
        nargs="+",
        type=Path,
        help="policy checkpoint files (a run's best.pt or last.pt) or names of shipped ones "
        "(uav_fleet_v0-n4: allocator/pretrained/)",
    )
    parser.add_argument(
        "--names",
        nargs="+",
        help="policy names, one per checkpoint, distinct and none a baseline's (default: "
        "allocator)",
    )
    parser.add_argument(
        "--episodes",
        type=int,
        default=1000,
        help="paired episodes, the same for every policy (default: %(default)s)",
    )
    parser.add_argument(
        "--seed",
        type=int,
        default=0,
        help="root seed of the episode seeds, >= 0 (default: %(default)s)",
    )
    parser.add_argument(
        "--n-uavs",
        type=int,
        help="fly the allocators at this fleet size (an arch 'set' checkpoint flies any; a "
        "fixed-size one only its own; default: the checkpoint's)",
    )
    parser.add_argument("--out", type=Path, required=True, help="JSON file to write")
    parser.add_argument("--overwrite", action="store_true", help="replace an existing --out")
    args = parser.parse_args(argv)
    if args.episodes < 1:
        parser.error(f"--episodes must be >= 1, got {args.episodes}")
    if args.n_uavs is not None and args.n_uavs < 2:
        parser.error(f"--n-uavs must be >= 2 (one UAV has nothing to allocate), got {args.n_uavs}")
    largest = largest_fleet(args.episodes)
    if args.n_uavs is not None and args.n_uavs > largest:
        parser.error(
            f"--n-uavs must be at most {largest} (the harness steps "
            f"{min(args.episodes, DEFAULT_BATCH_SIZE)} fleets at once, within the simulator's "
            f"{MAX_BATCH_BYTES / 2**30:g} GiB per batch and {MAX_FLEET_BYTES / 2**30:g} GiB per "
            f"fleet), got {args.n_uavs}"
        )
    if args.seed < 0:  # np.random.SeedSequence takes non-negative integers only
        parser.error(f"--seed must be >= 0, got {args.seed}")
    problem = output_problem(args.out, args.overwrite)
    if problem:
        parser.error(f"--out {problem}")
    names = args.names or (["allocator"] if len(args.checkpoints) == 1 else None)
    if names is None or len(names) != len(args.checkpoints):
        parser.error("give --names, one per checkpoint")
    # One dict holds every policy: a repeated name, or a baseline's, would silently replace a
    # checkpoint by another policy and report that policy's numbers under its name.
    repeated = sorted({n for n in names if names.count(n) > 1})
    if repeated:
        parser.error(f"--names must be distinct; repeated: {', '.join(repeated)}")
    taken = [n for n in names if n in POLICIES]
    if taken:
        parser.error(
            f"--names {', '.join(taken)}: the name of a baseline; choose another (baselines: "
            f"{', '.join(POLICIES)})"
        )
    set_torch_threads(1)

    allocators: dict[str, AllocatorPolicy] = {}
    for name, path in zip(names, args.checkpoints, strict=True):
        try:
            allocators[name] = AllocatorPolicy.from_checkpoint(file_of(path), args.n_uavs)
        except (FileNotFoundError, ValueError) as err:
            parser.error(str(err))
    heads = [n for n, p in allocators.items() if p.maintenance]
    if heads:
        if len(heads) != len(allocators):
            parser.error(
                f"{', '.join(heads)} trained on uav_fleet_v1 and "
                f"{', '.join(n for n in allocators if n not in heads)} on uav_fleet_v0: "
                "evaluate them apart"
            )
        return evaluate_v1(parser, args, argv, names)
    setups = {p.feature_config.fleet for p in allocators.values()}
    if len(setups) != 1:
        parser.error(
            f"checkpoints are for different fleets (fleet size, max distance): {sorted(setups)}"
        )
    ((n_uavs, max_distance),) = setups

    t0 = time.perf_counter()
    policies = {**allocators, **make_policies(DEFAULT_POLICIES)}
    result = evaluate(policies, n_uavs=n_uavs, max_distance=max_distance,
                      episodes=args.episodes, seed=args.seed)  # fmt: skip
    doc: dict[str, Any] = {
        "config": {
            "n_uavs_list": [n_uavs],
            "max_distances": [max_distance],
            "episodes": args.episodes,
            "seed": args.seed,
            "policies": list(policies),
            "checkpoints": {n: str(p) for n, p in zip(names, args.checkpoints, strict=True)},
            # what each allocator observes and how its action becomes the allocation (prior)
            "features": {n: p.feature_config.to_dict() for n, p in allocators.items()},
        },
        "version": uav_fleet_env.__version__,
        "command": shlex.join(["python", "-m", "allocator.evaluate", *argv]),
        "wall_seconds": round(time.perf_counter() - t0, 1),
        "results": result.results_records(),
        "paired": result.paired_records(),
        "versus_best_baseline": [gap_closed(result, n) for n in allocators],
    }
    try:
        write_file(args.out, json.dumps(doc, indent=1) + "\n")
    except OSError as err:
        parser.error(str(err))
    print(markdown_table(doc))
    for row in doc["versus_best_baseline"]:
        lo, hi = row["diff_ci95"]
        print(f"{row['policy']} - {row['best_baseline']}: {row['diff_mean']:+.2f} "
              f"[{lo:+.2f}, {hi:+.2f}], gap to the oracle closed: {describe_gap(row)}")  # fmt: skip
    print(f"wrote {args.out}")
    return 0


def evaluate_v1(
    parser: argparse.ArgumentParser, args: argparse.Namespace, argv: list[str], names: list[str]
) -> int:
    """``uav_fleet_v1`` checkpoints (a maintenance head) on their own scenario, next to every
    baseline of that scenario (its tuned rules, the planner, the privileged ones and the upper
    bound) on the same episodes: ``baselines.evaluate --env uav_fleet_v1``'s document with the
    checkpoints as policies, at ``--n-uavs`` or each size the first was trained on."""
    from allocator.checkpoint import load_actor
    from allocator.maintained import MaintenanceHeadPolicy, residual_prior
    from baselines.bound import BOUND
    from baselines.evaluate import availability_document, availability_table
    from baselines.registry import default_policies, make_fleet_policy
    from uav_fleet_env.core.maintenance import scenario_params
    from uav_fleet_env.core.params import MissionParams

    loaded = []
    for path in args.checkpoints:  # AllocatorPolicy.from_checkpoint read each already
        actor, features, cfg = load_actor(file_of(path))
        loaded.append((actor, features, cfg.get("scenario", "maintenance"), cfg))
    scenarios = sorted({s for _, _, s, _ in loaded})
    if len(scenarios) != 1:
        parser.error(f"checkpoints trained on different uav_fleet_v1 scenarios: {scenarios}")
    (scenario,) = scenarios
    params = scenario_params(scenario)
    trained = loaded[0][3].get("n_uavs_list") or [loaded[0][3]["n_uavs"]]
    sizes = [args.n_uavs] if args.n_uavs is not None else list(trained)
    baselines = default_policies(scenario, params.preventive)
    if params.repairable and BOUND not in baselines:
        baselines = [*baselines, BOUND]
    for name in names:  # one dict holds every policy: a baseline's name would replace it
        try:
            taken = name == BOUND or make_fleet_policy(name) is not None
        except ValueError:
            taken = False
        if taken:
            parser.error(f"--names {name}: the name of a uav_fleet_v1 baseline; choose another")

    def more(n: int) -> dict[str, FleetPolicy]:
        return {
            name: MaintenanceHeadPolicy(
                actor, features.for_fleet(n), prior=residual_prior(features, s)
            )
            for name, (actor, features, s, _) in zip(names, loaded, strict=True)
        }

    doc_args = argparse.Namespace(
        scenario=scenario, n_uavs_list=sizes, max_distances=[MissionParams().max_distance],
        episodes=args.episodes,
        seed=args.seed, policies=[*names, *baselines], no_progress=True,
    )  # fmt: skip
    command = shlex.join(["python", "-m", "allocator.evaluate", *argv])
    doc = availability_document(doc_args, command, more)
    doc["config"]["checkpoints"] = {n: str(p) for n, p in zip(names, args.checkpoints, strict=True)}
    doc["config"]["features"] = {
        n: f.to_dict() for n, (_, f, _, _) in zip(names, loaded, strict=True)
    }
    try:
        write_file(args.out, json.dumps(doc, indent=1) + "\n")
    except OSError as err:
        parser.error(str(err))
    print(availability_table(doc))
    print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
