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
from collections.abc import Sequence

import torch
from tensordict.nn import AddStateIndependentNormalScale
from torch import nn

from aegis.attention.tokens import grid_shape
from aegis.envs.classes import NUM_CLASSES

TTC_RANGE = 5.0  # [s]
SPEED_SCALE = 10.0  # [m/s]: the ego speed input is speed / SPEED_SCALE


def _side_by_side(
    pixels: torch.Tensor, frames: int, n_cameras: int, table: torch.Tensor | None = None
) -> tuple[torch.Tensor, torch.Size]:
    """``(B, frames·n_cameras, H, W)`` class ids → ``(B, frames·k, H, n_cameras·W)`` floats,
    the cameras side by side: ``k = 1`` channel per frame holding id / (N − 1) when
    ``table`` is None, else the ``k`` values of the class's row of ``table`` (N, k)."""
    lead = pixels.shape[:-3]
    h, w = pixels.shape[-2:]
    x = pixels.reshape(-1, frames, n_cameras, h, w)
    if table is None:
        x = (x.float() / float(NUM_CLASSES - 1)).unsqueeze(-1)  # (B, F, C, H, W, 1)
    else:
        x = table[x.long()]  # (B, F, C, H, W, k)
    x = x.permute(0, 1, 5, 3, 2, 4)  # (B, F, k, H, C, W)
    return x.reshape(x.shape[0], -1, h, n_cameras * w), lead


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
        class_groups: ``None``: each frame enters the CNN as one channel, class id / (N − 1)
            (the ids as numbers: neighbouring ids — pedestrian 12 between sky 11 and car 14 —
            look alike to the first convolution, and a few pedestrian pixels are a faint bump
            in that field); groups of class ids (e.g. :data:`~aegis.envs.classes.CLASS_GROUPS`
            values): one 0/1 channel per group and frame (a fixed one-hot, not learned).
        groups_in_plane: with ``class_groups``, two channels per frame instead of one per
            group: group ``g`` of ``k`` is the point ``(cos 2πg/k, sin 2πg/k)`` on the unit
            circle, a class in no group the origin (fixed, not learned). Any two groups lie
            ≥ 2·sin(π/k) apart, yet the first convolution reads 2 channels a frame, not k.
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
        class_groups: Sequence[Sequence[int]] | None = None,
        groups_in_plane: bool = False,
    ) -> None:
        super().__init__()
        if frames < 1 or n_cameras < 1:
            raise ValueError(f"frames and n_cameras must be >= 1, got {frames!r}, {n_cameras!r}")
        self.frames, self.n_cameras, self.d = frames, n_cameras, d
        k = 1
        if class_groups is None:
            if groups_in_plane:
                raise ValueError("groups_in_plane needs class_groups, got class_groups=None")
            self.class_table = None
        else:
            if len(class_groups) == 0:
                raise ValueError(f"class_groups must hold at least one group, got {class_groups!r}")
            table = torch.zeros(NUM_CLASSES, len(class_groups))
            for g, ids in enumerate(class_groups):
                table[list(ids), g] = 1.0
            k = len(class_groups)
            if groups_in_plane:
                angle = 2 * math.pi * torch.arange(k) / k
                table = table @ torch.stack([angle.cos(), angle.sin()], dim=1)  # (N, 2)
                k = 2
            self.register_buffer("class_table", table, persistent=False)
        self.conv = nn.Sequential(
            nn.Conv2d(frames * k, channels[0], 6),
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
        x, lead = _side_by_side(pixels, self.frames, self.n_cameras, self.class_table)
        feat = self.conv(x.contiguous(memory_format=self.memory_format))  # (B, C, gh, gw)
        tokens = feat.flatten(2).transpose(1, 2)  # (B, n, C)
        tokens = torch.cat([tokens, self.coords.expand(tokens.shape[0], -1, -1)], dim=-1)
        qkv = self.qkv(tokens).unflatten(-1, (3, self.d))  # (B, n, 3, d)
        qkv = nn.functional.layer_norm(qkv, (self.d,)) * self.norm_weight + self.norm_bias
        q, k, v = qkv.unbind(-2)
        # scale the (n, d) queries, not the (n, n) scores: the same product, n/d times fewer divides
        m = torch.softmax((q / math.sqrt(self.d)) @ k.transpose(1, 2), dim=-1)  # (B, n, n)
        e = m @ v  # (B, n, d)
        att = m.mean(dim=1).reshape(-1, *self.grid)  # average over queries
        return e.flatten(1), att, lead


def mlp(i: int, hidden: int, o: int) -> nn.Sequential:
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
        self.action_head = mlp(n, hidden, 1)
        self.ttc_head = mlp(n, hidden // 2, 1)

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


class PPOTrunk(nn.Module):
    """PPO's shared observation trunk: ``pixels`` [, ``ego_speed``] → ``(features,
    machine_attention)``.

    The policy and the value head read the same features (Stable-Baselines3's and TorchRL's
    Atari PPO default, ``ActorValueOperator``): one encoder pass per minibatch instead of
    two. TorchRL's GAE may ``vmap`` it, so the encoder keeps contiguous memory.

    Args:
        features: > 0 passes the encoder output through Linear(features) → LayerNorm → tanh
            (the DrQ-v2 trunk); 0 hands the raw encoder output (e.g. 4,704 values for three
            cameras) to the heads.
        speed: append the ego's speed [m/s] / 10 to the features: the policy then knows
            how fast it goes, which three stacked semantic frames show only faintly.
        **encoder: :class:`AttentionEncoder` arguments.
    """

    def __init__(self, *, features: int = 0, speed: bool = False, **encoder) -> None:
        super().__init__()
        if features < 0:
            raise ValueError(f"features must be >= 0, got {features!r}")
        self.encoder = AttentionEncoder(**{**encoder, "channels_last": False})
        n = self.encoder.out_features
        self.proj = _trunk(n, features) if features else nn.Identity()
        self.speed = bool(speed)
        self.out_features = (features or n) + int(self.speed)

    def forward(self, pixels: torch.Tensor, ego_speed: torch.Tensor | None = None):
        e, att, lead = self.encoder(pixels)
        f = self.proj(e)
        if self.speed:
            if ego_speed is None:
                raise ValueError("PPOTrunk(speed=True) needs ego_speed")
            f = torch.cat([f, ego_speed.reshape(-1, 1).to(f.dtype) / SPEED_SCALE], dim=-1)
        return f.reshape(*lead, -1), att.reshape(*lead, *att.shape[1:])


class PPOPolicyHead(nn.Module):
    """``features`` → ``(loc, scale, ttc_pred)`` for a TanhNormal policy.

    Args:
        features: input size.
        hidden: MLP width.
        min_scale: least pre-tanh std.
        max_scale: ``None``: std = softplus(·) + ``min_scale``, unbounded; a number: std =
            ``min_scale`` + (``max_scale`` − ``min_scale``)·sigmoid(·). Bounded, the sampled
            driver PPO collects with stays close to the deterministic one that is evaluated
            (with a wide std, tanh turns the samples into full brake / full throttle, and a
            full brake here is 8 m/s² against 3 m/s² of throttle: the sampled driver is a
            slower one).
        state_scale: ``True``: the std is an output of the head, per state; ``False``: one
            learned std for every state (tensordict's ``AddStateIndependentNormalScale``,
            exp mapping, starting at softplus(0) as the per-state one does): the
            Stable-Baselines3 and TorchRL sota PPO layout. A per-state std lets PPO buy
            caution where it is needed with noise alone (random full brakes near a
            junction) instead of with the mean that is evaluated.
        fixed_scale: ``None``: the std is learned (above); a number: the std is that value
            for every state and is not learned; :meth:`set_scale` moves it (a schedule set
            by the trainer between batches). PPO then improves the mean alone, so the spread
            cannot stand in for a brake, and a falling schedule brings the sampled driver
            that collects onto the deterministic one that is evaluated.
        loc_offset: a constant added to the pre-tanh mean [pre-tanh units]: where the policy
            starts. 0 (the default) starts at action 0, and TanhNormal samples around it are,
            on average, a brake (full brake 8 m/s², full throttle 3 m/s²): the starting
            driver crawls and times out. ~0.3 starts it at a mild throttle (tanh 0.29), whose
            samples are about mean-zero in acceleration. Learning moves the mean anywhere
            (the last layer's bias absorbs the offset); only the start changes.
    """

    def __init__(
        self,
        features: int,
        *,
        hidden: int = 256,
        min_scale: float = 1e-3,
        max_scale: float | None = None,
        state_scale: bool = True,
        fixed_scale: float | None = None,
        loc_offset: float = 0.0,
    ) -> None:
        super().__init__()
        if not math.isfinite(loc_offset):
            raise ValueError(f"loc_offset must be finite, got {loc_offset!r}")
        self.loc_offset = float(loc_offset)
        if fixed_scale is not None and (max_scale is not None or not state_scale):
            raise ValueError(
                "fixed_scale replaces a learned std: leave max_scale None and "
                f"state_scale True, got {max_scale!r}, {state_scale!r}"
            )
        if max_scale is not None and max_scale <= min_scale:
            raise ValueError(f"max_scale must be > min_scale ({min_scale}), got {max_scale!r}")
        if max_scale is not None and not state_scale:
            raise ValueError("max_scale bounds a per-state std: it needs state_scale=True")
        learned = state_scale and fixed_scale is None
        self.head = mlp(features, hidden, 2 if learned else 1)
        self.ttc_head = mlp(features, hidden // 2, 1)
        self.min_scale, self.max_scale = min_scale, max_scale
        self.shared_scale = None
        if not state_scale:
            init = math.log(math.log(2.0) + min_scale)  # softplus(0) + min_scale
            self.shared_scale = AddStateIndependentNormalScale(
                1, scale_mapping="exp", scale_lb=min_scale, init_value=init
            )

        self.fixed = fixed_scale is not None
        if self.fixed:
            self.register_buffer("scale_now", torch.zeros(()))
            self.set_scale(fixed_scale)

    def set_scale(self, scale: float) -> None:
        """The fixed std from now on [pre-tanh units]; only with ``fixed_scale``."""
        if not self.fixed:
            raise ValueError("set_scale needs a head built with fixed_scale")
        if scale < self.min_scale:
            raise ValueError(f"scale must be >= min_scale ({self.min_scale}), got {scale!r}")
        self.scale_now.fill_(scale)

    def forward(self, features: torch.Tensor):
        ttc = TTC_RANGE * torch.sigmoid(self.ttc_head(features))
        if self.fixed:
            loc = self.head(features)
            return self._offset(loc), self.scale_now.expand_as(loc), ttc
        if self.shared_scale is not None:
            loc, scale = self.shared_scale(self.head(features))
            return self._offset(loc), scale, ttc
        loc, raw = self.head(features).chunk(2, dim=-1)
        if self.max_scale is None:
            scale = nn.functional.softplus(raw) + self.min_scale
        else:
            scale = self.min_scale + (self.max_scale - self.min_scale) * torch.sigmoid(raw)
        return self._offset(loc), scale, ttc

    def _offset(self, loc: torch.Tensor) -> torch.Tensor:
        return loc + self.loc_offset if self.loc_offset else loc


def _trunk(i: int, features: int) -> nn.Sequential:
    """Encoder output → ``features`` (Linear, LayerNorm, tanh): the DrQ-v2 critic trunk."""
    return nn.Sequential(nn.Linear(i, features), nn.LayerNorm(features), nn.Tanh())


class _PixelCritic(nn.Module):
    """Q(pixels, action) as heads on [trunk(encoder(pixels)), action]; subclasses build
    ``encoder``, ``trunk`` and the heads (:meth:`_heads`)."""

    encoder: AttentionEncoder
    trunk: nn.Module

    def _heads(self, x: torch.Tensor) -> torch.Tensor:
        raise NotImplementedError

    def forward(self, pixels: torch.Tensor, action: torch.Tensor) -> torch.Tensor:
        return self.values(pixels, action[None])[0]

    def values(self, pixels: torch.Tensor, actions: torch.Tensor) -> torch.Tensor:
        """Q of ``K`` actions per state: ``actions`` ``(K, *lead, 1)`` → ``(K, *lead,
        n_heads)``. The encoder and the trunk run once, the heads on K·B rows."""
        e, _, lead = self.encoder(pixels)
        f = self.trunk(e)  # (B, features)
        k = actions.shape[0]
        q = self._heads(torch.cat([f.expand(k, *f.shape), actions.reshape(k, -1, 1)], dim=-1))
        return q.reshape(k, *lead, q.shape[-1])


class QValueNet(_PixelCritic):
    """Critic ``Q(pixels, action)`` with the same encoder style (one per TD3 twin; TorchRL
    runs the twins under ``vmap``, so the encoder keeps the default memory format).

    The encoder's ~1,300 features pass a trunk to ``features`` values in [−1, 1] before the
    action joins them (DrQ-v2, Yarats et al. 2021): concatenated straight to the encoder
    output, the one action value was 1 input in 1,345 and the critic came out flat in the
    action (Q(s, −1) ≈ Q(s, +1)); the actor's gradient was then noise that Adam's
    scale-free steps turned into a march to one end of the action range.
    """

    def __init__(self, *, hidden: int = 256, features: int = 50, **encoder) -> None:
        super().__init__()
        self.encoder = AttentionEncoder(**{**encoder, "channels_last": False})
        self.trunk = _trunk(self.encoder.out_features, features)
        self.head = mlp(features + 1, hidden, 1)

    def _heads(self, x: torch.Tensor) -> torch.Tensor:
        return self.head(x)


class TwinQValueNet(_PixelCritic):
    """Twin critic ``(Q1, Q2)(pixels, action)`` sharing one encoder and trunk (the authors'
    critic shares the encoder; the trunk is :class:`QValueNet`'s).

    Returns ``(..., 2)``: one column per head. Half the encoder work of two
    :class:`QValueNet` (the critic's 6×6 convolutions dominate a TD3 update); use it with
    ``GuidedTD3Loss(twin_heads=True)``.
    """

    def __init__(self, *, hidden: int = 256, features: int = 50, **encoder) -> None:
        super().__init__()
        self.encoder = AttentionEncoder(**encoder)
        self.trunk = _trunk(self.encoder.out_features, features)
        self.heads = nn.ModuleList([mlp(features + 1, hidden, 1) for _ in range(2)])

    def _heads(self, x: torch.Tensor) -> torch.Tensor:
        return torch.cat([h(x) for h in self.heads], dim=-1)
