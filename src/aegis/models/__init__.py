"""Networks: the self-attention policy (machine attention), critics and PPO heads."""

from __future__ import annotations

from aegis.attention.tokens import grid_shape
from aegis.models.policy import (
    AttentionEncoder,
    AttentionPolicy,
    PPOPolicyHead,
    PPOTrunk,
    QValueNet,
    TwinQValueNet,
    mlp,
)
from aegis.models.state_critic import StateTwinQ

__all__ = [
    "AttentionEncoder",
    "AttentionPolicy",
    "PPOPolicyHead",
    "PPOTrunk",
    "QValueNet",
    "StateTwinQ",
    "TwinQValueNet",
    "grid_shape",
    "mlp",
]
