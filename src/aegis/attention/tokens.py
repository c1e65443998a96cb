"""The policy's token grid on its camera frame: shared by the human-attention target
(:mod:`aegis.attention.transform`), the policy's encoder (:mod:`aegis.models.policy`, built to
this geometry) and the attention statistics of :mod:`aegis.eval`.

The encoder is an unpadded conv(k6) → pool(2) → conv(k6) → pool(2) CNN: token ``(i, j)`` is
centred on pixel ``(4i + 9, 4j + 9)`` of its input and tokens tile it in 4-pixel steps, so
token ``(i, j)``'s cell is ``[4i + 7, 4i + 11) × [4j + 7, 4j + 11)`` [px].
"""

from __future__ import annotations

import torch

from aegis.envs.camera import POLICY_SIZE

#: a token's cell side [px] and the first cell's offset from the frame's corner [px]
TOKEN_STRIDE, TOKEN_OFFSET = 4, 7


def grid_shape(
    height: int = POLICY_SIZE[0], width: int = POLICY_SIZE[1], n_cameras: int = 1
) -> tuple[int, int]:
    """Token grid ``(rows, columns)`` of the encoder for an image of ``height`` ×
    ``n_cameras·width`` [px] (cameras side by side)."""
    h, w = height, width * n_cameras
    for _ in range(2):
        h, w = (h - 5) // 2, (w - 5) // 2
    return h, w


def token_cells(
    maps: torch.Tensor, grid: tuple[int, int], height: int = POLICY_SIZE[0]
) -> torch.Tensor:
    """Average maps ``(B, 1, H', W')`` of a ``height``-row encoder input over each token's
    cell: the maps are resampled to the encoder's pixel grid (``height`` × ``height·W'/H'``),
    cropped to the tokens' cells and 4×4-averaged → ``(B, 1, *grid)``. Map mass outside every
    token's cell (the outer 7 px) is dropped."""
    h, w = height, round(height * maps.shape[-1] / maps.shape[-2])
    gh, gw = grid
    r0, c0 = TOKEN_OFFSET, TOKEN_OFFSET
    if r0 + TOKEN_STRIDE * gh > h or c0 + TOKEN_STRIDE * gw > w:
        raise ValueError(f"grid {grid!r} does not fit an encoder input of {h}×{w} px")
    x = torch.nn.functional.interpolate(maps, size=(h, w), mode="area")
    x = x[..., r0 : r0 + TOKEN_STRIDE * gh, c0 : c0 + TOKEN_STRIDE * gw]
    return torch.nn.functional.avg_pool2d(x, TOKEN_STRIDE)
