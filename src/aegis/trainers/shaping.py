"""Potential-based progress shaping of the learning reward (Ng, Harada & Russell 1999).

The printed rewards are sparse: +100 at the goal, −100 for a crash, a small idle cost. With
γ = 0.95 per decision the goal of a left turn 40–60 decisions away is worth 5–13 at the
start, less than the idle cost of the wait before it, and the critic's best action is to
creep. :func:`shape_progress` adds ``F = γ·Φ(s') − Φ(s)`` with ``Φ = weight · travelled``
(metres driven since the episode start) to the reward the learner sees, and ``Φ(s') = 0``
when ``s'`` is terminal. F telescopes along an episode, so it changes no policy's ranking
(the optimal policies of the shaped and the printed reward are the same) — it only pays the
progress when it is made and takes it back at the end. Evaluation always reports the
printed reward.
"""

from __future__ import annotations

from tensordict import TensorDictBase


def shape_progress(batch: TensorDictBase, *, gamma: float, weight: float) -> TensorDictBase:
    """``("next", "reward") += γ·Φ(s') − Φ(s)``, ``Φ = weight·travelled``, in place.

    Args:
        batch: collected transitions with ``travelled`` and ``("next", "travelled")`` [m].
        gamma: the learner's discount per decision.
        weight: reward per metre of progress [1/m]; 0 leaves ``batch`` unchanged.
    """
    if weight < 0:
        raise ValueError(f"progress shaping weight must be >= 0, got {weight!r}")
    if weight == 0:
        return batch
    phi = weight * batch.get("travelled")
    phi_next = weight * batch.get(("next", "travelled"))
    phi_next = phi_next * (~batch.get(("next", "terminated"))).to(phi_next.dtype)
    reward = batch.get(("next", "reward"))
    batch.set(("next", "reward"), reward + gamma * phi_next - phi)
    return batch
