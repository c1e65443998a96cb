"""Shipped human-attention weights: save, load (``weights_only=True``), freeze."""

from __future__ import annotations

import os
from pathlib import Path

import torch

from aegis.attention.unet import AttentionUNet

WEIGHTS = Path(__file__).resolve().parent / "weights" / "human_attention.pt"


def save_model(model: AttentionUNet, path: Path, meta: dict) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.name}.tmp")
    torch.save({"state_dict": model.state_dict(), "width": model.width, "meta": meta}, tmp)
    os.replace(tmp, path)


def load_human_attention(path: str | Path | None = None) -> AttentionUNet:
    """The frozen human-attention network: uint8 class ids ``(B, 72, 128)`` → maps
    ``(B, 72, 128)`` in [0, 1]. Loads the weights shipped in the package by default; the
    returned module is in eval mode with BatchNorm folded into the convolutions and
    channels-last weights (inference only)."""
    path = Path(path) if path is not None else WEIGHTS
    if not path.exists():
        raise FileNotFoundError(
            f"human-attention weights not found: {str(path)!r} "
            "(train them with python -m aegis.attention.train)"
        )
    try:
        ck = torch.load(path, weights_only=True, map_location="cpu")
        model = AttentionUNet(width=int(ck["width"]))
        model.load_state_dict(ck["state_dict"])
    except Exception as err:
        raise RuntimeError(
            f"human-attention weights {str(path)!r} are corrupt or incompatible: {err}"
        ) from err
    model.fuse_batchnorm()  # eval mode, BatchNorm folded into the convolutions (exact)
    for p in model.parameters():
        p.requires_grad_(False)
    return model.to(memory_format=torch.channels_last)
