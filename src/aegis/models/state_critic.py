"""Critics on the privileged low-dimensional state (asymmetric actor-critic).

The policy drives from the camera frames alone; in training only, its critic may read what
the simulator knows (Pinto et al. 2018, "Asymmetric actor critic for image-based robot
learning"): the ego's speed and progress and the nearest actors' positions and velocities,
hidden ones included (:meth:`aegis.envs.core.DrivingCore.state`). A critic on ~50 numbers
learns the value of an action from far fewer samples than one that must first learn to see,
and costs a small MLP instead of a second CNN pass per update. Nothing of it drives: an
evaluated or deployed policy never reads ``state``.
"""

from __future__ import annotations

import torch
from torch import nn

from aegis.models.policy import mlp


class StateTwinQ(nn.Module):
    """Twin critic ``(Q1, Q2)(state, action)``: two MLPs on ``[state, action]``.

    Returns ``(..., 2)``, one column per head (``GuidedTD3Loss(twin_heads=True)``).

    Args:
        state_size: length of the state vector.
        hidden: MLP width.
    """

    def __init__(self, *, state_size: int, hidden: int = 256) -> None:
        super().__init__()
        if state_size < 1:
            raise ValueError(f"state_size must be >= 1, got {state_size!r}")
        self.heads = nn.ModuleList([mlp(state_size + 1, hidden, 1) for _ in range(2)])

    def forward(self, state: torch.Tensor, action: torch.Tensor) -> torch.Tensor:
        return self.values(state, action[None])[0]

    def values(self, state: torch.Tensor, actions: torch.Tensor) -> torch.Tensor:
        """Q of ``K`` actions per state: ``actions`` ``(K, *lead, 1)`` → ``(K, *lead, 2)``."""
        k = actions.shape[0]
        x = torch.cat([state.expand(k, *state.shape), actions.to(state.dtype)], dim=-1)
        return torch.cat([h(x) for h in self.heads], dim=-1)
