"""Simulator speed: missions/s through the PettingZoo API and UAV-missions/s through the core,
side by side with the paper's public simulator; fleet-missions/s through the batched envs against
the routes they replace.

    python benchmarks/bench_env.py [--repeats 7] [--only core|batched] [--reference DIR]
    python benchmarks/bench_env.py --against REV [--repeats 5] [--instructions]

Medians over repeated runs (the machines are shared and noisy), single process, single thread,
the repeats of the paths compared taken in turn so that load changes hit them all; every ratio
is between two medians of the same run, and the machine's load average is printed with them.
Targets: ParallelEnv, 4 UAVs: >= 20,000 missions/s on an idle machine and >= 25x the paper's
simulator; the batched core: >= 1,000,000 UAV-missions/s.

``--reference DIR``: the directory of the paper's public simulator (``UAV_gym_env.py`` and its
modules, MIT licence; not shipped with this project). It is imported from there and stepped with
the equal split; it imports the old ``gym`` package only for its ``Env`` base class and ``Box``
space, so where ``gym`` is not installed this script stands in gymnasium's (the simulation code,
where the time goes, runs unchanged). Without it the reference rows are left out.

Batched envs (issue 14), each measured in the same run as its baseline, repeats interleaved so
that load spikes hit both, and reported as the ratio of the medians: ``gym.make_vec`` of
``uav_fleet/UAVFleetAllocation-v0`` with 256 fleets x 4 UAVs against one ``gym.make`` env
(targets >= 300,000 fleet-missions/s and >= 30x); and, when stable-baselines3 is importable, the
native SB3 vec env (``make_native_sb3_vec_env``) with 32 fleets x 4 UAVs against the SuperSuit
route ``make_sb3_vec_env(uav_fleet_v0.parallel_env(n_uavs=4), num_vec_envs=32)`` (target >= 10x).
Every env flies the equal split with the default parameters and auto-resets as it would in
training, so the resets (one per ~50 missions per fleet) are in the timings.

``uav_fleet_v1`` (the table after the core table, with ``--only all`` or ``core``): its
ParallelEnv per scenario, 4 and 8 UAVs, both ``agent_death`` modes, against v0's ParallelEnv
measured in the same interleaved run, as the ratio of the time per mission (target: within
``V1_TARGET``, 2x, of v0). Every env flies the equal split with no maintenance request and resets
when its episode ends (v0's at the first failure, v1's at its horizon); a v1 step in which no UAV
is up flies several missions (``missions_skipped``), and the rate counts missions, not steps.
Then the batched core ``MaintainedFleets`` per scenario against ``FleetSimulator`` (the same
batch, equal split, the same timing protocol as the core rows above; the single fleet resets
when its episode ends), as UAV-missions/s and the ratio of the times.

``--against REV`` (a git revision of this repository, e.g. ``main`` or ``HEAD~3``): every public
path (:data:`AGAINST_PATHS`: the v0 and v1 ParallelEnvs, the v0 and v1 ``gym.make_vec``) timed
on this tree and on REV's (``git archive`` into a temporary directory), each measurement in a
fresh process that imports the package of its tree, the two trees taken in turn for every repeat;
the table gives both medians and this tree's time per mission over REV's (> 1: slower). What a
refactor must show: no path slower than before. With ``--instructions`` each path of
:data:`INSTRUCTION_PATHS` is counted instead under ``valgrind --tool=callgrind`` (instructions
per mission: the difference of two runs of different lengths, so imports and set-up cancel; with
``PYTHONHASHSEED=0`` and one BLAS thread the count repeats to a fraction of a percent whatever
else the machine runs, where wall-clock medians on a shared machine move by 10 %).
"""

from __future__ import annotations

import argparse
import importlib.util
import math
import os
import shutil
import statistics
import subprocess
import sys
import tarfile
import tempfile
import time
import types
from pathlib import Path

import gymnasium as gym
import numpy as np

from uav_fleet_env import uav_fleet_v0, uav_fleet_v1

V1_ALLOCATION_ID = "uav_fleet/MaintainedFleetAllocation-v0"
ALLOCATION_ID = "uav_fleet/UAVFleetAllocation-v0"
VEC_TARGET = (300_000.0, 30.0)  # fleet-missions/s, and x the single env
SB3_TARGET = 10.0  # x the SuperSuit route
V1_SCENARIOS = ("attrition", "repair", "maintenance")
V1_TARGET = 2.0  # v1's ParallelEnv: at most this many times v0's time per mission


def parallel_env_rate(n_uavs: int, missions: int) -> float:
    env = uav_fleet_v0.parallel_env(n_uavs=n_uavs)
    actions = {a: np.array([1.0], np.float32) for a in env.possible_agents}
    env.reset(seed=0)
    start = time.perf_counter()
    for _ in range(missions):
        env.step(actions)
        if not env.agents:
            env.reset()
    return missions / (time.perf_counter() - start)


def load_reference(directory: str):
    """The paper's ``UAVGymEnv`` class from ``directory`` (see the module docstring)."""
    path = Path(directory)
    if not (path / "UAV_gym_env.py").is_file():
        raise SystemExit(f"--reference {directory}: no UAV_gym_env.py there")
    if importlib.util.find_spec("gym") is None:
        stand_in = types.ModuleType("gym")
        stand_in.Env = gym.Env  # type: ignore[attr-defined]
        stand_in.spaces = gym.spaces  # type: ignore[attr-defined]
        stand_in.utils = gym.utils  # type: ignore[attr-defined]
        sys.modules.update({"gym": stand_in, "gym.spaces": gym.spaces, "gym.utils": gym.utils})
    sys.path.insert(0, str(path))
    from UAV_gym_env import UAVGymEnv

    return UAVGymEnv


def reference_rate(env_class, n_uavs: int, missions: int) -> float:
    """Missions/s of the paper's simulator (equal split, reset at every failure)."""
    env = env_class(uav_number=n_uavs, max_distance=200)
    action = np.full(n_uavs, 1.0 / n_uavs)
    env.reset()
    start = time.perf_counter()
    for _ in range(missions):
        _, _, terminated, _, _ = env.step(action)
        if terminated:
            env.reset()
    return missions / (time.perf_counter() - start)


def core_rate(n_uavs: int, batch: int, missions: int) -> float:
    from uav_fleet_env.core import FleetSimulator, episode_seeds

    sim = FleetSimulator(n_uavs)
    sim.reset(episode_seeds(0, batch))
    alloc = np.full((batch, n_uavs), 1.0 / n_uavs)
    start = time.perf_counter()
    for _ in range(missions):
        sim.step(alloc)
    # Fleets that failed are frozen but still pass through the arrays: count every fleet-mission.
    return missions * batch * n_uavs / (time.perf_counter() - start)


def single_gym_rate(n_uavs: int, missions: int, env_id: str = ALLOCATION_ID) -> float:
    """Missions/s of one ``gym.make`` allocation env (with its checker wrappers), auto-reset."""
    env = gym.make(env_id, n_uavs=n_uavs)
    action = np.ones(env.action_space.shape, np.float32)
    action[n_uavs:] = 0.0  # v1: no maintenance requests
    env.reset(seed=0)
    start = time.perf_counter()
    for _ in range(missions):
        _, _, terminated, truncated, _ = env.step(action)
        if terminated or truncated:
            env.reset()
    return missions / (time.perf_counter() - start)


def vector_rate(
    num_envs: int, n_uavs: int, steps: int, env_id: str = ALLOCATION_ID, mode: str = "native"
) -> float:
    """Fleet-missions/s of ``gym.make_vec`` (the native vector env, or ``mode="sync"``:
    Gymnasium's SyncVectorEnv of single envs), auto-resetting in place."""
    kwargs: dict = (
        {"vectorization_mode": "sync", "vector_kwargs": {"autoreset_mode": "SameStep"}}
        if mode == "sync"
        else {"autoreset_mode": "SameStep"}  # a native vector env takes it as a kwarg
    )
    envs = gym.make_vec(env_id, num_envs=num_envs, n_uavs=n_uavs, **kwargs)
    width = envs.single_action_space.shape[0]
    actions = np.ones((num_envs, width), np.float32)
    if width == 2 * n_uavs:  # v1: shares, then no maintenance requests
        actions[:, n_uavs:] = 0.0
    envs.reset(seed=0)
    for _ in range(16):  # past the first noise refill and into steady-state resets
        envs.step(actions)
    start = time.perf_counter()
    for _ in range(steps):
        envs.step(actions)
    rate = steps * num_envs / (time.perf_counter() - start)
    envs.close()
    return rate


def sb3_rate(venv, num_fleets: int, steps: int) -> float:
    """Fleet-missions/s of an SB3 VecEnv with one slot per UAV (its num_envs)."""
    width = venv.action_space.shape[0]  # v0: a share weight; v1: [share, request]
    actions = np.ones((venv.num_envs, width), np.float32)
    actions[:, 1:] = 0.0  # v1: no maintenance requests
    venv.seed(0)
    venv.reset()
    for _ in range(4):
        venv.step(actions)
    start = time.perf_counter()
    for _ in range(steps):
        venv.step(actions)
    rate = steps * num_fleets / (time.perf_counter() - start)
    venv.close()
    return rate


def v1_parallel_env_rate(n_uavs: int, scenario: str, agent_death: str, missions: int) -> float:
    """Missions/s of uav_fleet_v1's ParallelEnv: the equal split, no maintenance request, a reset
    when the episode ends; every mission flown counts (a step may fly several)."""
    env = uav_fleet_v1.parallel_env(n_uavs=n_uavs, scenario=scenario, agent_death=agent_death)
    action = np.array([1.0, 0.0], np.float32)
    env.reset(seed=0)
    flown = 0
    start = time.perf_counter()
    while flown + env.num_moves < missions:
        env.step({a: action for a in env.agents})
        if not env.agents:
            flown += env.num_moves
            env.reset()
    return (flown + env.num_moves) / (time.perf_counter() - start)


def fleet_core_rate(sim, n_uavs: int, batch: int, missions: int) -> float:
    """UAV-missions/s of a batched core (``FleetSimulator`` or ``MaintainedFleets``) with the
    equal split; a single fleet resets when its episode ends (as the envs), a batch does not."""
    from uav_fleet_env.core import episode_seeds

    seeds = episode_seeds(0, batch) if batch > 1 else [0]
    sim.reset(seeds)
    alloc = np.full((batch, n_uavs), 1.0 / n_uavs)
    episode = 0
    start = time.perf_counter()
    for _ in range(missions):
        sim.step(alloc)
        if batch == 1 and sim.done[0]:
            episode += 1
            sim.reset([episode])
    return missions * batch * n_uavs / (time.perf_counter() - start)


def v1_rows(repeats: int) -> None:
    """The uav_fleet_v1 table (see the module docstring)."""
    from uav_fleet_env.core import FleetSimulator, MaintainedFleets

    print(f"load average before the v1 table: {load()}")
    print(f"| uav_fleet_v1 path | unit | median of {repeats} | vs | v1/v0 time per mission |")
    print("|---|---|---:|---|---:|")
    for n in (4, 8):
        cases = [(s, mode) for s in V1_SCENARIOS for mode in ("remove", "mask")]
        meds = interleaved(
            repeats,
            lambda n=n: parallel_env_rate(n, 3000),
            *(
                lambda n=n, s=s, mode=mode: v1_parallel_env_rate(n, s, mode, 3000)
                for s, mode in cases
            ),
        )
        print(f"| v0 ParallelEnv, {n} UAVs | missions/s | {meds[0]:,.0f} | | 1.0x |")
        for (s, mode), med in zip(cases, meds[1:], strict=True):
            ratio = meds[0] / med
            verdict = "met" if ratio <= V1_TARGET else "MISSED"
            print(
                f"| v1 ParallelEnv, {s}, {mode}, {n} UAVs | missions/s | {med:,.0f} | v0 | "
                f"{ratio:.2f}x (<= {V1_TARGET:.0f}x: {verdict}) |"
            )
    print()
    print(f"| batched core | unit | median of {repeats} | vs | time per mission |")
    print("|---|---|---:|---|---:|")
    for n, b, missions in ((4, 1, 600), (4, 1024, 64), (12, 1024, 64)):
        meds = interleaved(
            repeats,
            lambda n=n, b=b, m=missions: fleet_core_rate(FleetSimulator(n), n, b, m),
            *(
                lambda n=n, b=b, m=missions, s=s: fleet_core_rate(MaintainedFleets(n, s), n, b, m)
                for s in V1_SCENARIOS
            ),
        )
        fleets = f"{b} fleet{'s' if b > 1 else ''} x {n} UAVs"
        print(f"| FleetSimulator, {fleets} | UAV-missions/s | {meds[0]:,.0f} | | 1.0x |")
        for s, med in zip(V1_SCENARIOS, meds[1:], strict=True):
            print(
                f"| MaintainedFleets, {s}, {fleets} | UAV-missions/s | {med:,.0f} | "
                f"FleetSimulator | {meds[0] / med:.2f}x |"
            )
    print(f"load average after: {load()}")


def interleaved(repeats: int, *measures) -> list[float]:
    """Median of each measurement, the repeats taken in turn so that load changes hit them all."""
    runs = [[m() for m in measures] for _ in range(repeats)]
    return [statistics.median(r[i] for r in runs) for i in range(len(measures))]


def batched_rows(repeats: int) -> list[tuple[str, str, float, str, float, str]]:
    rows = []
    b, n = 256, 4
    single, vec = interleaved(
        repeats, lambda: single_gym_rate(n, 3000), lambda: vector_rate(b, n, 200)
    )
    target_rate, target_ratio = VEC_TARGET
    rows.append((f"gym.make, 1 fleet x {n} UAVs", "fleet-missions/s", single, "", 1.0, ""))
    ok = vec >= target_rate and vec / single >= target_ratio
    rows.append(
        (
            f"gym.make_vec, {b} fleets x {n} UAVs",
            "fleet-missions/s",
            vec,
            "gym.make",
            vec / single,
            f">= {target_rate:,.0f}/s, >= {target_ratio:.0f}x: {'met' if ok else 'MISSED'}",
        )
    )
    b1 = 64
    sync, native = interleaved(
        repeats,
        lambda: vector_rate(b1, n, 30, V1_ALLOCATION_ID, "sync"),
        lambda: vector_rate(b1, n, 200, V1_ALLOCATION_ID),
    )
    rows.append((f"v1 SyncVectorEnv, {b1} x {n}", "fleet-missions/s", sync, "", 1.0, ""))
    rows.append(
        (f"v1 gym.make_vec, {b1} x {n}", "fleet-missions/s", native, "SyncVectorEnv",
         native / sync, "")
    )  # fmt: skip
    try:
        import stable_baselines3  # noqa: F401
    except ImportError:
        rows.append(("native SB3 vec env", "", float("nan"), "", float("nan"), "no SB3: skipped"))
        return rows
    from uav_fleet_env.wrappers import make_native_sb3_vec_env, make_sb3_vec_env

    fleets = 32
    route, native = interleaved(
        repeats,
        lambda: sb3_rate(
            make_sb3_vec_env(uav_fleet_v0.parallel_env(n_uavs=n), num_vec_envs=fleets), fleets, 25
        ),
        lambda: sb3_rate(make_native_sb3_vec_env(num_envs=fleets, n_uavs=n), fleets, 250),
    )
    v1 = uav_fleet_v1.parallel_env(n_uavs=n, scenario="maintenance", agent_death="mask")
    route1, native1 = interleaved(
        repeats,
        lambda: sb3_rate(make_sb3_vec_env(v1, num_vec_envs=fleets), fleets, 25),
        lambda: sb3_rate(
            make_native_sb3_vec_env(num_envs=fleets, n_uavs=n, env="uav_fleet_v1"), fleets, 250
        ),
    )
    rows.append(
        (f"v1 SuperSuit SB3 route, {fleets} x {n}", "fleet-missions/s", route1, "", 1.0, "")
    )
    rows.append((f"v1 native SB3 vec env, {fleets} x {n}", "fleet-missions/s", native1,
                 "SuperSuit route", native1 / route1, ""))  # fmt: skip
    rows.append((f"SuperSuit SB3 route, {fleets} x {n}", "fleet-missions/s", route, "", 1.0, ""))
    ok = native / route >= SB3_TARGET
    rows.append(
        (
            f"native SB3 vec env, {fleets} x {n}",
            "fleet-missions/s",
            native,
            "SuperSuit route",
            native / route,
            f">= {SB3_TARGET:.0f}x: {'met' if ok else 'MISSED'}",
        )
    )
    return rows


AGAINST_PATHS: dict[str, str] = {
    "v0 ParallelEnv, 4 UAVs": "1 / parallel_env_rate(4, 3000)",
    "v0 ParallelEnv, 12 UAVs": "1 / parallel_env_rate(12, 2000)",
    **{
        f"v1 ParallelEnv, {s}, mask, 4 UAVs": f"1 / v1_parallel_env_rate(4, {s!r}, 'mask', 2000)"
        for s in (*V1_SCENARIOS, "prescriptive")
    },
    "v0 gym.make, 4 UAVs": "1 / single_gym_rate(4, 2000)",
    "v1 gym.make, 4 UAVs": f"1 / single_gym_rate(4, 2000, {V1_ALLOCATION_ID!r})",
    "v0 gym.make_vec, 256 x 4": "1 / vector_rate(256, 4, 100)",
    "v1 gym.make_vec, 64 x 4": f"1 / vector_rate(64, 4, 100, {V1_ALLOCATION_ID!r})",
}
"""Path name -> the expression (of this script's functions, public APIs only, so that it runs on
an older tree too) giving its time per (fleet-)mission."""


INSTRUCTION_PATHS: dict[str, tuple[str, int, int]] = {
    "v0 ParallelEnv, 4 UAVs": ("parallel_env_rate(4, {m})", 10, 1010),
    "v0 gym.make, 4 UAVs": ("single_gym_rate(4, {m})", 10, 1010),
    "v1 gym.make, 4 UAVs": (f"single_gym_rate(4, {{m}}, {V1_ALLOCATION_ID!r})", 10, 610),
    "v1 ParallelEnv, maintenance, mask, 4 UAVs": (
        "v1_parallel_env_rate(4, 'maintenance', 'mask', {m})",
        10,
        610,
    ),
    "v0 gym.make_vec, 256 x 4": ("vector_rate(256, 4, {m})", 10, 110),
    "v1 gym.make_vec, 64 x 4": (f"vector_rate(64, 4, {{m}}, {V1_ALLOCATION_ID!r})", 10, 110),
}
"""Path name -> (expression of the missions or steps ``m``, the two lengths counted)."""


def export_tree(rev: str, into: str) -> Path:
    """The files of ``rev`` of this repository under ``into`` (``git archive``); a revision git
    does not know is a ``SystemExit`` naming it."""
    repo = Path(__file__).resolve().parents[1]
    done = subprocess.run(
        ["git", "-C", str(repo), "archive", "--format=tar", rev], capture_output=True
    )
    if done.returncode != 0:
        raise SystemExit(f"--against {rev!r}: {done.stderr.decode().strip()}")
    tar = Path(into) / "tree.tar"
    tar.write_bytes(done.stdout)
    tree = Path(into) / "tree"
    with tarfile.open(tar) as archive:
        archive.extractall(tree, filter="data")
    return tree


def time_in(tree: Path, expression: str) -> float:
    """``expression`` evaluated by this script's functions in a fresh process whose
    ``uav_fleet_env`` is ``tree``'s."""
    code = (
        f"import sys; sys.path[:0] = [{str(tree)!r}, {str(Path(__file__).parent)!r}]; "
        "import uav_fleet_env, bench_env; "
        f"assert uav_fleet_env.__file__.startswith({str(tree)!r}), uav_fleet_env.__file__; "
        f"print(repr(eval({expression!r}, vars(bench_env))))"
    )
    env = {**os.environ, "PYTHONPATH": "", "OMP_NUM_THREADS": "1"}
    done = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, env=env, cwd=tree
    )
    if done.returncode != 0:
        return math.nan  # a path that tree does not have (a scenario added since)
    return float(done.stdout.strip().splitlines()[-1])


def instructions_in(tree: Path, expression: str) -> int:
    """Instructions ``valgrind --tool=callgrind`` counts for ``expression`` (as :func:`time_in`
    runs it) in a fresh process whose ``uav_fleet_env`` is ``tree``'s."""
    code = (
        f"import sys; sys.path[:0] = [{str(tree)!r}, {str(Path(__file__).parent)!r}]; "
        f"import bench_env; eval({expression!r}, vars(bench_env))"
    )
    env = {**os.environ, "PYTHONPATH": "", "PYTHONHASHSEED": "0", "OMP_NUM_THREADS": "1",
           "OPENBLAS_NUM_THREADS": "1"}  # fmt: skip
    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp) / "callgrind.out"
        done = subprocess.run(
            ["valgrind", "--tool=callgrind", f"--callgrind-out-file={out}",
             os.path.realpath(sys.executable), "-c", code],
            capture_output=True, text=True, env=env, cwd=tree,
        )  # fmt: skip
    counted = [ln for ln in done.stderr.splitlines() if "Collected :" in ln]
    if done.returncode != 0 or not counted:
        raise SystemExit(f"callgrind failed on {expression!r} in {tree}: {done.stderr[-500:]}")
    return int(counted[-1].split(":")[-1].replace(",", "").strip())


def against_instructions(rev: str) -> None:
    """``--against REV --instructions``: instructions per mission of each path, both trees."""
    if shutil.which("valgrind") is None:
        raise SystemExit("--instructions needs valgrind (Debian's package valgrind)")
    with tempfile.TemporaryDirectory() as tmp:
        base = export_tree(rev, tmp)
        here = Path(__file__).resolve().parents[1]
        print(f"| path | this tree, instructions per step | {rev} | this / {rev} |")
        print("|---|---:|---:|---:|")
        for name, (expr, short, long) in INSTRUCTION_PATHS.items():
            per = []
            for tree in (here, base):
                counts = [instructions_in(tree, expr.format(m=m)) for m in (short, long)]
                per.append((counts[1] - counts[0]) / (long - short))
            print(f"| {name} | {per[0]:,.0f} | {per[1]:,.0f} | {per[0] / per[1]:.3f} |", flush=True)


def against(rev: str, repeats: int) -> None:
    """The side-by-side table of ``--against`` (see the module docstring)."""
    with tempfile.TemporaryDirectory() as tmp:
        base = export_tree(rev, tmp)
        here = Path(__file__).resolve().parents[1]
        print(f"load average before: {load()}")
        print(f"| path | this tree, us per mission | {rev}, us per mission | this / {rev} |")
        print("|---|---:|---:|---:|")
        for name, expr in AGAINST_PATHS.items():
            runs = [(time_in(here, expr), time_in(base, expr)) for _ in range(repeats)]
            new, old = (statistics.median(r[i] for r in runs) * 1e6 for i in (0, 1))
            ratio = "-" if math.isnan(old) else f"{new / old:.3f}"
            print(f"| {name} | {new:,.1f} | {old:,.1f} | {ratio} |", flush=True)
        print(f"load average after: {load()}")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--repeats", type=int, default=7)
    parser.add_argument(
        "--against", metavar="REV", help="time every public path on this tree and on REV's"
    )
    parser.add_argument(
        "--instructions",
        action="store_true",
        help="with --against: count instructions per mission under callgrind, not time",
    )
    parser.add_argument(
        "--only", choices=("all", "core", "batched"), default="all", help="which table(s) to run"
    )
    parser.add_argument(
        "--reference", metavar="DIR", help="the paper's public simulator, to run side by side"
    )
    args = parser.parse_args()
    if args.against:
        if args.instructions:
            against_instructions(args.against)
        else:
            against(args.against, args.repeats)
        return
    if args.instructions:
        parser.error("--instructions counts a path on two trees: give --against REV")
    if args.only != "core":
        print(f"load average before the batched table: {load()}")
        batched = batched_rows(args.repeats)
        print(f"| batched path | unit | median of {args.repeats} | vs | ratio | target |")
        print("|---|---|---:|---|---:|---|")
        for name, unit, med, base, ratio, target in batched:
            value, times = ("-", "-") if math.isnan(med) else (f"{med:,.0f}", f"{ratio:,.1f}x")
            print(f"| {name} | {unit} | {value} | {base} | {times} | {target} |")
        print()
    if args.only == "batched":
        return

    reference = load_reference(args.reference) if args.reference else None
    print(f"load average before the core table: {load()}")
    print(f"| path | unit | median of {args.repeats} | vs the paper's simulator |")
    print("|---|---|---:|---:|")
    for n in (4, 12):
        measures = [lambda n=n: parallel_env_rate(n, 5000)]
        if reference is not None:
            measures.append(lambda n=n: reference_rate(reference, n, max(200, 2000 // n)))
        meds = interleaved(args.repeats, *measures)
        speedup = f"{meds[0] / meds[1]:,.1f}x" if reference is not None else "-"
        print(f"| ParallelEnv, {n} UAVs | missions/s | {meds[0]:,.0f} | {speedup} |")
        if reference is not None:
            print(f"| paper's simulator, {n} UAVs | missions/s | {meds[1]:,.0f} | 1.0x |")
    for n, b in ((12, 1024), (4, 1024), (12, 64)):
        # Warm-up refills the noise buffers once before timing.
        med = interleaved(args.repeats, lambda n=n, b=b: core_rate(n, b, 64))[0]
        print(f"| core, {b} fleets x {n} UAVs | UAV-missions/s | {med:,.0f} | |")
    print(f"load average after: {load()}")
    print()
    v1_rows(args.repeats)


def load() -> str:
    return " ".join(f"{x:.2f}" for x in os.getloadavg())


if __name__ == "__main__":
    main()
