"""OpenCV rasteriser: semantic-segmentation camera images from a world snapshot.

Ground classes (road, sidewalk, lines, terrain, water) are painted once into a bird's-eye
raster; each camera image's ground is then one exact perspective warp of that raster (the
ground plane maps to the image by a homography). Vertical objects — buildings, fences,
vegetation, vehicles, pedestrians — are convex prisms clipped at the near plane, projected,
and filled far → near in an order that is right per pixel (:mod:`aegis.envs.depth_order`),
sampled at pixel centres (:meth:`Rasteriser._paint`), so occlusion emerges from the
geometry. A test checks every pixel against a per-pixel ray caster. No per-pixel Python:
numpy for the projection, ``cv2.warpPerspective`` / ``cv2.fillConvexPoly`` for the pixels.
"""

from __future__ import annotations

import math

import cv2
import numpy as np

from aegis.envs import classes as C
from aegis.envs.camera import CameraSpec
from aegis.envs.depth_order import DepthOrder
from aegis.envs.world import Actors, EgoState, StaticScene

_MAX_K = 8  # most footprint vertices of a prism
_SHIFT = 4  # sub-pixel bits for cv2 polygon filling
_NEAR = 0.05  # near plane [m]
#: whole objects whose image reaches farther out than this many image sizes are clipped
#: before filling (OpenCV's fill time grows with a polygon's extent: 1.1 µs for a quad
#: reaching 200 px out of a 45×80 image, 1.7 µs at 1,000 px, 8 µs at 10,000 px)
_FAR = 8
#: rows of the object records: bounding-sphere centre (x, y, z) [m], 1 (homogeneous),
#: radius [m], class id, instance id
_Z, _R, _CLS, _INST = 2, 4, 5, 6


def _pad_footprint(fp: np.ndarray, k: int) -> np.ndarray:
    """Repeat the last vertex of a footprint up to ``k`` vertices (same polygon)."""
    fp = np.asarray(fp, dtype=np.float64)
    if fp.ndim != 2 or fp.shape[1] != 2 or not 3 <= fp.shape[0] <= _MAX_K:
        raise ValueError(f"prism footprint must be (3..{_MAX_K}, 2), got shape {fp.shape!r}")
    if fp.shape[0] < k:
        fp = np.concatenate([fp, np.repeat(fp[-1:], k - fp.shape[0], axis=0)])
    return fp


def _edge_index(k: int) -> list[tuple[int, int]]:
    """Vertex pairs of a prism's ``3k`` edges (bottom ring, top ring, verticals)."""
    bottom = [(i, (i + 1) % k) for i in range(k)]
    top = [(a + k, b + k) for a, b in bottom]
    return bottom + top + [(i, i + k) for i in range(k)]


class Rasteriser:
    """Renders class-id (and optionally instance-id) images for a set of ego cameras.

    Args:
        scene: the town's static geometry.
        cameras: camera specs; all images of one call share the first camera's size.
        bev_resolution: ground raster resolution [m/px].
        max_range: objects farther than this from a camera are skipped [m].
    """

    def __init__(
        self,
        scene: StaticScene,
        cameras: list[CameraSpec],
        *,
        bev_resolution: float = 0.1,
        max_range: float = 80.0,
    ) -> None:
        if not cameras:
            raise ValueError("Rasteriser needs at least one camera, got []")
        sizes = {(c.width, c.height) for c in cameras}
        if len(sizes) != 1:
            raise ValueError(f"all cameras of a rig must share one image size, got {sizes!r}")
        if bev_resolution <= 0:
            raise ValueError(f"bev_resolution must be > 0 m/px, got {bev_resolution!r}")
        # the images are tiny: OpenCV's thread pool costs more than it saves (and contends
        # with torch's threads in training processes), so the rasteriser runs single-threaded
        cv2.setNumThreads(1)
        self.scene = scene
        self.cameras = list(cameras)
        self.max_range = float(max_range)
        self.res = float(bev_resolution)
        # vertices per footprint after padding: boxes have 4, the town's prisms up to 8
        self._k = max([4] + [len(pr.footprint) for pr in scene.prisms])
        self._edges = _edge_index(self._k)
        # half a pixel along the rows (fixed point), for the paintings of :meth:`_paint`
        self._half = np.array([1 << (_SHIFT - 1), 0], np.int32)
        # box corners → the k vertices of the bottom ring, then of the top ring
        self._ring = np.tile([0, 1, 2, 3] + [3] * (self._k - 4), 2)
        self._build_ground()
        self._build_prisms()
        sky = [c.sky_mask() for c in self.cameras]
        # with no camera roll the sky is the top rows: paint them, warp only the rows below
        self._sky_rows = [int(m.all(axis=1).sum()) for m in sky]
        for m, n in zip(sky, self._sky_rows, strict=True):
            if m[n:].any() or not m[:n].all():
                raise ValueError("sky mask is not a band of top rows (camera roll?)")
        self._shift_rows = [
            np.array([[1.0, 0.0, 0.0], [0.0, 1.0, -float(n)], [0.0, 0.0, 1.0]])
            for n in self._sky_rows
        ]
        self._near_key: bytes | None = None
        self._buf_sid = np.zeros(0, np.int64)
        self._buf_verts = np.zeros((4, 2 * self._k, 0))
        self._ns = 0
        self._near_at = (math.inf, math.inf)
        self._near_margin = 0.0
        self._s_reach = self.max_range + self._s_rad
        self._guard = [float(2 * max(c.width, c.height)) for c in self.cameras]
        self._far = [float(_FAR * max(c.width, c.height)) for c in self.cameras]
        self._band = [
            np.array(
                [[-g, -g], [c.width + g, -g], [c.width + g, c.height + g], [-g, c.height + g]],
                np.float32,
            )
            for g, c in zip(self._guard, self.cameras, strict=True)
        ]

    # ------------------------------------------------------------------ static parts
    def _world_to_bev(self, pts: np.ndarray) -> np.ndarray:
        x0, _, _, y1 = self._bev_origin
        return np.stack([(pts[:, 0] - x0) / self.res, (y1 - pts[:, 1]) / self.res], axis=1)

    def _build_ground(self) -> None:
        xmin, ymin, xmax, ymax = self.scene.bounds
        w = int(np.ceil((xmax - xmin) / self.res)) + 1
        h = int(np.ceil((ymax - ymin) / self.res)) + 1
        if w * h > 400e6:
            raise ValueError(f"town too large for a {self.res} m/px ground raster: {w}x{h} px")
        self._bev_origin = (xmin, ymin, xmax, ymax)
        bev = np.full((h, w), self.scene.background, dtype=np.uint8)
        one = 1 << _SHIFT
        for cls, poly in self.scene.ground:
            p = np.round(self._world_to_bev(np.asarray(poly)) * one).astype(np.int32)
            cv2.fillPoly(bev, [p], int(cls), lineType=cv2.LINE_8, shift=_SHIFT)
        for cls, line, width in self.scene.lines:
            p = np.round(self._world_to_bev(np.asarray(line)) * one).astype(np.int32)
            thick = max(1, round(width / self.res))
            cv2.polylines(
                bev, [p], False, int(cls), thickness=thick, lineType=cv2.LINE_8, shift=_SHIFT
            )
        self.bev_raster = bev
        # BEV pixel (col, row, 1) -> world (X, Y, 1)
        self._A = np.array([[self.res, 0.0, xmin], [0.0, -self.res, ymax], [0.0, 0.0, 1.0]])
        # the same to homogeneous ground points (X, Y, Z = 0, 1)
        self._EA = np.array([self._A[0], self._A[1], [0.0, 0.0, 0.0], self._A[2]])

    def _build_prisms(self) -> None:
        prisms = self.scene.prisms
        self._s_foot = np.array([_pad_footprint(p.footprint, self._k) for p in prisms])
        self._s_foot = self._s_foot.reshape(-1, self._k, 2)
        self._s_z = np.array([[p.z0, p.z1] for p in prisms], dtype=np.float64).reshape(-1, 2)
        self._s_cls = np.array([p.cls for p in prisms], dtype=np.int64)
        self._order = DepthOrder(self._s_foot)
        # (coordinate, vertex, object) layout: numpy reduces over small leading axes far
        # faster than over a middle one, and one 3×3 product transforms every vertex
        v = self._extrude(self._s_foot, self._s_z).transpose(2, 1, 0)  # (3, 2K, N)
        self._s_verts = np.concatenate([v, np.ones((1, *v.shape[1:]))])  # homogeneous
        # centroid of the footprint's own vertices (the padding repeats one of them)
        self._s_ctr = np.array(
            [np.asarray(p.footprint, dtype=np.float64).mean(axis=0) for p in prisms]
        ).reshape(-1, 2)
        self._s_rad = np.linalg.norm(self._s_foot - self._s_ctr[:, None], axis=2).max(
            axis=1, initial=0.0
        )
        zmid = self._s_z.mean(axis=1)
        r3 = np.sqrt(self._s_rad**2 + (0.5 * (self._s_z[:, 1] - self._s_z[:, 0])) ** 2)
        self._s_rec = np.stack(
            [
                self._s_ctr[:, 0],
                self._s_ctr[:, 1],
                zmid,
                np.ones(len(prisms)),
                r3,
                self._s_cls.astype(np.float64),
                np.zeros(len(prisms)),
            ]
        ).reshape(7, -1)

    @staticmethod
    def _extrude(foot: np.ndarray, z: np.ndarray) -> np.ndarray:
        """``(N, K, 2)`` footprints and ``(N, 2)`` heights → ``(N, 2K, 3)`` vertices."""
        n, k = foot.shape[:2]
        out = np.empty((n, 2 * k, 3))
        out[:, :k, :2] = foot
        out[:, k:, :2] = foot
        out[:, :k, 2] = z[:, :1]
        out[:, k:, 2] = z[:, 1:]
        return out

    # ------------------------------------------------------------------ per frame
    def _gather(self, ego: EgoState, actors: Actors) -> tuple[np.ndarray, np.ndarray]:
        """Homogeneous vertices ``(4, 2K, N)`` and records ``(7, N)`` (rows ``_X`` …
        ``_INST``) of the static prisms within range followed by the actors' boxes (views of
        reused buffers: the static part is copied only when the set in range changes)."""
        na = len(actors)
        ex, ey = float(ego.xy[0]), float(ego.xy[1])
        if (
            math.hypot(ex - self._near_at[0], ey - self._near_at[1]) >= self._near_margin
            or na > self._buf_verts.shape[2] - self._ns
        ):
            # which prisms are in range can only change once the ego has moved farther than
            # the smallest |distance − reach| of the last check: until then it is reused
            d = np.linalg.norm(self._s_ctr - ego.xy, axis=1) - self._s_reach
            near = (d < 0.0).nonzero()[0]
            self._near_at = (ex, ey)
            self._near_margin = float(np.abs(d).min(initial=np.inf))
            key = near.tobytes()
            if key != self._near_key or na > self._buf_verts.shape[2] - near.size:
                self._near_key, ns = key, near.size
                cap = ns + max(na, 16)
                self._buf_verts = np.ones((4, 2 * self._k, cap))
                self._buf_verts[2, : self._k] = 0.0  # actors' bottom z
                self._buf_verts[..., :ns] = self._s_verts[..., near]
                self._buf_rec = np.ones((7, cap))
                self._buf_rec[:, :ns] = self._s_rec[:, near]
                # index among the static prisms, −1 for the actors after them
                self._buf_sid = np.full(cap, -1, np.int64)
                self._buf_sid[:ns] = near
                self._ns = ns
        ns = self._ns
        n = ns + na
        if na:
            v = self._buf_verts[..., ns:n]
            # both rings of the k footprint vertices (the boxes' 4 corners, padded)
            v[:2] = actors.corners().T[:, self._ring]
            v[2, self._k :] = actors.height  # bottom z stays 0, w stays 1 from the allocation
            rec = self._buf_rec[:, ns:n]
            rec[:2] = actors.xy.T
            rec[_Z] = 0.5 * actors.height
            rec[_R] = actors.bound_radius()
            rec[_CLS] = actors.cls
            rec[_INST] = actors.inst
        if n == self._buf_verts.shape[2]:
            return self._buf_verts, self._buf_rec
        return self._buf_verts[..., :n], self._buf_rec[:, :n]

    def render(
        self, ego: EgoState, actors: Actors, *, instance: bool = False
    ) -> np.ndarray | tuple[np.ndarray, np.ndarray]:
        """Render every camera.

        Args:
            ego: ego pose.
            actors: dynamic boxes (the ego itself must not be among them).
            instance: also return instance ids (0 = static / background).

        Returns:
            class ids ``(n_cams, H, W)`` uint8, and with ``instance`` an int32 array alike.
        """
        verts, rec = self._gather(ego, actors)
        cam0 = self.cameras[0]
        out = np.empty((len(self.cameras), cam0.height, cam0.width), np.uint8)
        out_i = np.zeros(out.shape, np.int32) if instance else None
        for k, cam in enumerate(self.cameras):
            P, c = cam.projection(ego.xy, ego.yaw)
            self._ground(k, cam, P, out[k])
            self._objects(k, P, c, verts, rec, out[k], None if out_i is None else out_i[k])
        return (out, out_i) if instance else out

    def _ground(self, k: int, cam: CameraSpec, P: np.ndarray, dst: np.ndarray) -> None:
        n_sky = self._sky_rows[k]
        dst[:n_sky] = C.SKY
        if n_sky >= cam.height:
            return
        # BEV px -> ground point (X, Y, 0, 1): EA; ground -> image: P; the rows below the
        # horizon start at image row n_sky
        cv2.warpPerspective(
            self.bev_raster,
            self._shift_rows[k] @ (P @ self._EA),
            (cam.width, cam.height - n_sky),
            dst=dst[n_sky:],
            flags=cv2.INTER_NEAREST,
            borderMode=cv2.BORDER_CONSTANT,
            borderValue=int(self.scene.background),
        )

    def _objects(
        self,
        k: int,
        P: np.ndarray,
        c: np.ndarray,
        verts: np.ndarray,
        rec: np.ndarray,
        dst: np.ndarray,
        dst_i: np.ndarray | None,
    ) -> None:
        n = verts.shape[2]
        if n == 0:
            return
        cam = self.cameras[k]
        # homogeneous image coordinates (u·z, v·z, z) of every vertex, z the depth [m]
        h = (P @ verts.reshape(4, -1)).reshape(3, 2 * self._k, n)
        uz, vz, z = h
        # exact frustum cull on the vertices: an object is out when all its vertices lie
        # behind the near plane or beyond one side of the image (a pixel of margin; the
        # side tests are linear in (u·z, v·z, z))
        keep = (z >= _NEAR).any(axis=0)
        keep &= (uz >= -z).any(axis=0) & (uz <= (cam.width + 1) * z).any(axis=0)
        keep &= (vz >= -z).any(axis=0) & (vz <= (cam.height + 1) * z).any(axis=0)
        # objects whose bounding sphere spans under half a pixel are skipped
        keep &= P[2] @ rec[:4] <= 2.0 * cam.focal * rec[_R]
        idx = keep.nonzero()[0]
        if idx.size == 0:
            return
        rec = rec[:, idx]
        h = h[..., idx]
        whole = h[2].min(axis=0) > _NEAR
        polys: list[np.ndarray | None] = [None] * idx.size
        # image boxes (u0, v0, u1, v1) [px] for the depth order; objects cut by the near
        # plane may reach anywhere
        box = np.empty((4, idx.size))
        box[:2], box[2:] = -np.inf, np.inf
        iw = whole.nonzero()[0]
        if iw.size:
            q = h[..., iw]
            uvf = q[:2] / q[2]  # (2, 2K, m)
            box[:2, iw], box[2:, iw] = uvf.min(axis=1), uvf.max(axis=1)
            # fixed point, (m, 2K, 2) for OpenCV
            uv = np.ascontiguousarray((uvf * float(1 << _SHIFT)).transpose(2, 1, 0), dtype=np.int32)
            # polygons reaching far outside the image are slow to fill: clip them exactly
            far = np.abs(uvf).reshape(-1, iw.size).max(axis=0) > self._far[k]
            for j, i in enumerate(iw.tolist()):
                polys[i] = self._clip_poly(uvf[:, :, j].T, k) if far[j] else cv2.convexHull(uv[j])
        # near-plane-straddling objects: clip, then project
        for i in (~whole).nonzero()[0].tolist():
            uv_i = self._clip_near(h[:, :, i])
            if uv_i.shape[0] >= 3:
                polys[i] = self._clip_poly(uv_i, k)
        order = self._order(rec, verts[:2, : self._k, idx], box, c, self._buf_sid[idx])
        self._paint(polys, order, rec, dst, dst_i)

    def _paint(
        self,
        polys: list[np.ndarray | None],
        order: list[int],
        rec: np.ndarray,
        dst: np.ndarray,
        dst_i: np.ndarray | None,
    ) -> None:
        """Paint the polygons in ``order`` (far to near) as each pixel's centre sees them.

        OpenCV's fill covers the pixels from ``round(x0)`` to ``round(x1)`` of a row, where
        sampling at pixel centres covers ``ceil(x0)`` to ``floor(x1)``: outlines come out half
        a pixel fatter on average. The same polygon moved half a pixel right covers
        ``ceil(x0)…ceil(x1)``, moved half a pixel left ``floor(x0)…floor(x1)``: where both
        cover a pixel, the row's span is the centre-sampled one. Filled transposed (u and v
        swapped, so OpenCV's rows are the image's columns) and moved ±½ px along v, the same
        holds for each column's span. A pixel centre lies in a convex polygon exactly when it
        lies in both its row's and its column's span, so the objects are painted four times
        — two shifts, upright and transposed — as paint ranks (1 + position in ``order``),
        and each pixel takes the lowest rank of the four: where the paintings agree that is
        the nearest object covering the pixel centre, and where one of them shows a fattened
        outline another shows what lies behind it. (One convex fill per polygon: OpenCV
        fills the polygons of one call even-odd, which leaves holes where two objects
        overlap.)
        """
        h, w = dst.shape
        dtype = np.uint8 if len(order) < 255 else np.uint16
        rows = np.zeros((2, h, w), dtype)
        cols = np.zeros((2, w, h), dtype)
        r0, r1 = rows
        c0, c1 = cols
        # every polygon's points in one array, shifted four ways at once; each polygon is
        # then a slice of rows
        drawn = [polys[j] for j in order if polys[j] is not None]  # (n, 1, 2) each
        if drawn:
            pts = np.concatenate(drawn).reshape(-1, 2)
            pts_t = np.ascontiguousarray(pts[:, ::-1])
            lo, hi, lo_t, hi_t = (
                pts - self._half,
                pts + self._half,
                pts_t - self._half,
                pts_t + self._half,
            )
            fill, line = cv2.fillConvexPoly, cv2.LINE_8
            a = 0
            for rank, j in enumerate(order, start=1):
                if polys[j] is None:
                    continue
                b = a + len(polys[j])
                fill(r0, lo[a:b], rank, line, _SHIFT)
                fill(r1, hi[a:b], rank, line, _SHIFT)
                fill(c0, lo_t[a:b], rank, line, _SHIFT)
                fill(c1, hi_t[a:b], rank, line, _SHIFT)
                a = b
        lut = np.zeros((2, len(order) + 1))
        lut[:, 1:] = rec[_CLS:][:2, order]
        seen = np.minimum(np.minimum(r0, r1), np.minimum(c0, c1).T)
        hit = seen > 0
        top = seen[hit]
        dst[hit] = lut[0, top]
        if dst_i is not None:
            dst_i[hit] = lut[1, top]

    def _clip_poly(self, uv: np.ndarray, k: int) -> np.ndarray | None:
        """Convex hull of image points clipped to a guard band around camera ``k``'s image
        (exact inside the image), as fixed-point int32 for OpenCV (None: nothing left).
        Filling polygons with far-out vertices is ~100× slower in OpenCV than filling
        their clipped versions."""
        hull = cv2.convexHull(uv.astype(np.float32))
        area, clipped = cv2.intersectConvexConvex(hull, self._band[k])
        if clipped is None or area <= 0:
            return None
        return (clipped.reshape(-1, 1, 2) * (1 << _SHIFT)).astype(np.int32)

    def _clip_near(self, h: np.ndarray) -> np.ndarray:
        """Image points ``(m, 2)`` [px] of a prism's vertices in front of the near plane and
        of its edges' crossings of it, from its ``(3, 2K)`` homogeneous image coordinates
        (u·z, v·z, z): they are linear in the camera-frame point, so the edges are clipped
        there directly. (Python floats: one prism's dozen edges are too few for arrays.)"""
        x, y, z = h.tolist()
        pts = [(x[i] / z[i], y[i] / z[i]) for i in range(len(z)) if z[i] > _NEAR]
        for a, b in self._edges:
            za, zb = z[a], z[b]
            if (za - _NEAR) * (zb - _NEAR) < 0:
                t = (_NEAR - za) / (zb - za)
                w = max(za + t * (zb - za), _NEAR)
                pts.append(((x[a] + t * (x[b] - x[a])) / w, (y[a] + t * (y[b] - y[a])) / w))
        return np.array(pts).reshape(-1, 2)

    # ------------------------------------------------------------------ debug view
    def bev(
        self,
        ego: EgoState,
        actors: Actors,
        *,
        extent: float = 60.0,
        size: int = 160,
        ego_class: int = C.OTHER,
    ) -> np.ndarray:
        """Bird's-eye debug view centred ahead of the ego, heading up.

        Args:
            extent: side of the square view [m].
            size: side of the image [px].
            ego_class: class id used to draw the ego box.

        Returns:
            ``(size, size)`` uint8 class ids.
        """
        m_per_px = extent / size
        cy, sy = np.cos(ego.yaw), np.sin(ego.yaw)
        centre = ego.xy + 0.3 * extent * np.array([cy, sy])
        # view pixel (u, v) -> world: u to the right of heading, v down (backwards)
        right = np.array([sy, -cy])
        fwd = np.array([cy, sy])

        def view_to_world(uv: np.ndarray) -> np.ndarray:
            du = (uv[..., 0] - size / 2) * m_per_px
            dv = (uv[..., 1] - size / 2) * m_per_px
            return centre + du[..., None] * right - dv[..., None] * fwd

        # affine from view px to bev px
        src = np.array([[0.0, 0.0], [size, 0.0], [0.0, size]])
        dst = self._world_to_bev(view_to_world(src))
        M = cv2.getAffineTransform(src.astype(np.float32), dst.astype(np.float32))
        img = cv2.warpAffine(
            self.bev_raster,
            M,
            (size, size),
            flags=cv2.INTER_NEAREST | cv2.WARP_INVERSE_MAP,
            borderMode=cv2.BORDER_CONSTANT,
            borderValue=int(self.scene.background),
        )

        def world_to_view(p: np.ndarray) -> np.ndarray:
            d = p - centre
            return np.stack(
                [size / 2 + (d @ right) / m_per_px, size / 2 - (d @ fwd) / m_per_px], axis=-1
            )

        one = float(1 << _SHIFT)
        near = ((self._s_ctr - centre) ** 2).sum(1) < (extent + self._s_rad) ** 2
        for fp, cls in zip(self._s_foot[near], self._s_cls[near], strict=True):
            p = (world_to_view(fp) * one).astype(np.int32)
            cv2.fillConvexPoly(img, cv2.convexHull(p), int(cls), cv2.LINE_8, _SHIFT)
        boxes = [(actors.corners(), actors.cls)] if len(actors) else []
        ego_box = Actors(
            ids=["ego"],
            cls=np.array([ego_class]),
            inst=np.array([0]),
            xy=ego.xy[None],
            yaw=np.array([ego.yaw]),
            length=np.array([ego.length]),
            width=np.array([ego.width]),
            height=np.array([1.5]),
            speed=np.array([ego.speed]),
        )
        boxes.append((ego_box.corners(), ego_box.cls))
        for corners, clss in boxes:
            for corner, cl in zip(corners, clss, strict=True):
                p = (world_to_view(corner) * one).astype(np.int32)
                cv2.fillConvexPoly(img, p, int(cl), cv2.LINE_8, _SHIFT)
        return img
