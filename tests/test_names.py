"""One name for one thing (issue 28): the episode length is ``max_cycles`` and the fleet size
``n_uavs`` in every env, view, harness, trainer, file and CLI. The retired names are refused
with the new one named, never accepted as aliases."""

from __future__ import annotations

import re
import subprocess
from pathlib import Path

import gymnasium as gym
import pytest
import torch

import uav_fleet_env  # noqa: F401  (registers the Gymnasium ids)
from allocator.checkpoint import load_policy
from allocator.train import TrainConfig
from uav_fleet_env import uav_fleet_v0, uav_fleet_v1
from uav_fleet_env.checks import RENAMED

REPO = Path(__file__).resolve().parents[1]
PRETRAINED = REPO / "allocator" / "pretrained" / "uav_fleet_v0-n4.pt"


@pytest.mark.parametrize(
    ("make", "old", "new"),
    [
        (uav_fleet_v1.parallel_env, "horizon", "max_cycles"),
        (uav_fleet_v1.parallel_env, "fleet_size", "n_uavs"),
        (uav_fleet_v0.parallel_env, "fleet_size", "n_uavs"),
        (uav_fleet_v0.parallel_env, "max_missions", "max_cycles"),
        (lambda **kw: gym.make("uav_fleet/MaintainedFleetAllocation-v0", **kw), "horizon",
         "max_cycles"),
    ],
)  # fmt: skip
def test_an_env_refuses_a_retired_name_and_names_the_new_one(make, old, new):
    with pytest.raises(TypeError, match=f"'{old}'; it is now called '{new}'"):
        make(**{old: 5})


def test_both_envs_take_max_cycles_and_end_there():
    for env in (uav_fleet_v0.parallel_env(n_uavs=3, max_cycles=4),
                uav_fleet_v1.parallel_env(n_uavs=3, max_cycles=4)):  # fmt: skip
        env.reset(seed=0)
        steps = 0
        while env.agents:
            env.step({a: env.action_space(a).sample() for a in env.agents})
            steps += 1
        assert steps <= 4 and env.max_cycles == 4


def test_a_config_of_the_old_names_is_refused_with_the_new_ones():
    tree = TrainConfig().resolved().to_dict()
    tree["fleet_size"] = tree.pop("n_uavs")
    with pytest.raises(ValueError, match="'fleet_size'; it is now called 'n_uavs'"):
        TrainConfig.from_dict(tree)


def test_a_checkpoint_written_before_the_rename_is_refused_by_name(tmp_path):
    state = torch.load(PRETRAINED, weights_only=True)
    old = dict(state, format="uav-fleet-rl/policy/3")
    old["train_config"] = {RENAMED.get(k, k): v for k, v in state["train_config"].items()}
    torch.save(old, tmp_path / "old.pt")
    with pytest.raises(ValueError, match="earlier version of uav-fleet-rl"):
        load_policy(tmp_path / "old.pt")


RETIRED = re.compile(r"fleet_sizes?\b|fleet-sizes?\b|max_missions|max-missions|horizon=|"
                     r"[\"'`.]horizon\b")  # fmt: skip
ALLOWED = {"uav_fleet_env/checks.py"}


def test_no_committed_file_uses_a_retired_name():
    """Docs, code, notebooks and results speak the one name; prose may still say 'horizon'.
    The planner's look-ahead is ``lookahead``, not an episode length. Tests may name a retired
    name to see it refused (a test that passes one to an env fails by itself)."""
    names = subprocess.run(["git", "ls-files"], cwd=REPO, capture_output=True, text=True,
                           check=True).stdout.split()  # fmt: skip
    offenders = []
    for name in names:
        path = REPO / name
        if (
            name in ALLOWED
            or name.startswith("tests/")
            or not path.is_file()
            or path.suffix in {".pt", ".png", ".gif"}
        ):
            continue
        try:
            text = path.read_text()
        except UnicodeDecodeError:
            continue
        lines = enumerate(text.splitlines(), 1)
        offenders += [
            f"{name}:{i}: {line.strip()[:120]}" for i, line in lines if RETIRED.search(line)
        ]
    assert not offenders, offenders
