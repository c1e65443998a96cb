"""The AEGIS policy network (paper Fig. 3) and its critics.

Three stacked 45×80 semantic frames → conv(k6) → pool → conv(k6) → pool → a 7×16 feature
grid + 2 coordinate channels → tokens (n = 112) → Q, K, V (linear + LayerNorm, d = 12) →
machine attention ``M = softmax(QKᵀ/√d)`` → ``E = M·V`` → MLP → action (tanh) and TTC in
[0, 5] s. The action is computed from ``E``, the attention output (the authors' code feeds the
pre-attention features to the MLP, which leaves the attention without effect on the action).
The machine-attention map is ``M`` averaged over queries, on the token grid.

Multi-camera rigs (DOS) are placed side by side before the encoder, so the token grid (and the
machine attention) spans all cameras: 3 cameras of 45×80 → a 45×240 image → a 7×56 grid.

Paper: https://doi.org/10.1145/3706598.3713520 (CHI 2025); original code ALEX95GOGO/AEGIS.
"""

from __future__ import annotations

import math

import torch
from torch import nn

from aegis.envs.classes import NUM_CLASSES

TTC_RANGE = 5.0  # [s]


def grid_shape(height: int = 45, width: int = 80, n_cameras: int = 1) -> tuple[int, int]:
    """Token grid of the encoder for an image of ``height`` × ``n_cameras·width`` [px]."""
    h, w = height, width * n_cameras
    for _ in range(2):
        h, w = (h - 5) // 2, (w - 5) // 2
    return h, w


def _side_by_side(pixels: torch.Tensor, frames: int, n_cameras: int) -> torch.Tensor:
    """``(B, frames·n_cameras, H, W)`` class ids → ``(B, frames, H, n_cameras·W)`` floats."""
    lead = pixels.shape[:-3]
    x = pixels.reshape(-1, frames, n_cameras, *pixels.shape[-2:]).float()
    x = x / float(NUM_CLASSES - 1)
    if n_cameras > 1:
        x = x.permute(0, 1, 3, 2, 4).reshape(x.shape[0], frames, x.shape[3], -1)
    else:
        x = x[:, :, 0]
    return x, lead


class AttentionEncoder(nn.Module):
    """Shallow CNN → tokens with coordinates → one self-attention layer.

    Args:
        frames: stacked frames per camera.
        n_cameras: cameras side by side.
        height, width: per-camera image size [px].
        channels: conv widths.
        d: token latent size of Q, K, V.
        channels_last: run the convolutions on channels-last tensors (~20% faster on this
            CPU; not allowed under ``vmap``).
    """

    def __init__(
        self,
        *,
        frames: int = 3,
        n_cameras: int = 1,
        height: int = 45,
        width: int = 80,
        channels: tuple[int, int] = (6, 16),
        d: int = 12,
        channels_last: bool = True,
    ) -> None:
        super().__init__()
        if frames < 1 or n_cameras < 1:
            raise ValueError(f"frames and n_cameras must be >= 1, got {frames!r}, {n_cameras!r}")
        self.frames, self.n_cameras, self.d = frames, n_cameras, d
        self.conv = nn.Sequential(
            nn.Conv2d(frames, channels[0], 6),
            nn.ReLU(),
            nn.MaxPool2d(2),
            nn.Conv2d(channels[0], channels[1], 6),
            nn.ReLU(),
            nn.MaxPool2d(2),
        )
        gh, gw = grid_shape(height, width, n_cameras)
        self.grid = (gh, gw)
        ys, xs = torch.meshgrid(torch.linspace(-1, 1, gh), torch.linspace(-1, 1, gw), indexing="ij")
        self.register_buffer("coords", torch.stack([ys, xs], -1).reshape(1, gh * gw, 2))
        f = channels[1] + 2
        # Q, K, V: three Linear(f, d) + LayerNorm(d), computed as one (f → 3d) matmul and one
        # normalisation over each d-slice with per-slice affine parameters (same math)
        self.qkv = nn.Linear(f, 3 * d)
        self.norm_weight = nn.Parameter(torch.ones(3, d))
        self.norm_bias = nn.Parameter(torch.zeros(3, d))
        self.out_features = gh * gw * d
        self.memory_format = torch.channels_last if channels_last else torch.contiguous_format
        self.conv.to(memory_format=self.memory_format)

    def forward(self, pixels: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor, torch.Size]:
        """Returns the flattened attention output ``E`` (B, n·d), the machine-attention map
        (B, gh, gw) and the leading batch shape of the input."""
        x, lead = _side_by_side(pixels, self.frames, self.n_cameras)
        feat = self.conv(x.contiguous(memory_format=self.memory_format))  # (B, C, gh, gw)
        tokens = feat.flatten(2).transpose(1, 2)  # (B, n, C)
        tokens = torch.cat([tokens, self.coords.expand(tokens.shape[0], -1, -1)], dim=-1)
        qkv = self.qkv(tokens).unflatten(-1, (3, self.d))  # (B, n, 3, d)
        qkv = nn.functional.layer_norm(qkv, (self.d,)) * self.norm_weight + self.norm_bias
        q, k, v = qkv.unbind(-2)
        m = torch.softmax(q @ k.transpose(1, 2) / math.sqrt(self.d), dim=-1)  # (B, n, n)
        e = m @ v  # (B, n, d)
        att = m.mean(dim=1).reshape(-1, *self.grid)  # average over queries
        return e.flatten(1), att, lead


def _mlp(i: int, hidden: int, o: int) -> nn.Sequential:
    return nn.Sequential(
        nn.Linear(i, hidden), nn.ReLU(), nn.Linear(hidden, hidden), nn.ReLU(), nn.Linear(hidden, o)
    )


class AttentionPolicy(nn.Module):
    """Deterministic TD3 actor: ``pixels`` → ``(action, ttc_pred, machine_attention,
    action_preact)``; ``action = tanh(action_preact)`` (the pre-activation lets a loss keep
    the tanh out of saturation, where its gradient vanishes).

    Args:
        hidden: MLP width.
        **encoder: :class:`AttentionEncoder` keyword arguments.
    """

    def __init__(self, *, hidden: int = 256, **encoder) -> None:
        super().__init__()
        self.encoder = AttentionEncoder(**encoder)
        n = self.encoder.out_features
        self.action_head = _mlp(n, hidden, 1)
        self.ttc_head = _mlp(n, hidden // 2, 1)

    def forward(self, pixels: torch.Tensor):
        e, att, lead = self.encoder(pixels)
        pre = self.action_head(e)
        ttc = TTC_RANGE * torch.sigmoid(self.ttc_head(e))
        return (
            torch.tanh(pre).reshape(*lead, 1),
            ttc.reshape(*lead, 1),
            att.reshape(*lead, *att.shape[1:]),
            pre.reshape(*lead, 1),
        )


class PPOActorNet(nn.Module):
    """PPO actor: ``pixels`` → ``(loc, scale, ttc_pred, machine_attention)`` for a TanhNormal
    (TorchRL's PPO machinery may ``vmap`` it, so the encoder keeps contiguous memory)."""

    def __init__(self, *, hidden: int = 256, min_scale: float = 1e-3, **encoder) -> None:
        super().__init__()
        self.encoder = AttentionEncoder(**{**encoder, "channels_last": False})
        n = self.encoder.out_features
        self.head = _mlp(n, hidden, 2)
        self.ttc_head = _mlp(n, hidden // 2, 1)
        self.min_scale = min_scale

    def forward(self, pixels: torch.Tensor):
        e, att, lead = self.encoder(pixels)
        loc, raw = self.head(e).chunk(2, dim=-1)
        scale = nn.functional.softplus(raw) + self.min_scale
        ttc = TTC_RANGE * torch.sigmoid(self.ttc_head(e))
        return (
            loc.reshape(*lead, 1),
            scale.reshape(*lead, 1),
            ttc.reshape(*lead, 1),
            att.reshape(*lead, *att.shape[1:]),
        )


class QValueNet(nn.Module):
    """Critic ``Q(pixels, action)`` with the same encoder style (one per TD3 twin; TorchRL
    runs the twins under ``vmap``, so the encoder keeps the default memory format)."""

    def __init__(self, *, hidden: int = 256, **encoder) -> None:
        super().__init__()
        self.encoder = AttentionEncoder(**{**encoder, "channels_last": False})
        self.head = _mlp(self.encoder.out_features + 1, hidden, 1)

    def forward(self, pixels: torch.Tensor, action: torch.Tensor) -> torch.Tensor:
        e, _, lead = self.encoder(pixels)
        q = self.head(torch.cat([e, action.reshape(-1, 1)], dim=-1))
        return q.reshape(*lead, 1)


class TwinQValueNet(nn.Module):
    """Twin critic ``(Q1, Q2)(pixels, action)`` sharing one encoder (the authors' critic).

    Returns ``(..., 2)``: one column per head. Half the encoder work of two
    :class:`QValueNet` (the critic's 6×6 convolutions dominate a TD3 update); use it with
    ``GuidedTD3Loss(twin_heads=True)``.
    """

    def __init__(self, *, hidden: int = 256, **encoder) -> None:
        super().__init__()
        self.encoder = AttentionEncoder(**encoder)
        n = self.encoder.out_features + 1
        self.heads = nn.ModuleList([_mlp(n, hidden, 1), _mlp(n, hidden, 1)])

    def forward(self, pixels: torch.Tensor, action: torch.Tensor) -> torch.Tensor:
        e, _, lead = self.encoder(pixels)
        x = torch.cat([e, action.reshape(-1, 1)], dim=-1)
        q = torch.cat([h(x) for h in self.heads], dim=-1)
        return q.reshape(*lead, 2)


class ValueNet(nn.Module):
    """State value ``V(pixels)`` for PPO (TorchRL's GAE runs it under ``vmap``: contiguous
    memory)."""

    def __init__(self, *, hidden: int = 256, **encoder) -> None:
        super().__init__()
        self.encoder = AttentionEncoder(**{**encoder, "channels_last": False})
        self.head = _mlp(self.encoder.out_features, hidden, 1)

    def forward(self, pixels: torch.Tensor) -> torch.Tensor:
        e, _, lead = self.encoder(pixels)
        return self.head(e).reshape(*lead, 1)
