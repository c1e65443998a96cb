"""Painting order of vertical prisms that is right per pixel.

Every object the rasteriser draws is a vertical prism over a convex footprint. Along any
camera ray the order in which the ray meets two prisms is the order in which the ray's ground
projection meets their footprints, so a correct painter's order is a 2D question: for two
footprints that some ray from the camera's ground position meets both of, the one that ray
meets first is in front (for disjoint convex footprints this is the same for every such ray).
Those "in front of" relations between footprints in front of a camera have no cycles, and a
topological order of them paints every pixel with its nearest object.

Sorting by the distance of each object's centre is right except for pairs whose distance
ranges overlap: a long building beside the road can have its centre nearer than a car parked
in front of it. So the order starts from centre distance (far to near) and is corrected only
where it has to be: pairs whose bounding spheres' depth ranges and image boxes both overlap
are tested exactly, and only if one of them contradicts the centre order is a topological
sort run.
"""

from __future__ import annotations

import heapq
import math

import numpy as np

_TAU = 2.0 * math.pi


def _angle_range(foot: list[tuple[float, float]], cx: float, cy: float) -> tuple[float, float]:
    """Directions [rad] from ``(cx, cy)`` spanned by a convex footprint, as an interval
    around the direction to its vertex mean (so it never wraps)."""
    mx = sum(p[0] for p in foot) / len(foot) - cx
    my = sum(p[1] for p in foot) / len(foot) - cy
    base = math.atan2(my, mx)
    rel = [(math.atan2(y - cy, x - cx) - base + math.pi) % _TAU - math.pi for x, y in foot]
    return base + min(rel), base + max(rel)


def _entry(foot: list[tuple[float, float]], cx: float, cy: float, dx: float, dy: float) -> float:
    """Distance [m] along the ray ``(cx, cy) + t·(dx, dy)`` to its first footprint edge."""
    best = math.inf
    n = len(foot)
    for i in range(n):
        px, py = foot[i]
        qx, qy = foot[(i + 1) % n]
        ex, ey = qx - px, qy - py
        den = dx * ey - dy * ex
        if abs(den) < 1e-12:
            continue  # parallel or a repeated (padding) vertex
        wx, wy = px - cx, py - cy
        t = (wx * ey - wy * ex) / den
        u = (wx * dy - wy * dx) / den
        if 0.0 <= u <= 1.0 and 0.0 < t < best:
            best = t
    return best


def in_front(
    a: list[tuple[float, float]], b: list[tuple[float, float]], cx: float, cy: float
) -> bool | None:
    """Whether footprint ``a`` is in front of ``b`` seen from ``(cx, cy)``; None when no ray
    meets both (then either order is right)."""
    a0, a1 = _angle_range(a, cx, cy)
    b0, b1 = _angle_range(b, cx, cy)
    shift = round(((b0 + b1) - (a0 + a1)) / (2.0 * _TAU)) * _TAU
    b0, b1 = b0 - shift, b1 - shift
    lo, hi = max(a0, b0), min(a1, b1)
    if hi <= lo:
        return None
    th = 0.5 * (lo + hi)
    dx, dy = math.cos(th), math.sin(th)
    ta, tb = _entry(a, cx, cy, dx, dy), _entry(b, cx, cy, dx, dy)
    if math.isinf(ta) or math.isinf(tb) or ta == tb:
        return None
    return ta < tb


def depth_order(rec: np.ndarray, foot: np.ndarray, box: np.ndarray, c: np.ndarray) -> list[int]:
    """Far-to-near painting order of ``m`` objects seen from camera centre ``c`` [m].

    Args:
        rec: object records ``(≥5, m)``: bounding-sphere centre (x, y, z) [m], 1, radius [m].
        foot: footprints ``(2, K, m)`` [m] (padded by repeating a vertex).
        box: image boxes ``(4, m)``: u0, v0, u1, v1 [px].
        c: camera centre ``(3,)`` [m].
    """
    m = rec.shape[1]
    d = np.sqrt(np.add.reduce((rec[:3] - c[:3, None]) ** 2, axis=0))
    order = (-d).argsort(kind="stable")
    if m < 2:
        return order.tolist()
    r = rec[4]
    lo, hi = d - r, d + r
    maybe = (lo[:, None] < hi[None]) & (lo[None] < hi[:, None])
    maybe &= (box[0][:, None] <= box[2][None]) & (box[0][None] <= box[2][:, None])
    maybe &= (box[1][:, None] <= box[3][None]) & (box[1][None] <= box[3][:, None])
    ii, jj = np.triu(maybe, 1).nonzero()
    if ii.size == 0:
        return order.tolist()
    rank = np.empty(m, np.int64)
    rank[order] = np.arange(m)
    cx, cy = float(c[0]), float(c[1])
    fp = foot.transpose(2, 1, 0).tolist()  # (m, K, 2)
    behind: list[tuple[int, int]] = []  # (painted first, painted later)
    for i, j in zip(ii.tolist(), jj.tolist(), strict=True):
        f = in_front(fp[i], fp[j], cx, cy)
        if f is not None:
            behind.append((j, i) if f else (i, j))
    if all(rank[b] < rank[f] for b, f in behind):
        return order.tolist()
    return _topological(rank.tolist(), behind)


def _topological(rank: list[int], behind: list[tuple[int, int]]) -> list[int]:
    """Kahn's algorithm on the ``behind`` edges, ties (and any cycle, from overlapping
    footprints) broken by ``rank``, the centre-distance order."""
    n = len(rank)
    succ: list[list[int]] = [[] for _ in range(n)]
    indeg = [0] * n
    for b, f in behind:
        succ[b].append(f)
        indeg[f] += 1
    ready = [(rank[v], v) for v in range(n) if indeg[v] == 0]
    heapq.heapify(ready)
    done = [False] * n
    out: list[int] = []
    while len(out) < n:
        if not ready:  # a cycle: paint its farthest member first
            v = min((rank[v], v) for v in range(n) if not done[v])[1]
            indeg[v] = 0
            heapq.heappush(ready, (rank[v], v))
        _, v = heapq.heappop(ready)
        if done[v]:
            continue
        done[v] = True
        out.append(v)
        for w in succ[v]:
            indeg[w] -= 1
            if indeg[w] == 0 and not done[w]:
                heapq.heappush(ready, (rank[w], w))
    return out
