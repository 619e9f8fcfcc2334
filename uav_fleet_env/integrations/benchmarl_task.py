"""BenchMARL tasks ``uav_fleet/v0`` and ``uav_fleet/v1``: the fleet as a BenchMARL environment,
through TorchRL's ``PettingZooWrapper`` (one agent group ``"uav"``, continuous actions, the
global state for centralised critics such as MAPPO's).

Install: ``pip install -e ".[benchmarl]"`` (docs/integrations.md gives the torch pin). Each task's
config is ``conf/task/uav_fleet/<task>.yaml`` beside this module: the keywords of
``uav_fleet_v0.parallel_env`` / ``uav_fleet_v1.parallel_env``. In Python::

    from benchmarl.algorithms import MappoConfig
    from benchmarl.experiment import Experiment, ExperimentConfig
    from benchmarl.models import MlpConfig
    from uav_fleet_env.integrations.benchmarl_task import UAVFleetTask

    task = UAVFleetTask.V1.get_from_yaml()    # or .get_task({"n_uavs": 4}): your own config
    mlp = MlpConfig.get_from_yaml()
    Experiment(task=task, algorithm_config=MappoConfig.get_from_yaml(), model_config=mlp,
               critic_model_config=mlp, seed=0, config=ExperimentConfig.get_from_yaml()).run()

From the shell, BenchMARL's hydra command line with our tasks added (``main`` below)::

    python -m uav_fleet_env.integrations.benchmarl_task algorithm=mappo task=uav_fleet/v1

BenchMARL's documented way to add a task is a ``Task`` enum and a ``TaskClass`` placed inside its
own package, with the yaml in its ``conf/task/``; a library cannot write there, so the enum here
reads the yaml beside this module, and ``main`` adds the tasks to BenchMARL's registry and this
``conf/`` to hydra's search path.
"""

from __future__ import annotations

import itertools
import sys
import warnings
from pathlib import Path

from .. import uav_fleet_v0, uav_fleet_v1

CONF = Path(__file__).resolve().parent / "conf"

try:
    import yaml  # BenchMARL's (through hydra), not a core dependency
    from benchmarl.environments import Task
    from benchmarl.environments.pettingzoo.common import PettingZooClass
    from torchrl.envs.libs.pettingzoo import PettingZooWrapper
except ImportError as e:  # the core install; pytest imports every module here for its doctests
    _missing = e

    def __getattr__(name: str):
        if name not in ("UAVFleetTask", "UAVFleetClass"):
            raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
        raise ImportError(
            f"{name} needs BenchMARL: pip install -e '.[benchmarl]' (see docs/integrations.md)"
        ) from _missing

else:

    class UAVFleetClass(PettingZooClass):
        """BenchMARL's PettingZoo task class (its spec methods split the wrapper's specs into
        observation, state, info and action), building our env instead of PettingZoo's own."""

        def get_env_fun(self, num_envs, continuous_actions, seed, device):
            make = {"V0": uav_fleet_v0, "V1": uav_fleet_v1}[self.name].parallel_env
            config = dict(self.config)
            # BenchMARL makes its num_envs training copies from this one function (a SerialEnv)
            # and never seeds them apart: copy k gets seed + k, or every copy would play the same
            # missions and wear (seed=None: fresh entropy in each).
            seeds = itertools.count(seed) if seed is not None else itertools.repeat(None)
            return lambda: PettingZooWrapper(
                env=make(**config),
                return_state=True,  # MAPPO's critic reads the global state
                categorical_actions=False,  # concerns Discrete actions only; ours are Box
                seed=next(seeds),
                device=device,
            )  # use_mask=False: v0 and v1 "mask" keep every UAV in every step, ending together

        def supports_continuous_actions(self) -> bool:
            return True

        def supports_discrete_actions(self) -> bool:
            return False

        def has_render(self, env) -> bool:
            # No rgb_array frames: no video in evaluation (which would need torchvision and av)
            return False

        def max_steps(self, env) -> int:
            # TorchRL forwards unknown attributes to the PettingZoo env: its episode length
            return env.unwrapped.max_cycles

        @staticmethod
        def env_name() -> str:
            return "uav_fleet"

    class UAVFleetTask(Task):
        """``uav_fleet_v0`` and ``uav_fleet_v1``; configs from ``conf/task/uav_fleet/``."""

        V0 = None
        V1 = None

        @staticmethod
        def associated_class():
            return UAVFleetClass

        def get_from_yaml(self, path: str | None = None):
            # BenchMARL's own reads its package's conf/task/; ours ship beside this module
            file = Path(path) if path else CONF / "task" / "uav_fleet" / f"{self.name.lower()}.yaml"
            return self.get_task(config=yaml.safe_load(file.read_text()) or {})


def main(argv: list[str] | None = None) -> None:
    """BenchMARL's command line (``benchmarl/run.py``: hydra overrides) with these tasks."""
    from benchmarl.environments import task_config_registry
    from benchmarl.run import hydra_experiment

    tasks = UAVFleetTask.__members__.items()
    task_config_registry.update({f"uav_fleet/{name.lower()}": task for name, task in tasks})
    # BenchMARL looks for a TaskConfig dataclass inside its own package, warns that ours is not
    # there, and loads the yaml as is (our keywords are checked by parallel_env instead)
    warnings.filterwarnings("ignore", "TaskConfig python dataclass not found")
    args = sys.argv[1:] if argv is None else argv
    sys.argv = [sys.argv[0], *args, f"hydra.searchpath=[file://{CONF}]"]  # hydra reads sys.argv
    hydra_experiment()


if __name__ == "__main__":
    main()
