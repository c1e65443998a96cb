"""Painting order of vertical prisms that is right per pixel.

Every object the rasteriser draws is a vertical prism over a convex footprint. Along any
camera ray the order in which the ray meets two prisms is the order in which the ray's ground
projection meets their footprints, so a correct painter's order is a 2D question. Two
disjoint convex footprints have a separating line; a camera on one footprint's side of it
sees that one in front wherever the two overlap, and a camera inside the gap between them
sees no ray that meets both. These "in front of" relations have no cycles for footprints in
front of a camera, and a topological order of them paints each pixel with its nearest object.

Sorting by the distance of each object's centre is right except for pairs whose depth ranges
overlap: a long building beside the road can have its centre nearer than a car parked in
front of it. So the order starts from centre distance (far to near) and is corrected only
where it has to be: pairs whose bounding spheres' depth ranges and image boxes both overlap
are decided exactly — by separating lines computed once for the town's static prisms, by
casting one ray through both for pairs with an actor (or static footprints that overlap) —
and only if one of them contradicts the centre order is a topological sort run.
"""

from __future__ import annotations

import heapq
import math

import numpy as np

_TAU = 2.0 * math.pi


def separating_lines(foot: np.ndarray) -> np.ndarray:
    """Separating lines of every pair of convex footprints ``(N, K, 2)`` [m].

    Returns ``(N, N, 4)``: for pair ``(i, j)`` a unit normal ``n`` and ``(hi, lo)`` with
    ``n·x ≤ hi`` on footprint ``i`` and ``n·x ≥ lo`` on footprint ``j`` (``hi < lo``), the
    normal taken from the footprints' own edges; NaN where they overlap (no such line).
    """
    n, k = foot.shape[:2]
    edges = np.roll(foot, -1, axis=1) - foot  # (N, K, 2)
    length = np.linalg.norm(edges, axis=2, keepdims=True)
    normals = np.where(length > 1e-9, edges[..., ::-1] * [1.0, -1.0] / np.maximum(length, 1e-9), 0)
    valid = (length[..., 0] > 1e-9).reshape(n, k)
    out = np.full((n, n, 4), np.nan)
    for i in range(n):
        axes = np.concatenate([np.broadcast_to(normals[i], (n, k, 2)), normals], axis=1)
        ok = np.concatenate([np.broadcast_to(valid[i], (n, k)), valid], axis=1)  # (N, 2K)
        pi = np.einsum("jad,vd->jav", axes, foot[i])  # (N, 2K, K)
        pj = np.einsum("jad,jvd->jav", axes, foot)
        hi_i, lo_i = pi.max(axis=2), pi.min(axis=2)
        hi_j, lo_j = pj.max(axis=2), pj.min(axis=2)
        up = ok & (hi_i < lo_j - 1e-9)  # i below j along the axis
        down = ok & (hi_j < lo_i - 1e-9)  # i above j: flip the axis
        sep = up | down
        found = sep.any(axis=1)
        a = np.argmax(sep, axis=1)
        jj = np.arange(n)
        sgn = np.where(up[jj, a], 1.0, -1.0)
        nrm = axes[jj, a] * sgn[:, None]
        hi = np.where(sgn > 0, hi_i[jj, a], -lo_i[jj, a])
        lo = np.where(sgn > 0, lo_j[jj, a], -hi_j[jj, a])
        row = np.concatenate([nrm, hi[:, None], lo[:, None]], axis=1)
        out[i, found] = row[found]
    return out


def _angle_range(foot: list[list[float]], cx: float, cy: float) -> tuple[float, float]:
    """Directions [rad] from ``(cx, cy)`` spanned by a convex footprint ``[[x…], [y…]]``, as
    an interval around the direction to its vertex mean (so it never wraps)."""
    xs, ys = foot
    base = math.atan2(sum(ys) / len(ys) - cy, sum(xs) / len(xs) - cx)
    rel = [
        (math.atan2(y - cy, x - cx) - base + math.pi) % _TAU - math.pi
        for x, y in zip(xs, ys, strict=True)
    ]
    return base + min(rel), base + max(rel)


def _entry(foot: list[list[float]], cx: float, cy: float, dx: float, dy: float) -> float:
    """Distance [m] along the ray ``(cx, cy) + t·(dx, dy)`` to its first footprint edge
    (inf where it misses)."""
    xs, ys = foot
    best = math.inf
    n = len(xs)
    for i in range(n):
        px, py = xs[i], ys[i]
        ex, ey = xs[(i + 1) % n] - px, ys[(i + 1) % n] - py
        den = dx * ey - dy * ex
        if abs(den) < 1e-12:
            continue  # parallel, or a repeated (padding) vertex
        wx, wy = px - cx, py - cy
        t = (wx * ey - wy * ex) / den
        u = (wx * dy - wy * dx) / den
        if 0.0 <= u <= 1.0 and 0.0 < t < best:
            best = t
    return best


def ray_in_front(a: list[list[float]], b: list[list[float]], cx: float, cy: float) -> int:
    """+1 if footprint ``a`` is in front of ``b`` seen from ``(cx, cy)``, −1 if ``b`` is, 0
    if no ray meets both. Casts the ray through the middle of the directions both span.
    (Python floats: the pairs that need it are one or two a frame.)"""
    a0, a1 = _angle_range(a, cx, cy)
    b0, b1 = _angle_range(b, cx, cy)
    shift = round(((b0 + b1) - (a0 + a1)) / (2.0 * _TAU)) * _TAU
    lo, hi = max(a0, b0 - shift), min(a1, b1 - shift)
    if hi <= lo:
        return 0
    th = 0.5 * (lo + hi)
    dx, dy = math.cos(th), math.sin(th)
    ta, tb = _entry(a, cx, cy, dx, dy), _entry(b, cx, cy, dx, dy)
    if math.isinf(ta) or math.isinf(tb) or ta == tb:
        return 0
    return 1 if ta < tb else -1


class DepthOrder:
    """Far-to-near painting order of the objects one camera sees.

    Args:
        static_foot: footprints ``(N, K, 2)`` [m] of the town's static prisms (padded by
            repeating a vertex), whose separating lines are computed here once.
    """

    #: separating lines per town (the policy's and the attention network's rasterisers of an
    #: env share a town; computing them takes ~0.3 s for 200 prisms)
    _cache: dict[bytes, np.ndarray] = {}

    def __init__(self, static_foot: np.ndarray) -> None:
        foot = np.ascontiguousarray(static_foot, dtype=np.float64)
        key = foot.tobytes() + repr(foot.shape).encode()
        if key not in self._cache:
            # (an empty town keeps one junk row: actors' index −1 reads it, masked)
            sep = separating_lines(foot) if len(foot) else np.full((1, 1, 4), np.nan)
            sep.setflags(write=False)  # shared by every rasteriser of the town
            self._cache[key] = sep
        self.sep = self._cache[key]

    def __call__(
        self, rec: np.ndarray, foot: np.ndarray, box: np.ndarray, c: np.ndarray, sid: np.ndarray
    ) -> list[int]:
        """Painting order (indices into the ``m`` objects).

        Args:
            rec: object records ``(≥5, m)``: bounding-sphere centre (x, y, z) [m], 1,
                radius [m].
            foot: footprints ``(2, K, m)`` [m].
            box: image boxes ``(4, m)``: u0, v0, u1, v1 [px].
            c: camera centre ``(3,)`` [m].
            sid: index of each object among the static prisms, −1 for actors.
        """
        m = rec.shape[1]
        d = np.sqrt(np.add.reduce((rec[:3] - c[:3, None]) ** 2, axis=0))
        order = (-d).argsort(kind="stable")
        if m < 2:
            return order.tolist()
        # intervals (depth range [m], u and v extents [px]) that overlap for both of a pair
        iv = np.empty((2, 3, m))
        iv[0, 0], iv[1, 0] = d - rec[4], d + rec[4]
        iv[0, 1:], iv[1, 1:] = box[:2], box[2:]
        lo, hi = iv
        maybe = np.logical_and.reduce(
            (lo[:, :, None] <= hi[:, None]) & (lo[:, None] <= hi[:, :, None])
        )
        ii, jj = maybe.nonzero()
        upper = ii < jj
        ii, jj = ii[upper], jj[upper]
        if ii.size == 0:
            return order.tolist()
        f = np.zeros(ii.size, np.int64)
        si, sj = sid[ii], sid[jj]
        line = self.sep[si, sj]  # rows of actor pairs are junk, masked below
        static = (si >= 0) & (sj >= 0) & ~np.isnan(line[:, 0])
        s = line[:, 0] * c[0] + line[:, 1] * c[1]
        f[static & (s <= line[:, 2])] = 1  # camera on ii's side
        f[static & (s >= line[:, 3])] = -1
        rest = (~static).nonzero()[0].tolist()
        if rest:
            cx, cy = float(c[0]), float(c[1])
            for p in rest:
                i, j = int(ii[p]), int(jj[p])
                f[p] = ray_in_front(foot[:, :, i].tolist(), foot[:, :, j].tolist(), cx, cy)
        rank = np.empty(m, np.int64)
        rank[order] = np.arange(m)
        front = np.where(f > 0, ii, jj)[f != 0]
        back = np.where(f > 0, jj, ii)[f != 0]
        if np.all(rank[back] < rank[front]):
            return order.tolist()
        return _topological(rank.tolist(), list(zip(back.tolist(), front.tolist(), strict=True)))


def _topological(rank: list[int], behind: list[tuple[int, int]]) -> list[int]:
    """Kahn's algorithm on the ``behind`` edges (painted first, painted later), ties — and
    any cycle, from overlapping footprints — broken by ``rank``, the centre-distance order."""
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
