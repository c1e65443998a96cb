"""Planar geometry: oriented boxes, separating-axis overlap tests and polyline paths.

All coordinates are world metres [m], angles radians counter-clockwise from +x.
"""

from __future__ import annotations

import bisect
import math
from dataclasses import dataclass

import numpy as np

#: box corners, counter-clockwise from front-right: signs along the heading (front +) and
#: across it (left +)
CORNER_ALONG = np.array([1.0, -1.0, -1.0, 1.0])
CORNER_ACROSS = np.array([-1.0, -1.0, 1.0, 1.0])


def box_corners(
    xy: np.ndarray, yaw: np.ndarray, length: np.ndarray, width: np.ndarray
) -> np.ndarray:
    """Corners of oriented boxes, counter-clockwise.

    Args:
        xy: centres ``(N, 2)`` [m].
        yaw: headings ``(N,)`` [rad].
        length: extents along the heading ``(N,)`` [m].
        width: extents across the heading ``(N,)`` [m].

    Returns:
        ``(N, 4, 2)`` corner coordinates [m].
    """
    # complex form: centre + e^{i·yaw} · (along + i·across), viewed back as (x, y) pairs
    z = np.ascontiguousarray(xy, dtype=np.float64).reshape(-1, 2).view(np.complex128)
    c = z + np.exp(1j * np.asarray(yaw))[:, None] * corner_offsets(length, width)
    return c.view(np.float64).reshape(-1, 4, 2)


def corner_offsets(length: np.ndarray | float, width: np.ndarray | float) -> np.ndarray:
    """Box corners relative to the centre with the heading along +real, as complex numbers
    ``(..., 4)`` [m], in :func:`box_corners`' order."""
    along = (0.5 * np.asarray(length))[..., None] * CORNER_ALONG
    return along + (0.5j * np.asarray(width))[..., None] * CORNER_ACROSS


def bound_radius(
    length: np.ndarray | float, width: np.ndarray | float, height: np.ndarray | float
) -> np.ndarray:
    """Radius [m] of a box's bounding sphere (centre at half height)."""
    return 0.5 * np.sqrt(np.square(length) + np.square(width) + np.square(height))


def foot_radius(length: np.ndarray | float, width: np.ndarray | float) -> np.ndarray:
    """Radius [m] of a box footprint's circumscribed circle."""
    return 0.5 * np.hypot(length, width)


def oriented_boxes_overlap(
    a: tuple[float, float, float, float, float], b: tuple[float, float, float, float, float]
) -> bool:
    """Separating-axis test of two oriented boxes ``(x, y, yaw, length, width)`` (centre
    [m], heading [rad], extents along and across it [m]): True where the footprints
    intersect, touching included. Python floats: the env tests the one or two boxes its
    broad phase leaves per step, where this is ~6× faster than arrays."""
    ax, ay, ayaw, al, aw = a
    bx, by, byaw, bl, bw = b
    ca, sa, cb, sb = math.cos(ayaw), math.sin(ayaw), math.cos(byaw), math.sin(byaw)
    dx, dy = bx - ax, by - ay
    hal, haw, hbl, hbw = 0.5 * al, 0.5 * aw, 0.5 * bl, 0.5 * bw
    # candidate axes: each box's heading and its normal; on an axis u a box of half extents
    # (l, w) spans its centre ± l·|u·heading| + w·|u·normal|
    for ux, uy in ((ca, sa), (-sa, ca), (cb, sb), (-sb, cb)):
        ra = hal * abs(ux * ca + uy * sa) + haw * abs(uy * ca - ux * sa)
        rb = hbl * abs(ux * cb + uy * sb) + hbw * abs(uy * cb - ux * sb)
        if abs(dx * ux + dy * uy) > ra + rb:
            return False
    return True


@dataclass(frozen=True)
class Path:
    """A polyline with arc-length parametrisation (the ego's route centre line)."""

    points: np.ndarray  # (P, 2) [m]

    def __post_init__(self) -> None:
        pts = np.asarray(self.points, dtype=np.float64)
        if pts.ndim != 2 or pts.shape[0] < 2 or pts.shape[1] != 2:
            raise ValueError(f"Path needs (P>=2, 2) points, got shape {pts.shape!r}")
        keep = np.concatenate([[True], np.linalg.norm(np.diff(pts, axis=0), axis=1) > 1e-6])
        pts = pts[keep]
        ab = np.diff(pts, axis=0)
        seg = np.linalg.norm(ab, axis=1)
        object.__setattr__(self, "points", pts)
        object.__setattr__(self, "_ab", ab)  # segment vectors [m]
        object.__setattr__(self, "_len2", np.maximum(seg**2, 1e-12))
        object.__setattr__(self, "_seg", seg)
        object.__setattr__(self, "cumlen", np.concatenate([[0.0], np.cumsum(seg)]))
        object.__setattr__(self, "_headings", np.arctan2(ab[:, 1], ab[:, 0]))
        object.__setattr__(self, "_corridors", {})

    @property
    def length(self) -> float:
        return float(self.cumlen[-1])

    def project(self, xy: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Arc length ``s`` [m] and signed lateral offset ``d`` [m, left positive] of points
        ``(..., 2)``, to the nearest point of the path (the first of equally near ones)."""
        xy = np.asarray(xy, dtype=np.float64).reshape(-1, 2)
        return self._project(xy, 0, len(self._seg))

    def _project(self, xy: np.ndarray, j0: int, j1: int) -> tuple[np.ndarray, np.ndarray]:
        """:meth:`project` onto the segments ``j0 … j1 − 1``."""
        a, ab = self.points[j0:j1], self._ab[j0:j1]
        w = xy[:, None, :] - a[None]  # (P, S, 2) offsets from the segment starts
        t = np.clip((w * ab).sum(axis=2) / self._len2[j0:j1], 0.0, 1.0)
        e = w - t[..., None] * ab  # offsets from each segment's nearest point
        dist2 = (e * e).sum(axis=2)
        k = dist2.argmin(axis=1)
        r = np.arange(len(xy))
        s = self.cumlen[j0 + k] + t[r, k] * self._seg[j0 + k]
        # left of the direction when direction × offset > 0
        cross = ab[k, 0] * w[r, k, 1] - ab[k, 1] * w[r, k, 0]
        return s, np.copysign(np.sqrt(dist2[r, k]), cross)

    def project_near(self, xy: np.ndarray, s_hint: float, *, window: float = 15.0) -> float:
        """Arc length [m] of one point, projected onto the segments within ``window`` [m]
        of ``s_hint`` (a moving point's previous arc length: the path may pass near itself
        elsewhere)."""
        cl = self.cumlen
        j0 = max(int(np.searchsorted(cl, s_hint - window, side="right")) - 1, 0)
        j1 = min(int(np.searchsorted(cl, s_hint + window, side="left")) + 1, len(self._seg))
        s, _ = self._project(np.asarray(xy, dtype=np.float64).reshape(1, 2), j0, max(j1, j0 + 1))
        return float(s[0])

    def maybe_within(self, xy: np.ndarray, radius: float) -> np.ndarray:
        """Conservative broad phase for :meth:`project`: ``(P,)`` bool, False only where a
        point is certainly farther than ``radius`` [m] from the path (True: it may be
        nearer). One look-up in a 0.25 m raster of the path drawn ``radius`` plus two
        cells wide on each side, made on first use per radius."""
        grid = self._corridors.get(radius)
        if grid is None:
            grid = self._corridors[radius] = self._corridor(float(radius))
        inside, lo, inv_res, top, strides = grid
        ij = ((np.asarray(xy, dtype=np.float64) - lo) * inv_res).astype(np.intp)
        # points off the raster go to its border cells, which the margin leaves empty
        ij = np.clip(ij, 0, top)
        return inside[ij.reshape(-1, 2) @ strides]

    def _corridor(self, radius: float, res: float = 0.25) -> tuple[np.ndarray, ...]:
        import cv2

        lo = self.points.min(axis=0) - radius - 2.0
        w, h = np.ceil((self.points.max(axis=0) + radius + 2.0 - lo) / res).astype(int) + 1
        img = np.zeros((h, w), np.uint8)
        # cell (i, j) covers [lo + (i, j)·res, +res): its centre is at +res/2; two cells of
        # margin cover any point of a cell whose centre is within the drawn width
        pts = np.round(((self.points - lo) / res - 0.5) * 16).astype(np.int32)
        thick = 2 * int(np.ceil(radius / res + 2.0)) + 1
        cv2.polylines(img, [pts], False, 1, thickness=thick, lineType=cv2.LINE_8, shift=4)
        # flat cell index of (column, row) = column + row · width
        return img.ravel() > 0, lo, 1.0 / res, np.array([w - 1, h - 1]), np.array([1, w])

    def point_at(self, s: float | np.ndarray) -> np.ndarray:
        """Point(s) ``(..., 2)`` [m] at arc length ``s`` [m] (clamped to the path)."""
        s = np.clip(np.asarray(s, dtype=np.float64), 0.0, self.cumlen[-1])
        x = np.interp(s, self.cumlen, self.points[:, 0])
        y = np.interp(s, self.cumlen, self.points[:, 1])
        return np.stack([x, y], axis=-1)

    def heading_at(self, s: float) -> float:
        """Tangent heading [rad] at arc length ``s`` [m]."""
        k = bisect.bisect_right(self.cumlen, float(s)) - 1
        return float(self._headings[min(max(k, 0), len(self._headings) - 1)])


def polyline_intersection(p: np.ndarray, q: np.ndarray) -> np.ndarray | None:
    """First intersection point of polyline ``p`` with polyline ``q`` (walking along ``p``)."""
    p = np.asarray(p, dtype=np.float64)
    q = np.asarray(q, dtype=np.float64)
    for i in range(len(p) - 1):
        a, r = p[i], p[i + 1] - p[i]
        c, s = q[:-1], q[1:] - q[:-1]
        denom = r[0] * s[:, 1] - r[1] * s[:, 0]
        ok = np.abs(denom) > 1e-12
        diff = c - a
        with np.errstate(divide="ignore", invalid="ignore"):
            t = (diff[:, 0] * s[:, 1] - diff[:, 1] * s[:, 0]) / denom
            u = (diff[:, 0] * r[1] - diff[:, 1] * r[0]) / denom
        hit = ok & (t >= 0) & (t <= 1) & (u >= 0) & (u <= 1)
        if hit.any():
            j = np.flatnonzero(hit)
            tj = t[j].min()
            return a + tj * r
    return None
