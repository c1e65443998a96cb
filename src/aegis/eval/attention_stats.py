"""What a policy's machine attention looks at, per frame, on the policy's token grid.

- :func:`similarity`: CC, KL (human ‖ machine), SIM and NSS of the machine attention against
  the learned human attention (:mod:`aegis.attention.metrics`, the MIT definitions). NSS needs
  a binary fixation map; the learned human attention is a map, so its "fixations" are the
  cells at ≥ half its maximum.
- :func:`spatial_entropy`: the paper's spatial entropy — the map summed over a 4×4 partition
  of the image, Shannon entropy of those 16 shares divided by ``log 16`` (1 = spread evenly,
  0 = all in one block).
- :func:`focus_ratios`: the paper's "ratio of focus categories" — the map min-max normalised,
  the cells ≥ 0.1 kept as a mask, and the share of each semantic class inside that mask.
- :func:`token_classes`: each token cell's class composition, from the newest frame.
"""

from __future__ import annotations

import math

import torch

from aegis.attention import metrics as M
from aegis.attention.tokens import TOKEN_OFFSET, TOKEN_STRIDE
from aegis.envs.classes import CLASS_NAMES, NUM_CLASSES

FIXATION_LEVEL = 0.5  # human-map cells at ≥ this share of the map's maximum count as fixated
FOCUS_THRESHOLD = 0.1  # the paper's threshold on the min-max normalised attention
ENTROPY_BLOCKS = 4  # the paper's 4×4 partition


def similarity(machine: torch.Tensor, human: torch.Tensor) -> dict[str, torch.Tensor]:
    """Per-frame ``cc``, ``kl``, ``sim``, ``nss`` of ``machine`` against ``human``, both
    ``(T, gh, gw)``; KL is KL(human ‖ machine) [nats], as the guidance loss uses it."""
    fixations = human >= FIXATION_LEVEL * human.amax((-2, -1), keepdim=True)
    return {
        "cc": M.cc(machine, human),
        "kl": M.kl(machine, human),
        "sim": M.sim(machine, human),
        "nss": M.nss(machine, fixations),
    }


def spatial_entropy(maps: torch.Tensor, blocks: int = ENTROPY_BLOCKS) -> torch.Tensor:
    """Normalised Shannon entropy of ``maps`` ``(T, H, W)`` over a ``blocks × blocks``
    partition (each block the cells whose centre falls in it) → ``(T,)`` in [0, 1]."""
    t, h, w = maps.shape
    rows = (torch.arange(h) * blocks) // h
    cols = (torch.arange(w) * blocks) // w
    block = (rows[:, None] * blocks + cols[None, :]).reshape(-1)
    mass = torch.zeros(t, blocks * blocks, dtype=torch.float64)
    mass.index_add_(1, block, maps.reshape(t, -1).double())
    p = mass / mass.sum(-1, keepdim=True).clamp_min(1e-12)
    ent = -(p * torch.log(p.clamp_min(1e-300))).sum(-1)
    return ent / math.log(blocks * blocks)


def token_classes(pixels: torch.Tensor, grid: tuple[int, int], *, n_cameras: int) -> torch.Tensor:
    """Class composition of each token cell: ``pixels`` ``(T, n_cameras, H, W)`` class ids of
    the newest frame → ``(T, NUM_CLASSES, gh, gw)`` shares (each cell sums to 1). Token
    (i, j)'s cell is the 4×4 block at rows ``7 + 4i``, columns ``7 + 4j`` of the cameras side
    by side (:func:`aegis.attention.tokens.token_cells`)."""
    t, n, h, w = pixels.shape
    if n != n_cameras:
        raise ValueError(f"expected {n_cameras} cameras, got pixels of shape {tuple(pixels.shape)}")
    side = pixels.permute(0, 2, 1, 3).reshape(t, h, n * w).long()
    gh, gw = grid
    side = side[:, TOKEN_OFFSET : TOKEN_OFFSET + TOKEN_STRIDE * gh]
    side = side[:, :, TOKEN_OFFSET : TOKEN_OFFSET + TOKEN_STRIDE * gw]
    onehot = torch.nn.functional.one_hot(side, NUM_CLASSES).permute(0, 3, 1, 2).float()
    return torch.nn.functional.avg_pool2d(onehot, TOKEN_STRIDE)


def focus_mask(maps: torch.Tensor, threshold: float = FOCUS_THRESHOLD) -> torch.Tensor:
    """Cells of ``maps`` ``(T, gh, gw)`` at ≥ ``threshold`` after per-map min-max scaling."""
    lo = maps.amin((-2, -1), keepdim=True)
    hi = maps.amax((-2, -1), keepdim=True)
    return (maps - lo) >= threshold * (hi - lo).clamp_min(1e-12)


def focus_ratios(maps: torch.Tensor, classes: torch.Tensor) -> torch.Tensor:
    """Per-frame share of each class inside the focus mask: ``maps`` ``(T, gh, gw)``,
    ``classes`` ``(T, NUM_CLASSES, gh, gw)`` from :func:`token_classes` → ``(T, NUM_CLASSES)``
    (rows sum to 1)."""
    mask = focus_mask(maps).unsqueeze(1).float()
    inside = (classes * mask).sum((-2, -1))
    return inside / mask.sum((-2, -1)).clamp_min(1.0)


def named_ratios(ratios: torch.Tensor, *, min_share: float = 0.0) -> dict[str, float]:
    """``{class name: mean share}`` of ``(T, NUM_CLASSES)`` ratios, classes above
    ``min_share``, largest first."""
    mean = ratios.double().mean(0)
    pairs = [(CLASS_NAMES[i], float(mean[i])) for i in range(NUM_CLASSES)]
    return dict(sorted(((k, v) for k, v in pairs if v > min_share), key=lambda kv: -kv[1]))
