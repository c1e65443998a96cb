"""Loss modules: attention guidance, TTC regression and guided TD3 / PPO compositions."""

from __future__ import annotations

from aegis.losses.guidance import (
    AttentionGuidanceLoss,
    CAMTarget,
    TTCLoss,
    attention_kl,
    to_distribution,
)
from aegis.losses.ppo import GuidedPPOLoss
from aegis.losses.td3 import GuidedTD3Loss

__all__ = [
    "AttentionGuidanceLoss",
    "CAMTarget",
    "GuidedPPOLoss",
    "GuidedTD3Loss",
    "TTCLoss",
    "attention_kl",
    "to_distribution",
]
