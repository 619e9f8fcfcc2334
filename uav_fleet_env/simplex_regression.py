"""Simplex regression: recover a sorted simplex point from all but one of its entries.

The case study of the paper's section 4.2.1, as the paper describes it (its public code implements
a fixed-target bandit instead: docs/simplex_regression.md). Registered as
``uav_fleet/SimplexRegression-v0``.

==================== ======================================================================
Action space         ``SimplexBox(K)``: a ``Box(0, 1, (K,), float32)`` whose ``sample`` and
                     ``contains`` are those of the probability simplex
Observation space    ``Box(0, 1, (K - 1,), float64)``
Episode              ``episode_length`` independent questions (default 1: a contextual bandit)
Import               ``gymnasium.make("uav_fleet/SimplexRegression-v0", k=4)``
==================== ======================================================================

Each question draws a fresh point ``x`` uniformly on the K-simplex (flat Dirichlet), removes one
entry chosen uniformly at random and observes the remaining K - 1 entries in their original order.
The answer is ``x`` sorted ascending; the reward is minus the mean absolute error,
``-mean_i |a_i - sort(x)_i|``, in [-2/K, 0], and exactly 0 for the exact answer. (The task is
solvable exactly: the missing entry is ``1 - sum(obs)``.)

Observation index table:

=========== ============================================ ====== ======
index       meaning                                      unit   range
=========== ============================================ ====== ======
[0, K - 1)  the entries of x except the removed one,     share  [0, 1]
            in their original order
=========== ============================================ ====== ======

``info`` (at reset and after every step) carries ``simplex``, the hidden point x of the returned
observation (float64, shape ``(K,)``), and ``missing_index``, the removed position. After a step it
also has ``mae`` and ``answer`` (the sorted point the action was scored against).

Termination: ``terminated=True`` after the ``episode_length``-th answer (the task is over; nothing
is truncated). Rewards do not depend on later questions, so any discount works; trainers use 0.

Invalid actions raise ``ValueError``: wrong shape, NaN/inf, an entry below ``-atol``, or a sum more
than ``atol`` away from 1.

Batched use for fast experiments: ``sample_questions(rng, batch, k)`` and ``mean_abs_error`` are the
pure-numpy core the env itself calls; they draw and score B questions at once.

Arguments:
    k (int): simplex entries K >= 2 (default 4, the paper's).
    episode_length (int): questions per episode >= 1 (default 1).
    atol (float): tolerance of the action's simplex check (default 1e-5, a float32 softmax's
        rounding is ~1e-7 per entry).

Version history:
    v0: initial release.

Example:
    >>> env = SimplexRegressionEnv(k=4)
    >>> obs, info = env.reset(seed=0)
    >>> obs.shape, info["simplex"].shape
    ((3,), (4,))
    >>> _, reward, terminated, truncated, _ = env.step(np.sort(info["simplex"]))
    >>> float(reward), terminated, truncated
    (0.0, True, False)
"""

from __future__ import annotations

import math
import numbers
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces

DEFAULT_K = 4
DEFAULT_ATOL = 1e-5


def sample_questions(
    rng: np.random.Generator, batch: int, k: int
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Draw ``batch`` questions at once.

    Returns:
        obs: ``(batch, k - 1)`` float64, each row a hidden point minus one entry (order kept).
        simplex: ``(batch, k)`` float64, the hidden points (flat Dirichlet).
        missing: ``(batch,)`` int64, the removed positions.
    """
    _check_k(k)
    simplex = rng.dirichlet(np.ones(k), size=batch)
    missing = rng.integers(0, k, size=batch)
    keep = np.arange(k)[None, :] != missing[:, None]
    obs = simplex[keep].reshape(batch, k - 1)
    return obs, simplex, missing


def answers(simplex: np.ndarray) -> np.ndarray:
    """The correct answers: hidden points ``(..., k)`` sorted ascending along the last axis."""
    return np.sort(simplex, axis=-1)


def mean_abs_error(actions: np.ndarray, simplex: np.ndarray) -> np.ndarray:
    """MAE ``(...,)`` of actions ``(..., k)`` against the sorted hidden points ``(..., k)``."""
    return np.mean(np.abs(np.asarray(actions, np.float64) - answers(simplex)), axis=-1)


def uniform_answer_mae(rng: np.random.Generator, k: int, n: int = 100_000) -> float:
    """Monte-Carlo MAE of always answering the uniform point 1/K (the trivial baseline)."""
    _, simplex, _ = sample_questions(rng, n, k)
    return float(mean_abs_error(np.full(k, 1.0 / k), simplex).mean())


def validate_actions(actions: np.ndarray, k: int, atol: float = DEFAULT_ATOL) -> np.ndarray:
    """Return ``actions`` (shape ``(..., k)``) as float64, or raise ``ValueError`` saying why."""
    a = np.asarray(actions, dtype=np.float64)
    if a.shape[-1:] != (k,):
        raise ValueError(f"action must have {k} entries (shape (..., {k})), got shape {a.shape}")
    if not np.all(np.isfinite(a)):
        raise ValueError(f"action contains NaN or inf: {actions}")
    if np.any(a < -atol):
        raise ValueError(f"action has negative entries (beyond atol={atol}): {actions}")
    sums = a.sum(-1)
    if np.any(np.abs(sums - 1.0) > atol):
        raise ValueError(
            f"action is not on the simplex: entries sum to {sums} (atol={atol}): {actions}"
        )
    return a


def _check_k(k: int) -> None:
    if isinstance(k, bool) or not isinstance(k, numbers.Real):
        raise TypeError(f"simplex regression needs an integer K >= 2, got k={k!r}")
    if not math.isfinite(k) or int(k) != k or k < 2:  # NaN, inf: no integer
        raise ValueError(f"simplex regression needs an integer K >= 2, got k={k!r}")


class SimplexBox(spaces.Box):
    """``Box(0, 1, (k,))`` restricted to the probability simplex.

    ``sample`` draws uniformly on the simplex (flat Dirichlet); ``contains`` additionally requires
    the entries to sum to 1 within ``atol``. Code that only understands ``Box`` still works.
    """

    def __init__(self, k: int, atol: float = DEFAULT_ATOL, seed: int | None = None):
        _check_k(k)
        self.atol = atol
        super().__init__(low=0.0, high=1.0, shape=(k,), dtype=np.float32, seed=seed)

    def sample(self, mask: None = None, probability: None = None) -> np.ndarray:
        if mask is not None or probability is not None:
            raise ValueError("SimplexBox.sample does not support mask or probability")
        k = self.shape[0]
        return self.np_random.dirichlet(np.ones(k)).astype(self.dtype)

    def contains(self, x: Any) -> bool:
        try:
            validate_actions(x, self.shape[0], self.atol)
        except ValueError:
            return False
        return bool(np.shape(x) == self.shape)

    def __repr__(self) -> str:
        return f"SimplexBox({self.shape[0]}, atol={self.atol})"


class SimplexRegressionEnv(gym.Env):
    """Gymnasium env of the simplex regression task (see the module docstring)."""

    metadata = {"render_modes": [], "name": "SimplexRegression-v0"}

    def __init__(
        self, k: int = DEFAULT_K, episode_length: int = 1, atol: float = DEFAULT_ATOL
    ) -> None:
        _check_k(k)
        if int(episode_length) != episode_length or episode_length < 1:
            raise ValueError(f"episode_length must be an integer >= 1, got {episode_length!r}")
        if not atol >= 0:
            raise ValueError(f"atol must be >= 0, got {atol}")
        self.k = int(k)
        self.episode_length = int(episode_length)
        self.atol = atol
        self.action_space = SimplexBox(self.k, atol)
        self.observation_space = spaces.Box(0.0, 1.0, shape=(self.k - 1,), dtype=np.float64)
        self._simplex: np.ndarray | None = None
        self._missing = -1
        self._t = 0

    def _new_question(self) -> tuple[np.ndarray, dict[str, Any]]:
        obs, simplex, missing = sample_questions(self.np_random, 1, self.k)
        self._simplex, self._missing = simplex[0], int(missing[0])
        return obs[0], {"simplex": self._simplex.copy(), "missing_index": self._missing}

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[np.ndarray, dict[str, Any]]:
        super().reset(seed=seed)
        self._t = 0
        return self._new_question()

    def step(self, action: np.ndarray) -> tuple[np.ndarray, float, bool, bool, dict[str, Any]]:
        if self._simplex is None:
            raise RuntimeError("call reset() before step()")
        if self._t >= self.episode_length:
            raise RuntimeError("the episode is over; call reset()")
        a = validate_actions(action, self.k, self.atol)
        if a.shape != (self.k,):
            raise ValueError(f"action must have shape ({self.k},), got {a.shape}")
        answer = answers(self._simplex)
        mae = float(mean_abs_error(a, self._simplex))
        self._t += 1
        terminated = self._t >= self.episode_length
        obs, info = self._new_question()
        info.update(mae=mae, answer=answer)
        return obs, 0.0 - mae, terminated, False, info  # 0.0 - 0.0 is +0.0, not -0.0
