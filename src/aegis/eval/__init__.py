"""Evaluation of trained policies: ``python -m aegis.eval RUN_DIR``.

:func:`evaluate_policy` drives a policy in the train or the unseen test town (free or fixed
action) and measures how it drives and what its machine attention looks at; the trainers'
closing test-town evaluation calls it too. :func:`evaluate_run` does it for a run directory.
"""

from __future__ import annotations

from aegis.eval.rollouts import evaluate_policy
from aegis.eval.run import evaluate_run, load_actor

__all__ = ["evaluate_policy", "evaluate_run", "load_actor"]
