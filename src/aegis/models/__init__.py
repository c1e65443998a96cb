"""Networks: the self-attention policy (machine attention), critics and PPO heads."""

from __future__ import annotations

from aegis.models.policy import (
    AttentionEncoder,
    AttentionPolicy,
    PPOActorNet,
    QValueNet,
    TwinQValueNet,
    ValueNet,
    grid_shape,
)

__all__ = [
    "AttentionEncoder",
    "AttentionPolicy",
    "PPOActorNet",
    "QValueNet",
    "TwinQValueNet",
    "ValueNet",
    "grid_shape",
]
