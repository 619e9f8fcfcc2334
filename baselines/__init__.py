"""Baseline allocation policies, the privileged oracle, and the paired evaluation harness.

- :mod:`baselines.policies`: the :class:`Policy` interface, the baselines (``equal``,
  ``proportional``, ``softmax_min``, ``wear_aware``, ``wear_aware_tuned``), the privileged
  ``oracle`` ceiling, the :class:`StatePolicy` adapter for trained allocators, and the
  registry (:func:`make_policy`).
- :mod:`baselines.harness`: :func:`evaluate` runs policies on the same episode seeds through the
  batched simulator (common random numbers) and summarises them with paired 95 % intervals.
- :mod:`baselines.stats`: Student-t confidence intervals.
- :mod:`baselines.plots`: headless matplotlib figures of the results.
- ``python -m baselines.evaluate``: the command line that writes ``results/baselines.json``.

The Python entry point is ``from baselines.harness import evaluate`` (it is not re-exported
here: ``baselines.evaluate`` is the command-line module, and importing it would shadow it).
"""

from .harness import EvaluationResult, trace_episode
from .policies import (
    DEFAULT_POLICIES,
    POLICIES,
    Policy,
    StatePolicy,
    make_policies,
    make_policy,
)

__all__ = [
    "DEFAULT_POLICIES",
    "POLICIES",
    "EvaluationResult",
    "Policy",
    "StatePolicy",
    "make_policies",
    "make_policy",
    "trace_episode",
]
