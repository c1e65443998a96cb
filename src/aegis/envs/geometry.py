"""Planar geometry: oriented boxes, separating-axis overlap tests and polyline paths.

All coordinates are world metres [m], angles radians counter-clockwise from +x.
"""

from __future__ import annotations

import bisect
import math
from collections.abc import Iterable
from dataclasses import dataclass

import numpy as np

#: points × segments up to which :meth:`Path.project` runs in Python floats (below this a
#: dozen array operations cost more than the arithmetic they vectorise)
_SCALAR_WORK = 24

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
        object.__setattr__(self, "points", pts)
        a, ab = pts[:-1], np.diff(pts, axis=0)
        seg_len2 = np.maximum((ab**2).sum(axis=1), 1e-12)
        object.__setattr__(self, "_a", a)
        object.__setattr__(self, "_ab", ab)
        object.__setattr__(self, "_len2", seg_len2)
        object.__setattr__(self, "_seg", np.sqrt(seg_len2))
        object.__setattr__(self, "cumlen", np.concatenate([[0.0], np.cumsum(np.sqrt(seg_len2))]))
        object.__setattr__(self, "_cum_list", self.cumlen.tolist())
        object.__setattr__(self, "_pts_list", pts.tolist())
        object.__setattr__(self, "_headings", np.arctan2(ab[:, 1], ab[:, 0]).tolist())
        for name in ("_a", "_ab", "_len2", "_seg"):  # lists for the scalar search
            object.__setattr__(self, f"{name}_list", getattr(self, name).tolist())
        object.__setattr__(self, "_corridors", {})
        # complex form for the vectorised projection: segment starts, directions, and
        # conj(direction) / |direction|² (so the projection parameter is one product)
        object.__setattr__(self, "_ca", a[:, 0] + 1j * a[:, 1])
        object.__setattr__(self, "_cab", ab[:, 0] + 1j * ab[:, 1])
        object.__setattr__(self, "_cabn", (ab[:, 0] - 1j * ab[:, 1]) / seg_len2)

    @property
    def length(self) -> float:
        return float(self.cumlen[-1])

    def project(self, xy: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Arc length ``s`` [m] and signed lateral offset ``d`` [m, left positive] of points."""
        xy = np.ascontiguousarray(xy, dtype=np.float64).reshape(-1, 2)
        if xy.shape[0] * len(self._a_list) <= _SCALAR_WORK:
            return self._project_floats(xy)
        return self._project_arrays(xy)

    def _project_floats(self, xy: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """:meth:`project` in Python floats (faster for a point or two on a short path)."""
        cl, seg, every = self._cum_list, self._seg_list, range(len(self._a_list))
        s_out, d_out = [], []
        for px, py in xy.tolist():
            d2, j, t, cross = self._nearest_segment(px, py, every)
            s_out.append(cl[j] + t * seg[j])
            d_out.append(math.copysign(math.sqrt(d2), cross))
        return np.array(s_out), np.array(d_out)

    def _nearest_segment(
        self, px: float, py: float, segments: Iterable[int]
    ) -> tuple[float, int, float, float]:
        """Of ``segments`` (indices, tried in order; the first of equals wins), the one
        nearest to the point ``(px, py)`` [m]: squared distance [m²], index, parameter of
        the nearest point in [0, 1] and the cross product direction × offset (> 0: the point
        is left of it); ``(inf, -1, 0, 0)`` for no segments."""
        a, ab, len2 = self._a_list, self._ab_list, self._len2_list
        best, bj, bt, cross = math.inf, -1, 0.0, 0.0
        for j in segments:
            ax, ay = a[j]
            bx, by = ab[j]
            wx, wy = px - ax, py - ay
            t = min(max((wx * bx + wy * by) / len2[j], 0.0), 1.0)
            ex, ey = wx - t * bx, wy - t * by
            d2 = ex * ex + ey * ey
            if d2 < best:
                best, bj, bt, cross = d2, j, t, bx * wy - by * wx
        return best, bj, bt, cross

    def _project_arrays(self, xy: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """:meth:`project` as array operations on ``(P, 2)`` float64 points."""
        w = xy.view(np.complex128) - self._ca  # (P, S) offsets from the segment starts
        t = (w * self._cabn).real
        np.maximum(t, 0.0, out=t)
        np.minimum(t, 1.0, out=t)
        e = w - t * self._cab  # offsets from the nearest point of each segment
        dist = np.abs(e)
        k = dist.argmin(axis=1)
        r = np.arange(xy.shape[0])
        s = self.cumlen[k] + t[r, k] * self._seg[k]
        # left of the direction when Im(conj(direction) · offset) > 0
        cross = (self._cab[k].conj() * w[r, k]).imag
        return s, np.copysign(dist[r, k], cross)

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
        np.maximum(ij, 0, out=ij)
        np.minimum(ij, top, out=ij)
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

    def project_near(self, xy: np.ndarray, s_hint: float, *, window: float = 15.0) -> float:
        """Arc length [m] of one point, searching segments within ``window`` of ``s_hint``
        (pure Python on lists: for one point this beats the vectorised search)."""
        cl, seg = self._cum_list, self._seg_list
        n = len(seg)
        k = max(bisect.bisect_left(cl, s_hint) - 1, 0)
        # the segments within the window, walking backwards and then forwards from the hint
        near: list[int] = []
        for j, step in ((k - 1, -1), (k, 1)):
            while 0 <= j < n and abs(cl[j] - s_hint) <= window + seg[j]:
                near.append(j)
                j += step
        _, j, t, _ = self._nearest_segment(float(xy[0]), float(xy[1]), near)
        return s_hint if j < 0 else cl[j] + t * seg[j]

    def point_at(self, s: float | np.ndarray) -> np.ndarray:
        """Point(s) at arc length ``s`` [m] (clamped to the path)."""
        cl = self.cumlen
        if isinstance(s, float | int):
            return self._point_at_float(min(max(float(s), 0.0), float(cl[-1])))
        s = np.clip(np.asarray(s, dtype=np.float64), 0.0, cl[-1])
        x = np.interp(s, cl, self.points[:, 0])
        y = np.interp(s, cl, self.points[:, 1])
        return np.stack([x, y], axis=-1)

    def _point_at_float(self, s: float) -> np.ndarray:
        """:meth:`point_at` of one arc length in ``[0, length]``, in Python floats with
        ``np.interp``'s arithmetic (the same result, bit for bit, without its array
        overhead: scripted pedestrians call this every step)."""
        cl, pts = self._cum_list, self._pts_list
        j = bisect.bisect_right(cl, s) - 1
        if j >= len(cl) - 1 or cl[j] == s:
            return np.array(pts[j])
        (x0, y0), (x1, y1) = pts[j], pts[j + 1]
        dx = cl[j + 1] - cl[j]
        return np.array(((x1 - x0) / dx * (s - cl[j]) + x0, (y1 - y0) / dx * (s - cl[j]) + y0))

    def heading_at(self, s: float) -> float:
        """Tangent heading [rad] at arc length ``s`` [m]."""
        k = bisect.bisect_right(self._cum_list, float(s)) - 1
        return self._headings[min(max(k, 0), len(self._headings) - 1)]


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
