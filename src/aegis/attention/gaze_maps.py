"""Ground-truth attention maps from gaze points (paper §Human attention network).

The map of frame ``t`` sums 2D Gaussians at the gaze points of frames ``t-9 … t`` (same
episode, same camera, valid samples), each with σ = one visual degree in pixels derived
from the camera's field of view; it is scaled to a maximum of 1 (the BCE target). The same
points form the binary fixation map used by NSS, IG and AUC.
"""

from __future__ import annotations

import torch

from aegis.envs.camera import CameraSpec

HISTORY = 10


def sigma_px(width: int = 128, height: int = 72, hfov: float = 90.0) -> float:
    """One visual degree in pixels for a camera of this size and FOV [px]."""
    return CameraSpec(width=width, height=height, hfov=hfov).pixels_per_degree()


def window_points(data, idx: torch.Tensor, history: int = HISTORY) -> tuple[torch.Tensor, ...]:
    """Gaze points ``(B, history, 2)`` (normalised) and their validity for rows ``idx``."""
    rows = idx[:, None] - torch.arange(history)[None]
    ok = rows >= 0
    rows = rows.clamp_min(0)
    ok &= data["episode"][rows] == data["episode"][idx][:, None]
    ok &= data["camera"][rows] == data["camera"][idx][:, None]
    ok &= data["gaze_valid"][rows]
    return data["gaze"][rows], ok


def gaze_maps(
    points: torch.Tensor,
    valid: torch.Tensor,
    *,
    height: int = 72,
    width: int = 128,
    sigma: float | None = None,
) -> tuple[torch.Tensor, torch.Tensor]:
    """Continuous maps ``(B, H, W)`` in [0, 1] and binary fixation maps from gaze points.

    Args:
        points: ``(B, K, 2)`` gaze (x, y) normalised to [0, 1].
        valid: ``(B, K)`` bool.
        sigma: Gaussian σ [px]; default one visual degree at 90° FOV.
    """
    sigma = sigma_px(width, height) if sigma is None else sigma
    px = points[..., 0] * (width - 1)
    py = points[..., 1] * (height - 1)
    ys = torch.arange(height, dtype=torch.float32)[None, None, :, None]
    xs = torch.arange(width, dtype=torch.float32)[None, None, None, :]
    d2 = (xs - px[..., None, None]) ** 2 + (ys - py[..., None, None]) ** 2
    g = torch.exp(-d2 / (2 * sigma**2)) * valid[..., None, None]
    m = g.sum(1)
    m = m / m.amax(dim=(-1, -2), keepdim=True).clamp_min(1e-8)
    fix = torch.zeros(points.shape[0], height, width)
    b = torch.arange(points.shape[0])[:, None].expand_as(px)
    xi, yi = px.round().long().clamp(0, width - 1), py.round().long().clamp(0, height - 1)
    fix[b[valid], yi[valid], xi[valid]] = 1.0
    return m, fix


def centred_gaussian(height: int = 72, width: int = 128, *, frac: float = 0.25) -> torch.Tensor:
    """The centre-bias baseline: a Gaussian at the image centre, σ = ``frac`` × size."""
    ys = torch.arange(height, dtype=torch.float32)[:, None]
    xs = torch.arange(width, dtype=torch.float32)[None, :]
    g = torch.exp(
        -((xs - (width - 1) / 2) ** 2) / (2 * (frac * width) ** 2)
        - ((ys - (height - 1) / 2) ** 2) / (2 * (frac * height) ** 2)
    )
    return g / g.max()
