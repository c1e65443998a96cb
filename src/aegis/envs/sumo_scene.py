"""Read a built town (SUMO net + polygon file) into a simulator-agnostic :class:`StaticScene`."""

from __future__ import annotations

from functools import lru_cache
from pathlib import Path as FsPath

import numpy as np
import sumolib

from aegis.envs import classes as C
from aegis.envs.world import Prism, StaticScene

_DASH, _GAP, _LINE_W = 3.0, 5.0, 0.15


def offset_polyline(pts: np.ndarray, d: float) -> np.ndarray:
    """Offset a polyline by ``d`` [m] to its left (negative: right), mitred joints."""
    pts = np.asarray(pts, dtype=np.float64)
    seg = np.diff(pts, axis=0)
    seg /= np.maximum(np.linalg.norm(seg, axis=1, keepdims=True), 1e-9)
    nrm = np.stack([-seg[:, 1], seg[:, 0]], axis=1)
    vn = np.concatenate([nrm[:1], nrm[:-1] + nrm[1:], nrm[-1:]])
    vn /= np.maximum(np.linalg.norm(vn, axis=1, keepdims=True), 1e-9)
    cos = np.ones(len(pts))
    cos[1:-1] = np.maximum((vn[1:-1] * nrm[:-1]).sum(1), 0.3)
    return pts + vn * (d / cos)[:, None]


def lane_polygon(shape: np.ndarray, width: float) -> np.ndarray:
    """The area of a lane of centre line ``shape`` and ``width`` [m] as a polygon."""
    left = offset_polyline(shape, width / 2)
    right = offset_polyline(shape, -width / 2)
    return np.concatenate([left, right[::-1]])


def _dashes(line: np.ndarray) -> list[np.ndarray]:
    seg = np.linalg.norm(np.diff(line, axis=0), axis=1)
    cum = np.concatenate([[0.0], np.cumsum(seg)])
    out = []
    s = 0.0
    while s < cum[-1]:
        e = min(s + _DASH, cum[-1])
        ss = np.linspace(s, e, 4)
        out.append(np.stack([np.interp(ss, cum, line[:, 0]), np.interp(ss, cum, line[:, 1])], 1))
        s = e + _GAP
    return out


def _is_sidewalk(lane: sumolib.net.lane.Lane) -> bool:
    perms = lane.getPermissions()
    return bool(perms) and set(perms) <= {"pedestrian"}


@lru_cache(maxsize=8)
def load_scene(net_file: str, poly_file: str, bridge_edges: tuple[str, ...] = ()) -> StaticScene:
    """Build the :class:`StaticScene` of a town (cached per file pair)."""
    net = sumolib.net.readNet(net_file, withInternal=True, withPedestrianConnections=True)
    ground: list[tuple[int, np.ndarray]] = []
    lines: list[tuple[int, np.ndarray, float]] = []
    prisms: list[Prism] = []
    background = C.TERRAIN
    for poly in sumolib.shapes.polygon.read(poly_file):
        cls = C.class_id(poly.type)
        shape = np.asarray(poly.shape, dtype=np.float64)
        height = float(poly.attributes.get("height", 0.0))
        if height > 0:
            prisms.append(Prism(cls, shape, 0.0, height))
        else:
            ground.append((cls, shape))
    for node in net.getNodes():
        shape = np.asarray(node.getShape(), dtype=np.float64)
        if len(shape) >= 3:
            ground.append((C.ROAD, shape))
    edges = net.getEdges(withInternal=True)
    order = {"walkingarea": 2, "crossing": 3}
    for edge in sorted(edges, key=lambda e: order.get(e.getFunction(), 1)):
        fn = edge.getFunction()
        for lane in edge.getLanes():
            shape = np.asarray(lane.getShape(), dtype=np.float64)
            if fn == "walkingarea":
                if len(shape) >= 3:
                    ground.append((C.SIDEWALK, shape))
                continue
            if len(shape) < 2:
                continue
            if fn == "crossing":
                ground.append((C.ROAD, lane_polygon(shape, lane.getWidth())))
                _zebra(shape, lane.getWidth(), lines)
                continue
            cls = C.SIDEWALK if _is_sidewalk(lane) else C.ROAD
            ground.append((cls, lane_polygon(shape, lane.getWidth())))
        if fn == "":
            _markings(edge, lines)
    pts = np.concatenate([g[1] for g in ground] + [p.footprint for p in prisms])
    lo, hi = pts.min(0) - 40.0, pts.max(0) + 40.0
    return StaticScene(ground, lines, prisms, (lo[0], lo[1], hi[0], hi[1]), background)


def _zebra(shape: np.ndarray, width: float, lines: list) -> None:
    a, b = shape[0], shape[-1]
    length = float(np.linalg.norm(b - a))
    if length < 1e-3:
        return
    u = (b - a) / length
    n = np.array([-u[1], u[0]])
    for s in np.arange(0.6, length - 0.3, 1.0):
        c = a + u * s
        lines.append((C.ROAD_LINE, np.stack([c - n * width * 0.4, c + n * width * 0.4]), 0.5))


def _markings(edge: sumolib.net.edge.Edge, lines: list) -> None:
    drive = [ln for ln in edge.getLanes() if not _is_sidewalk(ln)]
    if not drive:
        return
    drive.sort(key=lambda ln: ln.getIndex())
    for i, lane in enumerate(drive):
        shape = np.asarray(lane.getShape(), dtype=np.float64)
        w = lane.getWidth()
        if i == 0:
            lines.append((C.ROAD_LINE, offset_polyline(shape, -w / 2 + 0.2), _LINE_W))
        if i == len(drive) - 1:
            lines.append((C.ROAD_LINE, offset_polyline(shape, w / 2 - 0.1), _LINE_W))
        else:
            for dash in _dashes(offset_polyline(shape, w / 2)):
                lines.append((C.ROAD_LINE, dash, _LINE_W))


def scene_for(files) -> StaticScene:  # files: aegis.envs.towns.TownFiles
    return load_scene(str(FsPath(files.net)), str(FsPath(files.polys)), files.spec.bridge_edges)
