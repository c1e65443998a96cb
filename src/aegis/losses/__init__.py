"""Loss modules: attention guidance, TTC regression and guided TD3 / PPO compositions."""

from __future__ import annotations

from aegis.losses.guidance import AttentionGuidanceLoss, TTCLoss, attention_kl, to_distribution
from aegis.losses.ppo import GuidedPPOLoss
from aegis.losses.td3 import GuidedTD3Loss

__all__ = [
    "AttentionGuidanceLoss",
    "GuidedPPOLoss",
    "GuidedTD3Loss",
    "TTCLoss",
    "attention_kl",
    "to_distribution",
]
