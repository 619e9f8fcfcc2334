"""The faster-update candidates of ``benchmarks/bench_sac.py --variants`` (issue 27) are the
default update's networks and samples: a variant that computed something else would time
nothing worth adopting."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import torch

from benchmarks import bench_sac

REPO = Path(__file__).resolve().parents[1]


def test_the_stacked_critics_are_the_twin_critics():
    agent = bench_sac.make_agent("dirichlet", 42, 4, (16, 16), 32)
    stacked = bench_sac._StackedTwinQ(agent.critic)
    obs, action = torch.rand(5, 42), torch.rand(5, 4)
    for mine, theirs in zip(stacked(obs, action), agent.critic(obs, action), strict=True):
        torch.testing.assert_close(mine, theirs)


def test_every_variant_updates_and_is_reported():
    agents = bench_sac.variant_agents("dirichlet", 42, 4, (8,), 16)
    assert agents[next(k for k in agents if k.startswith("batch"))][0].config.batch_size == 64
    for name, (agent, _) in agents.items():
        before = [p.detach().clone() for p in agent.critic.parameters()]
        agent.update()
        after = list(agent.critic.parameters())
        assert any(not torch.equal(a, b) for a, b in zip(after, before, strict=True)), name
    done = subprocess.run(
        [sys.executable, "benchmarks/bench_sac.py", "--variants", "--policies", "dirichlet",
         "--repeats", "1", "--updates", "4", "--hidden", "8", "--batch", "16"],
        cwd=REPO, capture_output=True, text=True, env={"PYTHONPATH": str(REPO), "PATH": ""},
    )  # fmt: skip
    assert done.returncode == 0, done.stderr[-2000:]
    for name in agents:
        assert name in done.stdout
