"""Human attention: synthetic gaze observers, the gaze dataset, the attention U-Net,
saliency metrics and the ``HumanAttention`` TorchRL transform."""

from __future__ import annotations

from aegis.attention.model_io import load_human_attention
from aegis.attention.transform import HumanAttention
from aegis.attention.unet import AttentionUNet

__all__ = ["AttentionUNet", "HumanAttention", "load_human_attention"]
