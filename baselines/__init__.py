"""Baseline allocation policies, the privileged oracle, and the paired evaluation harness.

- :mod:`baselines.registry`: every named policy (its docstring's table is their spec),
  :func:`make_policy` / :func:`make_policies` and the default comparison set.
- :mod:`baselines.policy`: the :class:`Policy` interface and the :class:`StatePolicy` adapter
  for trained allocators.
- :mod:`baselines.heuristics`: the health-only baselines ``equal``, ``proportional``,
  ``softmax_min``.
- :mod:`baselines.wear_filter`: ``wear_aware`` and ``wear_aware_tuned``, the non-privileged
  Kalman wear filter (the bar a learned allocator must beat).
- :mod:`baselines.oracle`: the privileged ``oracle`` ceilings (they read the hidden state).
- :mod:`baselines.fluid`: remaining distance, capacity shares and the one-step lookahead (the
  maths ``wear_aware`` and the oracle share).
- :mod:`baselines.harness`: :func:`evaluate` runs policies on the same episode seeds through the
  batched simulator (common random numbers) and summarises them with paired 95 % intervals.
- :mod:`baselines.stats`: Student-t confidence intervals.
- :mod:`baselines.plots`: headless matplotlib figures of the results.
- ``python -m baselines.evaluate``: the command line that writes ``results/baselines.json``.

The Python entry point is ``from baselines.harness import evaluate`` (it is not re-exported
here: ``baselines.evaluate`` is the command-line module, and importing it would shadow it).
"""

from .harness import EvaluationResult, trace_episode
from .policy import Policy, StatePolicy
from .registry import DEFAULT_POLICIES, POLICIES, make_policies, make_policy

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
