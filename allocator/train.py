"""Train the centralized SAC allocator on the UAV fleet.

    python allocator/train.py --n-uavs 4 --sac.policy dirichlet --seed 0 --total-steps 10000 \\
        --out runs/n4-dirichlet-s0
    python allocator/train.py --resume runs/n4-dirichlet-s0      # continue exactly
    python allocator/train.py --arch set --n-uavs-list 4 8 12 --features.action direct \\
        --out runs/set-s0       # one policy for every fleet size (docs/set_allocator.md)
    python allocator/train.py --env uav_fleet_v1 --arch set --n-uavs-list 4 8 12 \\
        --features.action direct --total-steps 9000 --checkpoint-every 3000 \\
        --out runs/v1-s0        # shares and maintenance requests, learned together

(``uav-fleet-train`` and ``python -m allocator.train`` are the same command.) The method is the
Dirichlet SAC of Sahin, Gürsoy and Schuller, "Prescriptive Dirichlet Task Allocation Policy with
Deep Reinforcement Learning" (section 3.4, hyperparameters of section 4.1 / Table 1, training
curves of section 5.2.1 / Figure 3); ``docs/allocator.md`` lists where we depart from it.

Reads top to bottom: config, environment, agent, the loop (act, step, store, update), periodic
deterministic evaluation paired against ``proportional``, checkpoints. The environment is
``allocator.env.AllocatorEnv``: the batched fleet every API steps
(``uav_fleet_env.batched.FleetBatch``, ``num_envs`` fleets in one core call, auto-reset) seen
through the allocator's features (the fleet state plus the observed wear history,
``allocator.features``), its actions mapped to each UAV's share. ``--env uav_fleet_v1`` trains
the set allocator with its maintenance head on ``allocator.maintained.MaintainedSetAllocatorEnv``
instead (failures, repairs and preventive maintenance; evaluations paired against
``wear_aware+life10``; docs/set_allocator.md).

Writes to the run directory: ``config.json`` (resolved), ``metrics.csv`` (training),
``episodes.csv`` (one row per finished training episode, labelled like every log row with the
step count that includes the step it ended in), ``eval.csv``, ``last.pt`` (everything
to resume), ``best.pt`` (the best evaluated policy, small), ``training_curve.png`` (the paper's
Figure 3 style) and TensorBoard events if ``tensorboard`` is installed.

``last.pt`` holds the replay buffer's filled rows (never its unused capacity): about
``transitions x (2 x features + N + 3) x 4`` bytes, transitions = ``min(step x num_envs,
buffer_size)``. With the defaults (32 fleets) that is ~150 MB for 4 UAVs at 10,000 steps (55
features), ~290 MB for 8 and ~430 MB for 12; the first checkpoint (step 5000) is half of it.
``best.pt`` has no buffer (under 1 MB).

Progress: a tqdm bar on a terminal; when stdout is not a terminal (a log file, CI, ``nohup``) a
plain line every 5 % of ``total_steps`` instead (step, time, recent missions, entropy, alpha).
"""

from __future__ import annotations

import argparse
import dataclasses
import math
import os
import shlex
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

if __package__ in (None, ""):  # `python allocator/train.py` as well as `python -m allocator.train`
    sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import numpy as np

from allocator.checkpoint import save_policy, to_numpy, to_torch
from allocator.checkpoint_file import TRAIN_FORMAT, atomic_save, checkpoint_step, read_checkpoint
from allocator.cli import (
    add_config_arguments,
    coerce,
    console_prog,
    flatten,
    from_dict,
    from_flat,
    given_settings,
    parse_config_args,
    settings,
    to_dict,
)
from allocator.env import AllocatorEnv, SetAllocatorEnv
from allocator.features import FeatureConfig, rule_request_column, scenario_columns
from allocator.maintained import (
    MaintainedSetAllocatorEnv,
    act_on_up,
    paired_v1_evaluation,
    reference_policy,
    residual_prior,
)
from allocator.plots import plot_run
from allocator.policy import paired_evaluation
from allocator.replay import ReplayBuffer, check_buffer_memory
from allocator.run_directory import RunDirectory, actor_learned
from allocator.sac import (
    SACAgent,
    SACConfig,
    check_network_size,
    metrics_to_floats,
    set_torch_threads,
)
from allocator.scaling import Scaling
from allocator.set_sac import DEFAULT_REQUEST_ENTROPY, DEFAULT_SET_HIDDEN, SET_POLICIES, SetSACAgent
from uav_fleet_env.core import MissionParams
from uav_fleet_env.core.maintenance import SCENARIOS, MaintenanceParams, scenario_params

ENVS = ("uav_fleet_v0", "uav_fleet_v1")
ARCHES = ("mlp", "set")
WARMUP_POLICIES = ("random", "prognostic", "policy", "rule")
RULE_WARMUP_FAILURES = 0.25
"""warmup_policy 'rule': the share of the fleet slots that fly the rule's shares without its
maintenance through the warm-up (run to failure), so that the critic has seen what a failure
costs before the actor learns. A rule that never fails teaches it nothing of the kind, and a
head improved on that critic stops asking (measured: 17.6 visits per episode, then 0 and 25
failures, 1000 updates after the critic burn-in)."""
PROGRESS_LINES = 20
"""Plain progress lines per run when stdout is not a terminal (one every 5 % of total_steps)."""
ESTIMATE_AFTER = 10
"""Learning steps (with updates) a progress line's time-left estimate needs: before, it says
"estimating"."""


@dataclass
class TrainConfig:
    """Everything that defines a training run; ``config.json`` holds it resolved, every field.

    The SAC hyperparameters (with the entropy schedule) and the features are nested configs,
    each setting declared once, in its own class; on the command line they are ``--sac.lr``,
    ``--sac.entropy.initial-gap``, ``--features.action`` (``allocator.cli``)."""

    env: str = "uav_fleet_v0"
    """The task: 'uav_fleet_v0' (the paper's: allocate until the first failure) or
    'uav_fleet_v1' (arch set: failures, repairs and preventive maintenance over the scenario's
    horizon; the policy also requests maintenance per UAV, allocator.maintained)."""
    scenario: str = "maintenance"
    """uav_fleet_v1's scenario (uav_fleet_env.core.maintenance.SCENARIOS): 'maintenance',
    'repair' or 'attrition' (each fleet's episode ends at its own mission, and starts again
    while the others fly on). Unused on uav_fleet_v0."""
    request_entropy: float = DEFAULT_REQUEST_ENTROPY
    """uav_fleet_v1: target entropy of the maintenance requests per UAV up (nats, in (0, log 2));
    the requests have their own temperature (hybrid SAC). Unused on uav_fleet_v0."""
    rule_margin: float = 2.0
    """uav_fleet_v1, residual actions: the advantage (scaled reward, 100 distance units per unit
    on prescriptive: about two visits' cost) the critic must give for the request head to
    overrule the request of the policy it corrects (allocator.set_sac.check_maintenance; over
    the rule, 0.5 let it drop needed visits, 7 failures per episode 500 updates after the critic
    burn-in, 2.0 0.3). Unused elsewhere."""
    n_uavs: int = 4
    """Number of UAVs N (the allocation has N entries); with arch set and n_uavs_list given,
    the largest of them (derived)."""
    arch: str = "mlp"
    """Networks: 'mlp', the paper's, on a flat vector of one fleet size; 'set', one
    permutation-equivariant policy for any fleet size (allocator.set_sac), trained on
    n_uavs_list at once."""
    n_uavs_list: tuple[int, ...] | None = None
    """Fleet sizes trained on at once (arch set): the num_envs fleet slots are split evenly
    over them. Default: n_uavs alone."""
    seed: int = 0
    """Root seed: networks, sampling, replay, warm-up and training episodes all derive from it."""
    total_steps: int = 10_000
    """Vector steps; each flies one mission in each of the num_envs fleets."""
    num_envs: int = 32
    """Fleets stepped at once (batched core); transitions per step. The batched simulator is
    cheap next to an update: 32 fleets give the critic 8x the transitions of 4 in about the same
    time, and with 4 every 8-UAV residual run's best.pt was below its prior at 10,000 steps
    (docs/allocator.md)."""
    max_distance: float = 200.0
    """Largest mission distance (distance units)."""
    max_cycles: int = 1000
    """Missions before an episode is truncated (bootstrapped, not a failure)."""
    warmup_steps: int = 1000
    """Steps of warm-up allocations (warmup_policy) before the first update."""
    warmup_policy: str = "policy"
    """Warm-up allocations: 'policy' (samples of the initial actor; with residual actions and
    the Dirichlet a symmetric Dirichlet around the prior at the initial target entropy),
    'random' (flat Dirichlet, the paper) or 'prognostic' (a Dirichlet with concentration
    warmup_concentration per UAV whose allocation is centred on the prognostic capacity shares
    with direct actions, on the prior with residual ones) or 'rule' (uav_fleet_v1: the
    scenario's best tuned rule, allocator.maintained.reference_policy, or with residual actions
    the policy they correct, features.v1_prior: its shares and requests, demonstrations, which
    bc_updates clones)."""
    warmup_concentration: float = 50.0
    """Concentration per UAV of the prognostic warm-up Dirichlet (higher: closer to the shares)."""
    bc_updates: int = 0
    """Actor updates that regress its deterministic action on the warm-up actions before SAC
    starts (behaviour cloning from the warm-up policy); 0 disables. An experiment on
    uav_fleet_v0: SAC drifts away from the cloned start within a few thousand updates
    (docs/allocator.md). With arch set, only from warmup_policy 'rule' (shares and requests)."""
    actor_delay: int = 3000
    """Updates of the critics alone after the warm-up before the actor and the temperature
    learn (a critic burn-in, as in residual policy learning, Silver et al. 2018); 0: none."""
    updates_per_step: int = 1
    """Gradient updates per update step (the paper: 1 per vector step)."""
    update_every: int = 1
    """Vector steps from one update step to the next (the paper: 1). With 4 and a 4x
    ``sac.batch_size`` each update sees the samples of four (docs/allocator.md#speed); the
    counts in updates (``actor_delay``, the entropy schedule's) are not rescaled."""
    reward_scale: float | None = None
    """Reward multiplier; default 2 / max_distance (a mean mission pays 1)."""
    eval_every: int = 2000
    """Steps between deterministic evaluations (paired against proportional)."""
    eval_episodes: int = 200
    """Episodes per evaluation (fixed seeds, the same at every evaluation)."""
    eval_seed: int = 1_000_003
    """Seed of the evaluation episodes (kept apart from training episodes)."""
    checkpoint_every: int = 5000
    """Steps between resumable checkpoints (last.pt)."""
    log_every: int = 500
    """Steps between rows of metrics.csv."""
    torch_threads: int = 1
    """Torch intra-op threads (1 is fastest for these small networks)."""
    sac: SACConfig = field(default_factory=SACConfig)
    """The SAC agent (allocator.sac.SACConfig) and its entropy schedule."""
    features: FeatureConfig = field(default_factory=FeatureConfig)
    """What the allocator observes and how its action becomes the allocation
    (allocator.features.FeatureConfig); its fleet is this run's."""

    def resolved(self) -> TrainConfig:
        """Every default that depends on other fields made explicit (``validate`` names invalid
        fields): the hidden widths, whether the actor starts symmetric, the features' fleet and
        the reward scale."""
        scale = self.reward_scale
        if scale is None and _finite_number(self.max_distance) and self.max_distance > 0:
            scale = 2.0 / self.max_distance  # 0 is refused by validate, never replaced
        sizes = self.n_uavs_list if self.n_uavs_list is not None else (self.n_uavs,)
        resolved = dataclasses.replace(
            self, reward_scale=scale, n_uavs_list=tuple(sizes),
            n_uavs=max(sizes) if self.arch == "set" and sizes else self.n_uavs,
        )  # fmt: skip
        return dataclasses.replace(
            resolved, sac=resolved.sac_config(), features=resolved.feature_config()
        )

    def validate(self) -> None:
        """Raise ``ValueError`` naming the first invalid setting; nothing is written before it."""
        for name, setting in settings(TrainConfig).items():
            value = _get(self, name)
            coerce(setting, value)  # the type: a bool is no integer, a string no number
            if isinstance(value, float) and not math.isfinite(value):
                raise ValueError(f"{name} must be a finite number, got {value!r}")
        for name in ("n_uavs", "total_steps", "num_envs", "updates_per_step", "update_every",
                     "eval_every",
                     "eval_episodes", "checkpoint_every", "log_every", "max_cycles",
                     "torch_threads"):  # fmt: skip
            if getattr(self, name) < 1:
                raise ValueError(f"{name} must be >= 1, got {getattr(self, name)}")
        for name in ("seed", "eval_seed"):  # SeedSequence takes non-negative integers only
            if getattr(self, name) < 0:
                raise ValueError(f"{name} must be >= 0, got {getattr(self, name)}")
        try:
            MissionParams(max_distance=self.max_distance)
        except ValueError as err:
            raise ValueError(f"max_distance: {err}") from None
        if self.reward_scale is not None and not self.reward_scale > 0:
            raise ValueError(f"reward_scale must be > 0, got {self.reward_scale}")
        if self.n_uavs < 2:
            raise ValueError("n_uavs must be >= 2: one UAV has nothing to allocate")
        if self.arch not in ARCHES:
            raise ValueError(f"arch {self.arch!r} is not one of {ARCHES}")
        if self.env not in ENVS:
            raise ValueError(f"env {self.env!r} is not one of {ENVS}")
        if self.env == "uav_fleet_v1":
            self._validate_v1()
        sizes = self.n_uavs_list
        if sizes is not None:
            if not sizes or min(sizes) < 2 or len(set(sizes)) != len(sizes):
                raise ValueError(
                    f"n_uavs_list must be distinct sizes >= 2 (one UAV has nothing to "
                    f"allocate), got {list(sizes)}"
                )
            if self.arch == "mlp" and tuple(sizes) != (self.n_uavs,):
                raise ValueError(
                    f"n_uavs_list={list(sizes)} needs arch 'set': an MLP flies one fleet size "
                    f"(n_uavs={self.n_uavs}); pass --arch set"
                )
            if self.num_envs < len(sizes):
                raise ValueError(f"num_envs={self.num_envs} is fewer than the fleet sizes")
        if self.arch == "set":
            self._validate_set()
        for name, run_value in (("n_uavs", self.n_uavs), ("max_distance", self.max_distance)):
            value = getattr(self.features, name)
            if value is not None and value != run_value:
                raise ValueError(f"features.{name}={value} is not the run's {run_value}")
        if self.warmup_steps < 0 or self.bc_updates < 0 or self.actor_delay < 0:
            raise ValueError("warmup_steps, bc_updates and actor_delay must be >= 0")
        if self.warmup_policy not in WARMUP_POLICIES:
            raise ValueError(
                f"warmup_policy {self.warmup_policy!r} is not one of {WARMUP_POLICIES}"
            )
        if self.features.v1_prior != FeatureConfig.v1_prior and (
            self.env != "uav_fleet_v1" or self.features.action != "residual"
        ):
            raise ValueError(
                f"features.v1_prior {self.features.v1_prior!r} is what residual actions on "
                "uav_fleet_v1 correct: it needs --env uav_fleet_v1 and --features.action residual"
            )
        if self.rule_margin < 0.0:
            raise ValueError(f"rule_margin must be >= 0, got {self.rule_margin!r}")
        if self.rule_margin != TrainConfig.rule_margin and (
            self.env != "uav_fleet_v1" or self.features.action != "residual"
        ):
            raise ValueError(
                "rule_margin is what residual actions on uav_fleet_v1 must beat to overrule "
                "their prior's request: it needs --env uav_fleet_v1 and --features.action residual"
            )
        if self.warmup_policy == "rule" and self.env != "uav_fleet_v1":
            raise ValueError("warmup_policy 'rule' flies a uav_fleet_v1 scenario's tuned rule")
        if self.warmup_policy == "prognostic" and self.features.kind != "prognostic":
            raise ValueError("warmup_policy 'prognostic' needs features.kind 'prognostic'")
        if not self.warmup_concentration > 0:
            raise ValueError(f"warmup_concentration must be > 0, got {self.warmup_concentration}")
        sac = self.sac_config()
        sac.validate()
        if self.warmup_steps * self.num_envs < sac.batch_size:
            raise ValueError(
                f"warm-up gives {self.warmup_steps * self.num_envs} transitions, fewer than "
                f"sac.batch_size={sac.batch_size}; raise warmup_steps"
            )
        if not actor_learned(self.total_steps, self.warmup_steps, self.updates_per_step,
                             self.update_every, self.actor_delay):  # fmt: skip
            first = self.warmup_steps + self.update_every * (
                self.actor_delay // self.updates_per_step + 1
            )
            raise ValueError(
                f"total_steps={self.total_steps} ends before the actor learns (warm-up and "
                f"critic burn-in last to step {first - 1}): no policy would be trained; raise "
                f"total_steps or lower warmup_steps / actor_delay"
            )
        features = self.feature_config()  # validates the feature kind
        if self.arch == "mlp":
            check_network_size(features.obs_dim, self.n_uavs, sac)
            check_buffer_memory(sac.buffer_size, features.obs_dim, self.n_uavs)
        else:
            v1 = self.env == "uav_fleet_v1"
            check_buffer_memory(sac.buffer_size, self.uav_dim() * self.n_uavs,
                                self.n_uavs * (1 + v1))  # fmt: skip

    def uav_dim(self) -> int:
        """Entries of a set row (uav_fleet_v1's rows have its maintenance columns too)."""
        residual = self.features.action == "residual"
        extra = scenario_columns(self.scenario, residual) if self.env == "uav_fleet_v1" else 0
        return self.feature_config().uav_dim + extra

    def _validate_v1(self) -> None:
        if self.arch != "set":
            raise ValueError(
                "env 'uav_fleet_v1' needs arch 'set': its UAVs go down and come back, and an "
                "MLP's flat vector has one slot per UAV, always there"
            )
        if self.scenario not in SCENARIOS:
            raise ValueError(f"scenario {self.scenario!r} is not one of {tuple(SCENARIOS)}")
        if self.features.action == "residual":
            if scenario_params(self.scenario).repair_time is None:
                raise ValueError(
                    f"residual actions on uav_fleet_v1 need fleets that end together; scenario "
                    f"{self.scenario!r} loses its UAVs (each fleet ends at its own mission)"
                )
            if self.features.prior != FeatureConfig.prior:
                raise ValueError(
                    "on uav_fleet_v1 residual actions correct the scenario's tuned rule "
                    f"({reference_policy(self.scenario)}) or its planner (features.v1_prior), "
                    f"not features.prior {self.features.prior!r}: leave it at its default"
                )
            residual_prior(self.features, self.scenario)  # a planner the scenario has
        if self.max_distance != MissionParams().max_distance:
            raise ValueError(
                f"env 'uav_fleet_v1' flies its scenario's missions (max_distance "
                f"{MissionParams().max_distance:g}); max_distance={self.max_distance:g} is "
                "not supported there"
            )
        if not 0.0 < self.request_entropy < math.log(2):
            raise ValueError(
                f"request_entropy must be in (0, log 2) nats per UAV, got {self.request_entropy}"
            )
        if self.warmup_policy == "rule":
            if scenario_params(self.scenario).repair_time is None:
                raise ValueError(
                    f"warmup_policy 'rule' needs fleets that end together; scenario "
                    f"{self.scenario!r} loses its UAVs (each fleet ends at its own mission)"
                )
            if self.checkpoint_every <= self.warmup_steps:
                raise ValueError(
                    f"warmup_policy 'rule' needs checkpoint_every > warmup_steps (neither the "
                    f"rule's wear filter nor the demonstrations to clone are in a checkpoint), "
                    f"got {self.checkpoint_every} <= {self.warmup_steps}"
                )

    def v1_params(self) -> MaintenanceParams:
        """The uav_fleet_v1 scenario's parameters (its mission distances are v0's)."""
        return scenario_params(self.scenario)

    def _validate_set(self) -> None:
        if self.features.kind != "prognostic":
            raise ValueError(
                f"arch 'set' reads each UAV's prognostic features: features.kind must be "
                f"'prognostic', not {self.features.kind!r}"
            )
        if self.sac.policy not in SET_POLICIES:
            raise ValueError(
                f"arch 'set' has the policies {SET_POLICIES}, not {self.sac.policy!r} (the "
                "logistic-normal pins one UAV's logit at 0, which breaks the permutation symmetry)"
            )
        if self.warmup_policy == "prognostic":
            raise ValueError("arch 'set' warms up with 'policy', 'random' or (v1) 'rule'")
        if self.bc_updates and self.warmup_policy != "rule":
            raise ValueError(
                "arch 'set' clones only a rule's demonstrations: bc_updates needs "
                "warmup_policy 'rule' (uav_fleet_v1)"
            )

    def sac_config(self) -> SACConfig:
        """The agent's config with the run's defaults made explicit."""
        symmetric = self.sac.symmetric_start
        hidden = self.sac.hidden_sizes
        if hidden is None:
            hidden = DEFAULT_SET_HIDDEN if self.arch == "set" else self.sac.hidden_for(self.n_uavs)
        return dataclasses.replace(
            self.sac,
            hidden_sizes=hidden,
            symmetric_start=self.features.action == "residual" if symmetric is None else symmetric,
        )

    def feature_config(self) -> FeatureConfig:
        """The features for this run's fleet."""
        return dataclasses.replace(
            self.features, n_uavs=self.n_uavs, max_distance=self.max_distance
        )

    def to_dict(self) -> dict[str, Any]:
        return to_dict(self)

    @classmethod
    def from_dict(cls, values: Any, where: str = "config") -> TrainConfig:
        """Inverse of ``to_dict``: every field must be there (a saved run never silently takes
        today's default), or ``ValueError`` names what is missing or unknown."""
        return from_dict(cls, values, where)


def _get(config: Any, dotted: str) -> Any:
    for part in dotted.split("."):
        config = getattr(config, part)
    return config


def _finite_number(value: Any) -> bool:
    if isinstance(value, bool) or not isinstance(value, int | float | np.number):
        return False
    return math.isfinite(value)


@dataclass
class Progress:
    """Counters that a resumed run continues from."""

    step: int = 0
    episodes: int = 0
    best_eval: float = -np.inf
    episode_seed_children: int = 0
    returns: np.ndarray = field(default_factory=lambda: np.zeros(0))
    lengths: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=np.int64))
    elapsed_s: float = 0.0
    """Training time so far (a resumed run's metrics.csv continues its clock)."""


class Trainer:
    """Owns the environment, the agent and the run directory; ``run()`` trains to the end."""

    def __init__(self, config: TrainConfig, run: RunDirectory):
        self.cfg = cfg = config
        self.run = run
        set_torch_threads(cfg.torch_threads)
        # Training episodes get their own seed stream, apart from the agent's and evaluation's.
        self.episode_root = np.random.SeedSequence(cfg.seed, spawn_key=(7,))
        features = cfg.feature_config()
        self.envs: AllocatorEnv | SetAllocatorEnv | MaintainedSetAllocatorEnv
        self.agent: SACAgent | SetSACAgent
        self.v1 = cfg.env == "uav_fleet_v1"
        if self.v1:
            assert cfg.n_uavs_list is not None, "call TrainConfig.resolved() first"
            self.envs = MaintainedSetAllocatorEnv(
                features, cfg.n_uavs_list, cfg.num_envs, cfg.v1_params(), self._next_seeds,
                residual_prior(features, cfg.scenario),
            )  # fmt: skip
            self.agent = SetSACAgent(
                cfg.uav_dim(), cfg.n_uavs, cfg.sac_config(), cfg.seed,
                maintenance=request_settings(cfg),
            )  # fmt: skip
        elif cfg.arch == "set":
            assert cfg.n_uavs_list is not None, "call TrainConfig.resolved() first"
            self.envs = SetAllocatorEnv(
                features, cfg.n_uavs_list, cfg.num_envs, cfg.max_cycles, self._next_seeds
            )
            self.agent = SetSACAgent(features.uav_dim, cfg.n_uavs, cfg.sac_config(), cfg.seed)
        else:
            self.envs = AllocatorEnv(features, cfg.num_envs, cfg.max_cycles, self._next_seeds)
            self.agent = SACAgent(features.obs_dim, cfg.n_uavs, cfg.sac_config(), cfg.seed)
        assert cfg.reward_scale is not None, "call TrainConfig.resolved() first"
        self.agent.scaling = Scaling(reward_scale=cfg.reward_scale)
        self.progress = Progress()
        self.ep_return = np.zeros(cfg.num_envs)
        # warmup_policy 'rule': the policy that flies (what residual actions correct, if they do)
        self._warmup_rule = (
            residual_prior(cfg.feature_config(), cfg.scenario) or reference_policy(cfg.scenario)
            if cfg.env == "uav_fleet_v1"
            else None
        )
        # the warm-up's run-to-failure slots, spread over the sizes (slot order is size order)
        failing = math.ceil(RULE_WARMUP_FAILURES * cfg.num_envs)
        self._run_to_failure = np.zeros(cfg.num_envs, bool)
        self._run_to_failure[np.linspace(0, cfg.num_envs - 1, failing).round().astype(int)] = True
        # the warm-up's demonstrations, apart from the run-to-failure slots', to clone
        self.demos: ReplayBuffer | None = None
        if cfg.warmup_policy == "rule" and cfg.bc_updates and isinstance(self.agent, SetSACAgent):
            shape = (cfg.n_uavs, cfg.uav_dim())
            rng = np.random.default_rng(np.random.SeedSequence(cfg.seed, spawn_key=(8,)))
            self.demos = ReplayBuffer(cfg.warmup_steps * cfg.num_envs, shape,
                                      2 * cfg.n_uavs, rng)  # fmt: skip

    # -- episodes ----------------------------------------------------------------------------
    def _next_seeds(self, n: int) -> list[np.random.SeedSequence]:
        self.progress.episode_seed_children += n
        return self.episode_root.spawn(n)

    def start(self) -> None:
        self.envs.reset()

    # -- checkpoints ---------------------------------------------------------------------------
    def state_dict(self) -> dict[str, Any]:
        """Everything an exact resume needs (``last.pt``)."""
        prog = self.progress
        return {
            "format": TRAIN_FORMAT,
            "config": self.cfg.to_dict(),
            "agent": self.agent.state_dict(include_buffer=True),
            "envs": to_torch(self.envs.state_dict()),
            "ep_return": to_torch(self.ep_return.copy()),
            "progress": {
                "step": prog.step,
                "episodes": prog.episodes,
                "best_eval": float(prog.best_eval),
                "episode_seed_children": prog.episode_seed_children,
                "returns": to_torch(prog.returns.copy()),
                "lengths": to_torch(prog.lengths.copy()),
                "elapsed_s": float(prog.elapsed_s),
            },
        }

    def load_state_dict(self, state: dict[str, Any]) -> None:
        """Continue exactly where :meth:`state_dict` was taken; refuses another config's state."""
        saved, mine = flatten(state["config"]), flatten(self.cfg.to_dict())
        keys = sorted(set(saved) | set(mine))
        differ = [k for k in keys if k != "total_steps" and saved.get(k) != mine.get(k)]
        if differ:
            raise ValueError(f"last.pt was written with a different config: {differ}")
        self.agent.load_state_dict(state["agent"])
        self.envs.load_state_dict(to_numpy(state["envs"]))
        self.ep_return = state["ep_return"].numpy().copy()
        p = state["progress"]
        prog = self.progress
        prog.step, prog.episodes = int(p["step"]), int(p["episodes"])
        prog.best_eval = float(p["best_eval"])
        prog.episode_seed_children = int(p["episode_seed_children"])
        prog.returns, prog.lengths = p["returns"].numpy().copy(), p["lengths"].numpy().copy()
        prog.elapsed_s = float(p["elapsed_s"])
        self.episode_root = np.random.SeedSequence(
            self.cfg.seed, spawn_key=(7,), n_children_spawned=prog.episode_seed_children
        )

    def save_checkpoint(self) -> None:
        atomic_save(self.state_dict(), self.run.path / "last.pt")

    def load_checkpoint(self) -> None:
        """Resume from the run directory's ``last.pt``; drop log rows written after it and a
        last row cut short (said), refuse a log damaged before its last row."""
        self.load_state_dict(read_checkpoint(self.run.path / "last.pt", TRAIN_FORMAT))
        for note in self.run.truncate_csvs(self.progress.step):
            print(note, flush=True)

    # -- the loop ----------------------------------------------------------------------------
    def run_loop(self) -> None:
        cfg, agent, envs, prog = self.cfg, self.agent, self.envs, self.progress
        from tqdm.auto import tqdm

        # A bar where stderr is a terminal (tqdm's own rule); plain lines where stdout is not.
        bar = tqdm(total=cfg.total_steps, initial=prog.step, desc="train", unit="step",
                   disable=None, dynamic_ncols=True)  # fmt: skip
        lines = (ProgressLines(cfg.total_steps, prog.step, cfg.warmup_steps)
                 if not stdout_is_terminal() else None)  # fmt: skip
        scale = agent.scaling
        obs = scale.obs(envs.observe())
        metrics: dict[str, float] = {}
        latest: dict[str, Any] | None = None  # the latest update's metrics (tensors)
        batch_size = cfg.sac.batch_size
        start_time = time.perf_counter() - prog.elapsed_s
        while prog.step < cfg.total_steps:
            warm = prog.step < cfg.warmup_steps
            act = self._warmup_actions if warm else agent.act
            if isinstance(envs, MaintainedSetAllocatorEnv):
                # fleets with every UAV down decide nothing; their transitions span the wait
                if warm and cfg.warmup_policy == "rule":  # the rule decides for every fleet
                    assert self._warmup_rule is not None  # uav_fleet_v1's (validate)
                    action = envs.rule_actions(self._warmup_rule, self._run_to_failure)
                else:
                    action = act_on_up(act, obs, 2 * cfg.n_uavs)
                t = envs.step(action)
                o, a, r, nxt, term, trunc, k = envs.ready
                if len(r):
                    o, nxt, r = scale.obs(o), scale.obs(nxt), scale.reward(r)
                    agent.buffer.add(o, a, r, nxt, term, trunc, k)
                    if self.demos is not None and warm:  # the rule's own decisions
                        keep = ~self._run_to_failure[envs.ready_slots]
                        self.demos.add(o[keep], a[keep], r[keep], nxt[keep], term[keep],
                                       trunc[keep], k[keep])  # fmt: skip
            else:
                action = act(obs)
                t = envs.step(action)
                agent.buffer.add(obs, action, scale.reward(t.reward), scale.obs(t.final_obs),
                                 t.terminated, t.truncated)  # fmt: skip
            obs = scale.obs(t.obs)
            self.ep_return += t.reward
            prog.step += 1  # this step's count: the label of everything it logs
            if t.ended.size:
                self._log_episodes(t.ended, t.missions)
            if prog.step == cfg.warmup_steps + 1:
                self._behaviour_cloning()
            since = prog.step - cfg.warmup_steps
            if since > 0 and since % cfg.update_every == 0 and len(agent.buffer) >= batch_size:
                for _ in range(cfg.updates_per_step):
                    latest = agent.update(update_actor=agent.n_updates >= cfg.actor_delay)
            if prog.step % cfg.log_every == 0 and latest is not None:
                metrics = metrics_to_floats(latest)
            prog.elapsed_s = time.perf_counter() - start_time
            if prog.step % cfg.log_every == 0:
                self._log(metrics, prog.elapsed_s)
                bar.set_postfix(self._postfix(metrics), refresh=False)
            if lines is not None:
                lines.passed(prog.step)
                if lines.due(prog.step):
                    print(lines.line(prog, metrics_to_floats(latest) if latest else {}), flush=True)
            if prog.step % cfg.eval_every == 0 or prog.step == cfg.total_steps:
                self._evaluate()
            if prog.step % cfg.checkpoint_every == 0 or prog.step == cfg.total_steps:
                self.save_checkpoint()
            bar.update(1)
        bar.close()

    def _warmup_actions(self, obs: np.ndarray) -> np.ndarray:
        cfg, agent = self.cfg, self.agent
        if cfg.warmup_policy == "random":
            if isinstance(agent, SetSACAgent):
                return agent.random_actions(obs)
            return agent.random_actions(cfg.num_envs)
        if cfg.warmup_policy == "policy":
            return agent.act(obs)
        shares = obs[:, cfg.feature_config().shares_slice].astype(np.float64)
        if cfg.features.action == "residual":  # the uniform action already flies the shares
            shares = np.full_like(shares, 1.0 / cfg.n_uavs)
        alpha = cfg.warmup_concentration * cfg.n_uavs * shares + 1e-3
        g = agent.warmup_rng.gamma(alpha)
        return (g / g.sum(axis=1, keepdims=True)).astype(np.float32)

    def _behaviour_cloning(self) -> None:
        """Regress the actor's deterministic action on the warm-up actions (their mean is the
        warm-up policy), so SAC starts from it instead of from an arbitrary allocation."""
        agent = self.agent
        if not self.cfg.bc_updates:
            return
        if isinstance(agent, SetSACAgent):  # a v1 rule's shares and requests
            for _ in range(self.cfg.bc_updates):
                agent.clone_step(self.demos)
            self.demos = None  # cloned: its memory goes
            return
        for _ in range(self.cfg.bc_updates):
            batch = agent.buffer.sample(self.cfg.sac.batch_size)
            pred = agent.actor(batch.obs.to(agent.device)).deterministic
            loss = (pred - batch.action.to(agent.device)).square().sum(-1).mean()
            agent.actor_opt.zero_grad(set_to_none=True)
            loss.backward()
            agent.actor_opt.step()

    def _log_episodes(self, slots: np.ndarray, missions: np.ndarray) -> None:
        prog = self.progress
        rows = []
        for i, m in zip(slots, missions.tolist(), strict=True):
            prog.episodes += 1
            prog.returns = np.append(prog.returns, self.ep_return[i])
            prog.lengths = np.append(prog.lengths, m)
            rows.append([prog.step, prog.episodes, self.ep_return[i], m])
            self.ep_return[i] = 0.0
        self.run.append_csv("episodes.csv", ["step", "episode", "return", "missions"], rows)

    def _postfix(self, metrics: dict[str, float]) -> dict[str, str]:
        recent = self.progress.lengths[-10:]
        out = {"missions": f"{recent.mean():.1f}" if recent.size else "-"}
        for k in ("entropy", "alpha", "target_entropy"):
            if k in metrics:
                out[k] = f"{metrics[k]:.3g}"
        return out

    def _log(self, metrics: dict[str, float], elapsed: float) -> None:
        prog = self.progress
        recent = prog.lengths[-10:]
        keys = ["critic_loss", "actor_loss", "alpha", "entropy", "target_entropy", "q_mean"]
        if self.v1:
            keys += ["alpha_requests", "request_entropy", "request_rate"]
        row = {
            "step": prog.step,
            "episodes": prog.episodes,
            "missions_recent10": float(recent.mean()) if recent.size else float("nan"),
            "elapsed_s": round(elapsed, 2),
            **{k: metrics.get(k, float("nan")) for k in keys},
        }
        self.run.append_csv("metrics.csv", list(row), [list(row.values())])
        self.run.tensorboard(row, prog.step)

    def _evaluate(self) -> None:
        if self.v1:
            return self._evaluate_v1()
        cfg, prog = self.cfg, self.progress
        result = paired_evaluation(
            self.agent, cfg.feature_config(), episodes=cfg.eval_episodes, seed=cfg.eval_seed,
            n_uavs_list=cfg.n_uavs_list,
        )  # fmt: skip
        learned = self._keep(result)
        if "diff_ci95_lo" in result:
            versus = (f"(diff {result['diff_mean']:+.2f}, 95% CI [{result['diff_ci95_lo']:+.2f}, "
                      f"{result['diff_ci95_hi']:+.2f}])")  # fmt: skip
        else:  # several fleet sizes: each one's difference
            versus = (
                "("
                + ", ".join(f"n{n} {result[f'n{n}_diff_mean']:+.2f}" for n in cfg.n_uavs_list or ())
                + ")"
            )
        tqdm_write(
            f"step {prog.step}: allocator {result['allocator_missions_mean']:.2f} missions vs "
            f"proportional {result['proportional_missions_mean']:.2f} {versus}"
            + ("" if learned else " [critic burn-in]")
        )

    def _keep(self, result: dict[str, float]) -> bool:
        """Log an evaluation to eval.csv and keep its policy as best.pt if it is the best the
        actor has learned (by the run's score, RunDirectory.score); whether the actor had
        learned. During the critic burn-in the actor is still its initial self (with residual
        actions: exactly the prior baseline)."""
        cfg, prog = self.cfg, self.progress
        row = {"step": prog.step, **result}
        self.run.append_csv("eval.csv", list(row), [list(row.values())])
        learned = actor_learned(prog.step, cfg.warmup_steps, cfg.updates_per_step,
                                cfg.update_every, cfg.actor_delay)  # fmt: skip
        score = result[self.run.score[0]]
        if learned and score > prog.best_eval:
            prog.best_eval = score
            save_policy(self.run.path / "best.pt", self.agent, cfg.feature_config(), cfg.to_dict(),
                        prog.step)  # fmt: skip
        return learned

    def _evaluate_v1(self) -> None:
        cfg, prog = self.cfg, self.progress
        assert isinstance(self.agent, SetSACAgent) and cfg.n_uavs_list is not None
        result = paired_v1_evaluation(
            self.agent, cfg.feature_config(), cfg.v1_params(), cfg.n_uavs_list,
            cfg.eval_episodes, cfg.eval_seed, reference_policy(cfg.scenario),
            residual_prior(cfg.feature_config(), cfg.scenario),
        )  # fmt: skip
        learned = self._keep(result)
        versus = ", ".join(
            f"n{n} {result[f'n{n}_diff_mean']:+.0f} ({result[f'n{n}_maintenance_mean']:.1f} "
            f"visits, {result[f'n{n}_failures_mean']:.1f} failures)"
            for n in cfg.n_uavs_list
        )
        tqdm_write(
            f"step {prog.step}: allocator return {result['allocator_return_mean']:.0f} vs "
            f"{reference_policy(cfg.scenario)} ({versus})"
            + ("" if learned else " [critic burn-in]")
        )


def request_settings(cfg: TrainConfig) -> dict[str, Any]:
    """The v1 agent's maintenance head settings (``SetSACAgent(maintenance=...)``)."""
    settings: dict[str, Any] = {"target_entropy": cfg.request_entropy}
    if cfg.features.action == "residual":
        forecast = cfg.v1_params().demand is not None
        settings.update(rule_column=rule_request_column(forecast), rule_margin=cfg.rule_margin)
    return settings


def stdout_is_terminal() -> bool:
    """Whether stdout is a terminal (the tqdm bar is enough there)."""
    try:
        return sys.stdout.isatty()
    except (AttributeError, ValueError):  # replaced by an object without isatty, or closed
        return False


class ProgressLines:
    """Plain progress lines, one every ``1 / PROGRESS_LINES`` of the run (and at its end), for
    logs where tqdm draws nothing: step, elapsed time, an estimate of the time left, the missions
    of the last 10 training episodes and the latest update's entropy and temperature."""

    def __init__(self, total_steps: int, start_step: int, warmup_steps: int):
        self.total = total_steps
        self.every = max(1, math.ceil(total_steps / PROGRESS_LINES))
        # The rate is measured from the end of the first step with updates (it also runs the
        # one-off behaviour cloning); a resumed run past it measures from its own start.
        self.learning_from = warmup_steps + 1
        self.since: tuple[int, float] | None = (
            (start_step, time.perf_counter()) if start_step >= self.learning_from else None
        )

    def passed(self, step: int) -> None:
        """Called after every step: notes when the learning phase's rate can be measured."""
        if step == self.learning_from:
            self.since = (step, time.perf_counter())

    def due(self, step: int) -> bool:
        return step % self.every == 0 or step == self.total

    def line(self, prog: Progress, metrics: dict[str, float]) -> str:
        left = time_left(prog.step, self.total, self.since, time.perf_counter())
        recent = prog.lengths[-10:]
        parts = [
            f"step {prog.step}/{self.total} ({100 * prog.step / self.total:.0f}%)",
            f"{prog.elapsed_s:.0f} s elapsed, "
            + ("estimating the time left" if left is None else f"~{left:.0f} s left"),
            f"{prog.episodes} episodes, missions (last 10) "
            + (f"{recent.mean():.1f}" if recent.size else "-"),
        ]
        if metrics:
            parts.append(
                f"entropy {metrics['entropy']:.3g} (target {metrics['target_entropy']:.3g}), "
                f"alpha {metrics['alpha']:.3g}"
            )
        else:
            parts.append("warm-up")
        return "train: " + "; ".join(parts)


def time_left(step: int, total: int, since: tuple[int, float] | None, now: float) -> float | None:
    """Seconds left of a run at ``step`` of ``total`` steps, at the rate of the steps run since
    ``since`` (a step and the clock time, ``now`` on the same clock, at the end of that step;
    None: not reached yet). ``since`` is in the learning phase: warm-up steps, without updates,
    run many times faster, and extrapolating them under-estimates the rest. None (no estimate)
    until ESTIMATE_AFTER steps of that phase have run; 0 at the end."""
    if step >= total:
        return 0.0
    if since is None or step - since[0] < ESTIMATE_AFTER:
        return None
    return (now - since[1]) / (step - since[0]) * (total - step)


def tqdm_write(text: str) -> None:
    from tqdm.auto import tqdm

    tqdm.write(text)


def train(config: TrainConfig, out: str | os.PathLike, argv: list[str] | None = None) -> Path:
    """Train from scratch into a new run directory ``out``; returns it."""
    config.validate()  # before resolving: the defaults derive from the fields it checks
    config = config.resolved()
    config.validate()
    given = sys.argv[1:] if argv is None else argv  # the options of the command that ran
    command = shlex.join(["python", "allocator/train.py", *given])
    run = RunDirectory.create(out, config.to_dict(), command=command)
    with run.lock():
        trainer = Trainer(config, run)
        trainer.start()
        trainer.run_loop()
        plot_run(run)
    print(run.selection_report())
    return run.path


def resume(path: str | os.PathLike, total_steps: int | None = None) -> Path:
    """Continue the run in ``path`` exactly from its last checkpoint (optionally for longer)."""
    run = RunDirectory.open(path)
    config = TrainConfig.from_dict(run.config, f"{run.path / 'config.json'}: config")
    if total_steps is not None:
        config = dataclasses.replace(config, total_steps=total_steps)
    # A run that would not take a single step must say so rather than report success.
    step = checkpoint_step(run.path / "last.pt")
    if config.total_steps <= step:
        if total_steps is None:
            raise ValueError(
                f"run {run.path} is finished: its checkpoint is at step {step} of "
                f"total_steps={config.total_steps}; pass --total-steps above {step} to train it "
                "longer"
            )
        raise ValueError(
            f"--total-steps {total_steps} would train nothing: the checkpoint of {run.path} is "
            f"at step {step}; give --total-steps above {step}"
        )
    config.validate()
    with run.lock():
        trainer = Trainer(config, run)
        trainer.load_checkpoint()
        trainer.run_loop()
        plot_run(run)
    print(run.selection_report())
    return run.path


def default_run_name(cfg: TrainConfig) -> str:
    stamp = time.strftime("%Y%m%d-%H%M%S")
    sizes = "n" + "-".join(map(str, cfg.n_uavs_list or (cfg.n_uavs,)))
    arch = "-set" if cfg.arch == "set" else ""
    return f"runs/{cfg.env}-{sizes}{arch}-{cfg.sac.policy}-s{cfg.seed}-{stamp}"


def main(argv: list[str] | None = None) -> None:
    # Each option's help states its default once (add_config_arguments); ArgumentDefaults-
    # HelpFormatter would add a second, "(default: None)" to --out and --resume.
    parser = argparse.ArgumentParser(
        prog=console_prog("python allocator/train.py"),
        description="Train the centralized SAC allocator on the UAV fleet (also: "
        "uav-fleet-train, python -m allocator.train). Settings of the nested configs are "
        "dotted: --sac.lr, --sac.entropy.initial-gap, --features.action. A run directory's "
        "last.pt holds the filled replay buffer: ~150 MB for 4 UAVs at the defaults (see "
        "--sac.buffer-size).",
        allow_abbrev=False,  # --sac.l must not silently mean --sac.lr
    )
    parser.add_argument(
        "--out", help="new run directory (default: runs/<env>-n<N>-<policy>-s<seed>-<time>)"
    )
    parser.add_argument(
        "--resume", metavar="DIR", help="continue the run in DIR exactly (--total-steps: longer)"
    )
    add_config_arguments(parser, TrainConfig)
    args = parse_config_args(parser, TrainConfig, argv)
    given = given_settings(TrainConfig, args)
    extra = sorted(k for k in given if k != "total_steps")
    if "n_uavs" in given and "n_uavs_list" in given:
        parser.error("give --n-uavs (one fleet) or --n-uavs-list (arch set: several), not both")
    if args.resume and (extra or args.out):
        parser.error(f"--resume takes only --total-steps; the run's config is fixed ({extra})")
    try:
        if args.resume:
            path = resume(args.resume, given.get("total_steps"))
        else:
            config = from_flat(TrainConfig, given)
            argv = sys.argv[1:] if argv is None else argv
            path = train(config, args.out or default_run_name(config), argv)
    except (ValueError, OSError, RuntimeError) as err:  # OSError: e.g. a full disk, named
        parser.error(str(err))
    print(f"run directory: {path}")


if __name__ == "__main__":
    main()
