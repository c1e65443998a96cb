"""Random-shift augmentation of sampled class-id frame stacks (DrQ, Kostrikov et al. 2021;
DrQ-v2, Yarats et al. 2022).

Each sampled transition's frame stack is translated by an integer offset drawn uniformly from
``[-pad, pad]`` pixels per axis, the frame's border rows and columns repeated into the gap
(DrQ's replicate padding followed by a random crop back to the frame's size). The frames hold
class ids, so the shift is integer: no interpolation ever mixes two ids. The observation and
the next observation get independent offsets, as in DrQ-v2.

The human-attention target (``human_attention``, on the policy's token grid, whose cells are
``TOKEN_STRIDE`` = 4 px) moves with its frame: by the same offset in token units, a
fractional shift resampled bilinearly with zeros coming in at the border. The guidance loss
normalises the map to a distribution again, so the mass shifted out is dropped.

:class:`ClassNoise` is the other augmentation of a sampled stack: the segmentation-error
model of :mod:`aegis.envs.corruption` (boundary jitter, class confusion, dropout blocks),
vectorised over the batch and drawn afresh at every sample. The attention target is left as
it is (where a driver looks does not move with a segmenter's mistakes).
"""

from __future__ import annotations

import torch
import torch.nn.functional as F
from tensordict import TensorDictBase
from tensordict.utils import NestedKey
from torchrl.envs.transforms import Compose, Transform

from aegis.attention.tokens import TOKEN_STRIDE
from aegis.envs import classes as C
from aegis.envs.corruption import BLOCK, CONFUSABLE

_NEIGHBOURS = torch.tensor([(-1, 0), (1, 0), (0, -1), (0, 1)])  # (dy, dx): up, down, left, right
_PARTNER = torch.arange(C.NUM_CLASSES, dtype=torch.uint8)  # class id → its confusable partner
_PARTNER[list(CONFUSABLE)] = torch.tensor(list(CONFUSABLE.values()), dtype=torch.uint8)


def shift_frames(x: torch.Tensor, dy: torch.Tensor, dx: torch.Tensor) -> torch.Tensor:
    """``out[b, c, i, j] = x[b, c, clamp(i + dy[b]), clamp(j + dx[b])]``: frames ``(B, C, H,
    W)`` of any dtype translated by ``(−dy, −dx)`` px, the border repeated.

    The frames are padded once (``F.pad``, replicate), and each sample's window is picked
    from the padded stack's view of all its windows (one copy; a per-pixel index gather of
    uint8 frames is several times slower on the CPU)."""
    b, _, h, w = x.shape
    p = int(torch.maximum(dy.abs().max(), dx.abs().max())) if b else 0
    xp = F.pad(x, (p, p, p, p), mode="replicate")
    windows = xp.unfold(2, h, 1).unfold(3, w, 1)  # (B, C, 2p + 1, 2p + 1, H, W), a view
    return windows.permute(0, 2, 3, 1, 4, 5)[torch.arange(b, device=x.device), dy + p, dx + p]


def shift_maps(m: torch.Tensor, dy: torch.Tensor, dx: torch.Tensor, cell: int) -> torch.Tensor:
    """Maps ``(B, h, w)`` on a grid of ``cell``-px cells translated like :func:`shift_frames`
    with the same pixel offsets: ``out(i, j) = m(i + dy/cell, j + dx/cell)``, bilinear, zero
    outside the grid."""
    h, w = m.shape[-2:]
    ys = torch.arange(h, dtype=torch.float32, device=m.device)[None] + dy[:, None] / cell
    xs = torch.arange(w, dtype=torch.float32, device=m.device)[None] + dx[:, None] / cell
    # grid_sample's normalised coordinates (align_corners=True: −1 and 1 are the end cells)
    gy = 2 * ys / max(h - 1, 1) - 1
    gx = 2 * xs / max(w - 1, 1) - 1
    grid = torch.stack(torch.broadcast_tensors(gx[:, None, :], gy[:, :, None]), dim=-1)
    out = F.grid_sample(
        m[:, None].float(), grid, mode="bilinear", padding_mode="zeros", align_corners=True
    )
    return out[:, 0].to(m.dtype)


class RandomShift(Transform):
    """A replay-sample transform (``FrameStackReplay(transform=...)``): every frame stack
    under ``pixels_keys`` shifted by its own random offset, and the map under ``map_key``
    with its observation's offset.

    Args:
        pad: the largest shift [px] per axis (DrQ-v2: 4 on 84×84 frames); > 0.
        pixels_keys: the frame stacks ``(B, C, H, W)``; the first one's offsets also move
            ``map_key``.
        map_key: the observation's attention target on the token grid ``(B, h, w)``; skipped
            when the sample does not hold it.
        cell: the token grid's cell side [px].
    """

    def __init__(
        self,
        *,
        pad: int,
        pixels_keys: tuple[NestedKey, ...] = ("pixels", ("next", "pixels")),
        map_key: NestedKey = "human_attention",
        cell: int = TOKEN_STRIDE,
    ) -> None:
        if int(pad) != pad or pad < 1:
            raise ValueError(f"random shift pad must be a positive integer [px], got {pad!r}")
        super().__init__()
        self.pad, self.keys, self.map_key, self.cell = int(pad), pixels_keys, map_key, cell

    def forward(self, td: TensorDictBase) -> TensorDictBase:
        for n, key in enumerate(self.keys):
            x = td.get(key, None)
            if x is None:
                continue
            flat = x.reshape(-1, *x.shape[-3:])
            dy, dx = torch.randint(-self.pad, self.pad + 1, (2, flat.shape[0]), device=x.device)
            td.set(key, shift_frames(flat, dy, dx).reshape(x.shape))
            m = td.get(self.map_key, None) if n == 0 else None
            if m is not None:
                fm = m.reshape(-1, *m.shape[-2:])
                td.set(self.map_key, shift_maps(fm, dy, dx, self.cell).reshape(m.shape))
        return td

    def __repr__(self) -> str:
        return f"RandomShift(pad={self.pad})"


def corrupt_frames(x: torch.Tensor, level: float) -> torch.Tensor:
    """Class-id frames ``(N, H, W)`` uint8 corrupted at ``level`` ∈ [0, 1] the way
    :func:`aegis.envs.corruption.corrupt` corrupts one frame — each boundary pixel takes a
    random 4-neighbour's class with probability ``level``, ``level / 2`` of the 8×8 blocks
    swap confusable classes for their partners, ``level / 4`` become ``unlabeled`` — with
    torch's global generator (a training run's seed fixes it), one pass for the batch."""
    n, h, w = x.shape
    edge = torch.zeros_like(x, dtype=torch.bool)
    edge[:, :, :-1] |= x[:, :, :-1] != x[:, :, 1:]
    edge[:, :-1, :] |= x[:, :-1, :] != x[:, 1:, :]
    # random numbers for the boundary pixels and the changed blocks only (drawing one per
    # pixel of the batch costs more than the rest of the noise together)
    b, i, j = edge.nonzero(as_tuple=True)
    flip = torch.rand(b.shape, device=x.device) < level
    b, i, j = b[flip], i[flip], j[flip]
    dy, dx = _NEIGHBOURS.to(x.device)[torch.randint(0, 4, b.shape, device=x.device)].T
    out = x.clone()
    out[b, i, j] = x[b, (i + dy).clamp(0, h - 1), (j + dx).clamp(0, w - 1)]

    def blocks(share: float) -> torch.Tensor:
        bh, bw = -(-h // BLOCK), -(-w // BLOCK)
        m = torch.rand(n, bh, bw, device=x.device) < share
        return m.repeat_interleave(BLOCK, 1).repeat_interleave(BLOCK, 2)[:, :h, :w]

    sel = blocks(level / 2).nonzero(as_tuple=True)
    ids = x[sel]
    partner = _PARTNER.to(x.device)[ids.long()]
    swap = partner != ids
    out[tuple(k[swap] for k in sel)] = partner[swap]
    return out.masked_fill(blocks(level / 4), C.UNLABELED)


class ClassNoise(Transform):
    """A replay-sample transform: every frame of the stacks under ``pixels_keys`` corrupted
    by :func:`corrupt_frames` at ``level``, each sample afresh.

    Args:
        level: corruption level in (0, 1] (:class:`~aegis.envs.corruption.MaskCorruption`'s
            scale: 0.1 jitters a tenth of the boundary pixels, confuses 5 % of the blocks and
            drops 2.5 %).
        pixels_keys: the uint8 frame stacks ``(B, C, H, W)``.
    """

    def __init__(
        self,
        *,
        level: float,
        pixels_keys: tuple[NestedKey, ...] = ("pixels", ("next", "pixels")),
    ) -> None:
        if not 0.0 < level <= 1.0:
            raise ValueError(f"class-noise level must lie in (0, 1], got {level!r}")
        super().__init__()
        self.level, self.keys = float(level), pixels_keys

    def forward(self, td: TensorDictBase) -> TensorDictBase:
        for key in self.keys:
            x = td.get(key, None)
            if x is not None:
                flat = x.reshape(-1, *x.shape[-2:])
                td.set(key, corrupt_frames(flat, self.level).reshape(x.shape))
        return td

    def __repr__(self) -> str:
        return f"ClassNoise(level={self.level})"


def sample_augmentation(*, shift: int, class_noise: float) -> Compose | None:
    """The replay's sample transform for a random shift of ``shift`` px and class noise at
    ``class_noise`` (each 0 = off), as a TorchRL ``Compose``: the shift first, so the noise
    lands on the frame as the policy sees it; None when both are off."""
    parts: list[Transform] = []
    if shift:
        parts.append(RandomShift(pad=shift))
    if class_noise:
        parts.append(ClassNoise(level=class_noise))
    return Compose(*parts) if parts else None
