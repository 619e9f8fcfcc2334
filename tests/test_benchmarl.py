"""BenchMARL on the fleet (issue 28): the tasks ``uav_fleet/v0`` and ``uav_fleet/v1``
(``uav_fleet_env.integrations.benchmarl_task``) train for 200 frames with MAPPO and IPPO (MLP
models, CPU), from Python and from BenchMARL's hydra command line.

BenchMARL pins torchrl < 0.12, so it has its own environment: ``benchmarl`` in
``.ci/integrations.sh``. Where it is not installed (the core suite) every test but the first is
skipped, with the reason.
"""

from __future__ import annotations

import csv
import importlib.util
import math
import os
import subprocess
import sys
from pathlib import Path

import pytest
import torch

torch.set_num_threads(1)

REPO = Path(__file__).resolve().parents[1]
SKIP = "benchmarl not installed (its venv: bash .ci/integrations.sh; pip install -e '.[benchmarl]')"
FRAMES, PER_BATCH = 200, 100  # two iterations
N_AGENTS = {"V0": 4, "V1": 8}  # the yaml's n_uavs
ACTION_DIM = {"V0": 1, "V1": 2}  # [share weight] / [share weight, maintenance request]


def benchmarl_task():
    pytest.importorskip("benchmarl", reason=SKIP)
    return pytest.importorskip("uav_fleet_env.integrations.benchmarl_task")


try:
    from benchmarl.experiment import Callback
except ImportError:  # the core suite: the tests that use it are skipped
    Callback = object


class Record(Callback):
    """What the experiment collected, trained on and evaluated (a module-level class: BenchMARL
    pickles its callbacks with the experiment's config)."""

    def __init__(self):
        super().__init__()
        self.batches, self.losses, self.rollouts = [], [], []

    def on_batch_collected(self, batch):
        self.batches.append(batch)

    def on_train_end(self, training_td, group):
        self.losses.append((group, training_td))

    def on_evaluation_end(self, rollouts):
        self.rollouts += rollouts


def test_module_imports_without_benchmarl_and_names_the_extra():
    """The core install imports the module (pytest's doctests do); using it names the extra."""
    from uav_fleet_env.integrations import benchmarl_task

    if importlib.util.find_spec("benchmarl") is not None:
        from benchmarl.environments import Task

        assert issubclass(benchmarl_task.UAVFleetTask, Task)
        return
    with pytest.raises(ImportError, match=r"pip install -e '\.\[benchmarl\]'"):
        benchmarl_task.UAVFleetTask  # noqa: B018


def test_yaml_configs_are_the_issues_tasks():
    m = benchmarl_task()
    assert m.UAVFleetTask.V0.get_from_yaml().config == {"n_uavs": 4}
    v1 = m.UAVFleetTask.V1.get_from_yaml()
    assert v1.config == {"scenario": "maintenance", "n_uavs": 8, "agent_death": "mask"}
    assert v1.env_name() == "uav_fleet" and v1.supports_continuous_actions()
    assert not v1.supports_discrete_actions()


def test_training_copies_are_seeded_apart():
    """BenchMARL builds every training copy from one function: copy k gets seed + k."""
    m = benchmarl_task()
    task = m.UAVFleetTask.V0.get_task({"n_uavs": 3})
    make = task.get_env_fun(num_envs=2, continuous_actions=True, seed=7, device="cpu")
    first, second = (make().reset()["uav", "observation"] for _ in range(2))
    assert not torch.equal(first, second)
    again = task.get_env_fun(num_envs=2, continuous_actions=True, seed=7, device="cpu")
    assert torch.equal(again().reset()["uav", "observation"], first)  # reproducible


def test_prescriptive_scenario_is_a_v1_task():
    """The v1 task takes any scenario: ``prescriptive``'s forecast reaches the observations."""
    m = benchmarl_task()
    task = m.UAVFleetTask.V1.get_task({"scenario": "prescriptive", "n_uavs": 4,
                                       "agent_death": "mask"})  # fmt: skip
    env = task.get_env_fun(num_envs=1, continuous_actions=True, seed=3, device="cpu")()
    td = env.reset()
    assert td["uav", "observation"].shape == (4, 10 + 7 + 30)  # own entries, then the forecast
    assert td["state"].shape[-1] == 4 * 12 + 5 + 30
    out = env.rand_step(td)
    assert out["next", "uav", "reward"].shape[0] == 4


def run_experiment(task_name: str, algorithm: str, save_folder: Path):
    m = benchmarl_task()
    from benchmarl.algorithms import IppoConfig, MappoConfig
    from benchmarl.experiment import Experiment, ExperimentConfig
    from benchmarl.models import MlpConfig

    config = ExperimentConfig.get_from_yaml()  # BenchMARL's defaults, made small:
    config.max_n_frames = FRAMES
    config.on_policy_collected_frames_per_batch = PER_BATCH
    config.on_policy_n_envs_per_worker = 2
    config.on_policy_minibatch_size = 50
    config.on_policy_n_minibatch_iters = 1
    config.evaluation_interval = FRAMES  # one evaluation episode, at the end
    config.evaluation_episodes = 1
    config.loggers = ["csv"]
    config.save_folder = str(save_folder)
    config.sampling_device = config.train_device = config.buffer_device = "cpu"
    algorithm_config = {"mappo": MappoConfig, "ippo": IppoConfig}[algorithm].get_from_yaml()
    mlp = MlpConfig.get_from_yaml()
    record = Record()
    experiment = Experiment(
        task=m.UAVFleetTask[task_name].get_from_yaml(),
        algorithm_config=algorithm_config,
        model_config=mlp,
        critic_model_config=mlp,
        seed=0,
        config=config,
        callbacks=[record],
    )
    experiment.run()
    return experiment, record


@pytest.mark.parametrize(
    ("task_name", "algorithm"), [("V0", "mappo"), ("V1", "mappo"), ("V0", "ippo")]
)
def test_experiment_trains_on_the_fleet(task_name, algorithm, tmp_path):
    experiment, record = run_experiment(task_name, algorithm, tmp_path)
    n = N_AGENTS[task_name]
    assert experiment.total_frames == FRAMES and experiment.n_iters_performed == 2
    assert experiment.group_map == {"uav": [f"uav_{i}" for i in range(n)]}
    assert experiment.observation_spec["uav", "observation"].shape[0] == n
    assert experiment.action_spec["uav", "action"].shape == (n, ACTION_DIM[task_name])
    assert experiment.state_spec is not None  # MAPPO's critic reads the state
    assert experiment.max_steps == experiment.test_env.unwrapped.max_cycles
    # BenchMARL requires torchvision (for videos); .ci/integrations.sh leaves it out
    assert "torchvision" not in sys.modules

    assert len(record.batches) == 2 and all(b.numel() == PER_BATCH for b in record.batches)
    assert len(record.losses) == 2 and {g for g, _ in record.losses} == {"uav"}
    for _, td in record.losses:
        for key in ("loss_objective", "loss_critic", "loss_entropy"):
            assert torch.isfinite(td[key]).all(), key

    for batch in record.batches:  # the rewards are our env's, as its infos account for them
        reward = batch["next", "uav", "reward"].squeeze(-1)
        info = batch["next", "uav", "info"]
        if task_name == "V0":  # the mission's distance, 0 if any UAV failed in it
            failed = (info["failed_component"] >= 0).any(-1, keepdim=True)
            expected = torch.where(failed, 0.0, info["mission_distance"])
        else:  # covered distance net of repair and maintenance costs
            expected = info["reward"]
        torch.testing.assert_close(reward, expected)
        assert (reward == reward[..., :1]).all()  # cooperative: every UAV gets the team's
    assert any(b["next", "uav", "reward"].abs().sum() > 0 for b in record.batches)
    if task_name == "V1":  # the maintenance scenario did its thing within 200 frames
        up = torch.cat([b["next", "uav", "info", "up"] for b in record.batches])
        assert (up == 0).any() and (up == 1).any()

    assert record.rollouts  # evaluation: whole episodes, deterministic actions
    for rollout in record.rollouts:
        assert rollout["next", "done"][-1].all() and len(rollout) <= experiment.max_steps
        if task_name == "V1":  # v1 runs its scenario's horizon (it terminates in attrition only)
            assert len(rollout) == experiment.max_steps

    scalars = next(tmp_path.rglob("scalars"))  # the csv logger wrote what it counted
    with (scalars / "counters_total_frames.csv").open() as f:
        assert [int(float(row[-1])) for row in csv.reader(f)] == [PER_BATCH, FRAMES]
    with (scalars / "eval_reward_episode_reward_mean.csv").open() as f:
        assert all(math.isfinite(float(row[-1])) for row in csv.reader(f))


def test_hydra_command_line(tmp_path):
    """``python -m uav_fleet_env.integrations.benchmarl_task`` is BenchMARL's run.py with the
    tasks: a task key overridden on the command line reaches the env."""
    benchmarl_task()
    overrides = [
        "algorithm=mappo",
        "task=uav_fleet/v0",
        "task.n_uavs=3",
        f"experiment.max_n_frames={FRAMES}",
        f"experiment.on_policy_collected_frames_per_batch={PER_BATCH}",
        "experiment.on_policy_n_envs_per_worker=2",
        "experiment.on_policy_minibatch_size=50",
        "experiment.on_policy_n_minibatch_iters=1",
        "experiment.evaluation=false",
        "experiment.loggers=[csv]",
        f"hydra.run.dir={tmp_path}",
    ]
    env = {
        **os.environ,
        "PYTHONPATH": os.pathsep.join([str(REPO), os.environ.get("PYTHONPATH", "")]),
    }
    done = subprocess.run(
        [sys.executable, "-m", "uav_fleet_env.integrations.benchmarl_task", *overrides],
        cwd=tmp_path, capture_output=True, text=True, env=env, timeout=300,
    )  # fmt: skip
    assert done.returncode == 0, done.stderr[-3000:]
    assert "Task: uav_fleet/v0" in done.stdout
    share = next(tmp_path.rglob("collection_uav_info_share.csv"))  # an info key of our env
    with share.open() as f:  # task.n_uavs=3 reached the env: the shares of 3 UAVs sum to 1
        assert [float(row[-1]) for row in csv.reader(f)] == pytest.approx([1 / 3, 1 / 3])
    with next(tmp_path.rglob("counters_total_frames.csv")).open() as f:
        assert [int(float(row[-1])) for row in csv.reader(f)] == [PER_BATCH, FRAMES]
