"""Networks: the self-attention policy (machine attention), critics and PPO heads."""

from __future__ import annotations

from aegis.models.policy import (
    AttentionEncoder,
    AttentionPolicy,
    PPOPolicyHead,
    PPOTrunk,
    QValueNet,
    TwinQValueNet,
    grid_shape,
    mlp,
)

__all__ = [
    "AttentionEncoder",
    "AttentionPolicy",
    "PPOPolicyHead",
    "PPOTrunk",
    "QValueNet",
    "TwinQValueNet",
    "grid_shape",
    "mlp",
]
