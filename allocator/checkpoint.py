"""Policies from checkpoints: save a deployable policy, load one as an agent with its features
(the file formats and their verified I/O: ``allocator.checkpoint_file``; the run directory around
them: ``allocator.run_directory``).

Two kinds of checkpoint, both plain ``torch.save`` files that load with
``torch.load(path, weights_only=True)`` (tensors, dicts, lists, numbers and strings only):

- ``last.pt``: the whole training state (agent with optimisers and replay buffer, the fleets
  mid-episode with their random streams, the feature memory, counters) for an exact resume;
- ``best.pt`` and ``allocator/pretrained/*.pt``: a deployable policy (actor, critics, scaling,
  feature and training config), no replay buffer.

Every read goes through :func:`verify_checkpoint` (the CRC of every member of the zip archive,
which ``torch.load`` does not check), every write through ``baselines.results_io.write_file``.
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any

import numpy as np
import torch

import uav_fleet_env
from allocator.checkpoint_file import POLICY_FORMAT, TRAIN_FORMAT, atomic_save, read_checkpoint
from allocator.features import FeatureConfig, scenario_columns
from allocator.sac import CHECKPOINT_FORMAT as SAC_FORMAT
from allocator.sac import SACAgent, SACConfig
from allocator.scaling import Scaling
from allocator.set_sac import CHECKPOINT_FORMAT as SET_FORMAT
from allocator.set_sac import SetSACAgent
from allocator.shipped import ShippedActor

SIZE_KEYS = {SAC_FORMAT: ("obs_dim", "act_dim"), SET_FORMAT: ("uav_dim", "n_max", "maintenance")}
"""The sizes each kind of agent state records (an MLP's input and output, a set agent's
features per UAV, largest trained fleet and maintenance head)."""
SLIM_KEYS = ("format", "config", "actor", "scaling", "n_updates")
"""What a slim (act-only) policy checkpoint keeps of the agent, besides its sizes."""


def slim_agent_keys(agent_format: str) -> tuple[str, ...]:
    """The keys a slim checkpoint keeps of an agent state of ``agent_format`` (``ValueError``
    for a format this version does not read, e.g. one written before a format change)."""
    if agent_format not in SIZE_KEYS:
        raise ValueError(
            f"an agent of format {agent_format!r} is not one this version reads "
            f"({sorted(SIZE_KEYS)}): retrain it, or export it with the version that wrote it"
        )
    return (*SLIM_KEYS, *SIZE_KEYS[agent_format])


def to_torch(tree: Any) -> Any:
    """numpy arrays -> tensors, recursively (``weights_only`` refuses numpy arrays)."""
    if isinstance(tree, np.ndarray):
        return torch.from_numpy(np.ascontiguousarray(tree))
    if isinstance(tree, dict):
        return {k: to_torch(v) for k, v in tree.items()}
    if isinstance(tree, list | tuple):
        return type(tree)(to_torch(v) for v in tree)
    return tree


def to_numpy(tree: Any) -> Any:
    if isinstance(tree, torch.Tensor):
        return tree.numpy()
    if isinstance(tree, dict):
        return {k: to_numpy(v) for k, v in tree.items()}
    if isinstance(tree, list | tuple):
        return type(tree)(to_numpy(v) for v in tree)
    return tree


def save_policy(
    path: Path,
    agent: SACAgent | SetSACAgent,
    features: FeatureConfig,
    train_config: dict,
    step: int,
) -> None:
    # train_config is TrainConfig.to_dict() of a resolved config (every field explicit).
    """A deployable checkpoint: the agent without its replay buffer, plus its setup.

    ``python -m allocator.export`` slims it further to what acting needs (the small files of
    ``allocator/pretrained/``).
    """
    state = {
        "format": POLICY_FORMAT,
        "agent": agent.state_dict(include_buffer=False),
        "features": features.to_dict(),
        "train_config": train_config,
        "step": step,
        "version": uav_fleet_env.__version__,
    }
    atomic_save(state, Path(path))


def _require(state: Any, keys: tuple[str, ...], path: Path, where: str = "") -> None:
    if not isinstance(state, dict):
        what = repr(where) if where else "it"
        raise ValueError(f"checkpoint {path} is malformed: {what} is not a dict")
    missing = [k for k in keys if k not in state]
    if missing:
        raise ValueError(
            f"checkpoint {path} is malformed: missing {', '.join(map(repr, missing))}"
            + (f" in {where!r}" if where else "")
        )


def _saved_agent(path: Path) -> tuple[dict, str, bool, FeatureConfig, dict]:
    """(the saved agent, its format, whether slim, the features, the training config) of a
    policy checkpoint or a ``last.pt``, every entry the agents read checked."""
    state = read_checkpoint(path, (POLICY_FORMAT, TRAIN_FORMAT))
    if state["format"] == POLICY_FORMAT:
        _require(state, ("agent", "features", "train_config"), path)
        features, train_cfg = state["features"], state["train_config"]
    else:  # a run's last.pt is a policy too
        _require(state, ("agent", "config"), path)
        train_cfg = state["config"]
        _require(train_cfg, ("features",), path, "config")
        features = train_cfg["features"]
    saved = state["agent"]
    _require(saved, ("format",), path, "agent")
    kind = saved["format"]
    if kind not in SIZE_KEYS:
        # the same kind of agent, another version: what a format change leaves behind
        earlier = str(kind).rsplit("/", 1)[0] in {f.rsplit("/", 1)[0] for f in SIZE_KEYS}
        raise ValueError(
            f"checkpoint {path} was written by an earlier version of uav-fleet-rl (agent format "
            f"{kind!r}; this version reads {sorted(SIZE_KEYS)}): train it again"
            if earlier
            else f"checkpoint {path} is malformed: its agent is of format {kind!r}, not one of "
            f"{sorted(SIZE_KEYS)}"
        )
    slim = bool(state.get("slim"))
    _require(saved, slim_agent_keys(kind)[1:], path, "agent")
    try:
        feature_config = FeatureConfig.from_dict(features)
    except (KeyError, TypeError, ValueError) as err:
        raise ValueError(f"checkpoint {path} is malformed: {err}") from err
    return saved, kind, slim, feature_config, train_cfg


def _check_sizes(saved: dict, kind: str, features: FeatureConfig, train_cfg: dict) -> None:
    if kind == SET_FORMAT:
        # a maintenance head reads its uav_fleet_v1 scenario's columns besides the features'
        expect = features.uav_dim
        if saved["maintenance"] is not None:
            expect += scenario_columns(
                train_cfg.get("scenario", "maintenance"), features.action == "residual"
            )
        if saved["uav_dim"] != expect:
            raise ValueError(
                f"its agent has {saved['uav_dim']} features per UAV, its features give {expect}"
            )
        if saved["n_max"] != features.n_uavs:  # the largest fleet it trained on, both ways
            raise ValueError(
                f"its agent holds fleets of up to n_max={saved['n_max']!r} UAVs, its features "
                f"are for {features.n_uavs}"
            )
    elif (saved["obs_dim"], saved["act_dim"]) != (features.obs_dim, features.n_uavs):
        raise ValueError(
            f"its agent is for obs_dim={saved['obs_dim']}, act_dim={saved['act_dim']}, its "
            f"features give {features.obs_dim}, {features.n_uavs}"
        )


def load_actor(path: str | os.PathLike) -> tuple[ShippedActor, FeatureConfig, dict]:
    """(actor, feature config, training config) of a policy checkpoint (or a ``last.pt``): the
    policy as it is shipped (:class:`~allocator.shipped.ShippedActor`), without the critics,
    optimisers or replay buffer a training agent holds. Errors as :func:`load_policy`'s."""
    path = Path(path)
    saved, kind, _, features, train_cfg = _saved_agent(path)
    try:
        _check_sizes(saved, kind, features, train_cfg)
        actor = ShippedActor(kind, saved)
    except KeyError as err:
        raise ValueError(f"checkpoint {path} is malformed: missing {err.args[0]!r}") from err
    except (TypeError, ValueError, RuntimeError, AttributeError, OverflowError) as err:
        raise ValueError(f"checkpoint {path} is malformed: {err}") from err
    return actor, features, train_cfg


def load_policy(
    path: str | os.PathLike,
) -> tuple[SACAgent | SetSACAgent, FeatureConfig, dict]:
    """(agent, feature config, training config) from a policy checkpoint (or a ``last.pt``).

    The whole training agent (for its critics; to act, :func:`load_actor` is lighter): a
    :class:`SACAgent` (arch mlp) or a :class:`SetSACAgent` (arch set; the feature config is then
    for its largest trained fleet, ``for_fleet`` gives any other). Raises ``FileNotFoundError``,
    or ``ValueError`` naming the file for anything else: not a checkpoint, a damaged one
    (:func:`verify_checkpoint`), a checkpoint of another kind, missing or inconsistent entries,
    networks beyond ``allocator.sac.MAX_PARAMETERS`` (refused before anything is allocated) or
    a replay buffer no memory holds.
    """
    path = Path(path)
    saved, kind, slim, feature_config, train_cfg = _saved_agent(path)
    if not slim:
        _require(saved, _FULL_AGENT_KEYS, path, "agent")
    try:
        _check_sizes(saved, kind, feature_config, train_cfg)
        config = SACConfig.from_dict(saved["config"])
        agent: SACAgent | SetSACAgent
        if kind == SET_FORMAT:
            agent = SetSACAgent(
                saved["uav_dim"], saved["n_max"], config, maintenance=saved["maintenance"]
            )
        else:  # SACAgent refuses networks beyond MAX_PARAMETERS before building any
            agent = SACAgent(saved["obs_dim"], saved["act_dim"], config)
        if slim:
            agent.actor.load_state_dict(saved["actor"])
            agent.scaling = Scaling.from_state_dict(saved["scaling"])
            agent.n_updates = saved["n_updates"]
        else:
            agent.load_state_dict(saved)
    except KeyError as err:
        raise ValueError(f"checkpoint {path} is malformed: missing {err.args[0]!r}") from err
    except (TypeError, ValueError, RuntimeError, AttributeError, OverflowError) as err:
        raise ValueError(f"checkpoint {path} is malformed: {err}") from err
    except MemoryError as err:  # sizes no machine holds (the replay buffer's, e.g.)
        sizes = ", ".join(f"{k}={saved[k]!r}" for k in SIZE_KEYS[kind])
        raise ValueError(
            f"checkpoint {path} is malformed: its agent ({sizes}, buffer_size="
            f"{saved['config'].get('buffer_size')!r}) does not fit in memory ({err})"
        ) from None
    return agent, feature_config, train_cfg


_FULL_AGENT_KEYS = (
    "critic",
    "critic_target",
    "log_alpha",
    "actor_opt",
    "critic_opt",
    "alpha_opt",
    "entropy_schedule",
    "torch_generator",
    "warmup_rng",
    "buffer",
    "buffer_rng",
)
"""What a full agent state (``SACAgent.state_dict``, ``SetSACAgent.state_dict``) holds besides
the slim keys."""
