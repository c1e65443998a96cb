"""How a town is described and built: specs (nodes, edges, roadside polygons), the roadside
placer, the road and junction layouts every family is made of, and the netconvert build.

A :class:`TownSpec` is built with eclipse-sumo's ``netconvert`` and cached under
``$AEGIS_CACHE_DIR`` (default ``~/.cache/aegis``) in a folder named by the spec's digest; a
build is written to a temporary folder and renamed into place, so an interrupted build is
never used and two processes building the same town at once both get it. The towns
themselves — each family's named ``train`` / ``test`` towns and the towns drawn from a seed —
are in :mod:`aegis.envs.towns` and :mod:`aegis.envs.town_draw`.
"""

from __future__ import annotations

import hashlib
import json
import logging
import os
import shutil
import subprocess
import tempfile
from dataclasses import asdict, dataclass, field
from pathlib import Path as FsPath

import numpy as np

from aegis.envs.geometry import Path

log = logging.getLogger(__name__)
#: Bump when the way towns are written or built changes (part of the cache digest).
BUILD_VERSION = "2"

#: Vehicle and person types shared by every town (part of the cache digest).
TYPES_XML = """<routes>
  <vType id="ego" vClass="passenger" length="4.5" width="1.8" accel="3.0" decel="8.0"
         emergencyDecel="9.0" maxSpeed="20" sigma="0" color="1,1,1"/>
  <vType id="car" vClass="passenger" length="4.5" width="1.8" accel="2.6" decel="4.5"
         emergencyDecel="9.0" maxSpeed="20" sigma="0"/>
  <vType id="truck" vClass="truck" length="8.0" width="2.5" accel="1.5" decel="4.0"
         emergencyDecel="8.0" maxSpeed="15" sigma="0"/>
  <vType id="bus" vClass="bus" length="11.0" width="2.5" accel="1.2" decel="4.0"
         emergencyDecel="8.0" maxSpeed="15" sigma="0"/>
  <vType id="ped" vClass="pedestrian" length="0.5" width="0.5" maxSpeed="2.5"/>
</routes>
"""


@dataclass(frozen=True)
class EdgeDef:
    """One directed SUMO edge; ``sidewalk`` is the sidewalk width [m] or 0 for none."""

    id: str
    src: str
    dst: str
    lanes: int
    lane_width: float
    speed: float
    sidewalk: float = 0.0
    shape: tuple[tuple[float, float], ...] = ()


@dataclass(frozen=True)
class PolyDef:
    """A SUMO polygon: ``height`` 0 is a ground patch, > 0 an extruded prism [m]."""

    id: str
    cls: str
    shape: tuple[tuple[float, float], ...]
    height: float = 0.0


@dataclass(frozen=True)
class TownSpec:
    """Everything needed to build one town; its digest names the cache folder."""

    name: str
    family: str
    variant: str
    nodes: tuple[tuple[str, float, float, str], ...]
    edges: tuple[EdgeDef, ...]
    crossings: tuple[tuple[str, tuple[str, ...]], ...] = ()
    polys: tuple[PolyDef, ...] = ()
    background: str = "terrain"
    bridge_edges: tuple[str, ...] = ()
    meta: dict = field(default_factory=dict, hash=False, compare=False)

    def digest(self) -> str:
        blob = json.dumps(asdict(self), sort_keys=True, default=str) + TYPES_XML + BUILD_VERSION
        return hashlib.sha256(blob.encode()).hexdigest()[:16]


@dataclass(frozen=True)
class TownFiles:
    """Paths of a built town."""

    spec: TownSpec
    net: FsPath
    polys: FsPath
    types: FsPath


# --------------------------------------------------------------------------- helpers
def _rect(cx: float, cy: float, length: float, width: float, yaw: float) -> tuple:
    c, s = np.cos(yaw), np.sin(yaw)
    pts = []
    for fl, fw in ((1, -1), (-1, -1), (-1, 1), (1, 1)):
        pts.append(
            (
                round(cx + fl * length / 2 * c - fw * width / 2 * s, 3),
                round(cy + fl * length / 2 * s + fw * width / 2 * c, 3),
            )
        )
    return tuple(pts)


def _ngon(cx: float, cy: float, r: float, n: int = 6) -> tuple:
    a = np.linspace(0, 2 * np.pi, n, endpoint=False)
    return tuple((round(cx + r * np.cos(t), 3), round(cy + r * np.sin(t), 3)) for t in a)


class _Placer:
    """Scatters roadside objects along paths, rejecting any that touch a road corridor."""

    def __init__(self, corridors: list[tuple[Path, float]], rng: np.random.Generator) -> None:
        self.corridors = corridors
        self.rng = rng
        self.polys: list[PolyDef] = []

    def clear(self, shape: tuple, margin: float) -> bool:
        pts = np.asarray((*shape, tuple(np.mean(shape, axis=0))))
        for path, half in self.corridors:
            s, d = path.project(pts)
            inside = (s > 0.5) & (s < path.length - 0.5)
            if np.any(inside & (np.abs(d) < half + margin)):
                return False
        return True

    def add(self, cls: str, shape: tuple, height: float, margin: float = 0.5) -> bool:
        if not self.clear(shape, margin):
            return False
        self.polys.append(PolyDef(f"{cls}{len(self.polys)}", cls, shape, height))
        return True

    def along(
        self,
        path: Path,
        *,
        side: float,
        offset: tuple[float, float],
        spacing: tuple[float, float],
        kind: str,
        start: float = 0.0,
        stop: float | None = None,
    ) -> None:
        """Objects of ``kind`` along ``path`` on ``side`` (+1 left, -1 right)."""
        stop = path.length if stop is None else stop
        s = start + self.rng.uniform(0, spacing[1])
        while s < stop:
            p = path.point_at(s)
            yaw = path.heading_at(s)
            nrm = np.array([-np.sin(yaw), np.cos(yaw)]) * side
            off = self.rng.uniform(*offset)
            c = p + nrm * off
            r = self.rng
            if kind == "tree":
                self.add("vegetation", _ngon(c[0], c[1], r.uniform(1.2, 2.2)), r.uniform(4, 8))
            elif kind == "bush":
                self.add("vegetation", _rect(c[0], c[1], r.uniform(2, 4), 1.2, yaw), 1.2)
            elif kind == "building":
                depth = r.uniform(8, 14)
                c = c + nrm * depth / 2
                self.add(
                    "building", _rect(c[0], c[1], r.uniform(8, 16), depth, yaw), r.uniform(6, 18)
                )
            elif kind in ("fence", "guard_rail", "wall", "bridge"):
                seg = 10.0
                a, b = path.point_at(s) + nrm * off, path.point_at(s + seg) + nrm * off
                mid = (a + b) / 2
                yaw2 = float(np.arctan2(*(b - a)[::-1]))
                thick, h = {
                    "fence": (0.15, 1.4),
                    "guard_rail": (0.3, 0.8),
                    "wall": (1.0, 4.5),
                    "bridge": (0.4, 1.1),
                }[kind]
                self.add(kind, _rect(mid[0], mid[1], seg, thick, yaw2), h, margin=0.1)
                s += seg
                continue
            elif kind == "parked":  # a car parked off the road (lot, driveway), along it
                self.add("car", _rect(c[0], c[1], 4.5, 1.8, yaw), 1.5)
            elif kind == "pole":
                self.add("pole", _rect(c[0], c[1], 0.3, 0.3, yaw), 5.0, margin=0.2)
            else:
                raise ValueError(f"unknown roadside kind {kind!r}")
            s += self.rng.uniform(*spacing)


def _pair(
    a: str, b: str, pts: list, lanes: int, width: float, speed: float, sidewalk: float
) -> list[EdgeDef]:
    shape = tuple((round(x, 3), round(y, 3)) for x, y in pts)
    return [
        EdgeDef(f"{a}{b}", a, b, lanes, width, speed, sidewalk, shape),
        EdgeDef(f"{b}{a}", b, a, lanes, width, speed, sidewalk, tuple(reversed(shape))),
    ]


def row(
    kind: str,
    edge: float,
    offset: tuple[float, float],
    spacing: tuple[float, float],
    *,
    start: float,
    stop: float | None = None,
) -> dict:
    """One roadside row for :meth:`_Placer.along`: ``offset`` is measured from the road edge
    ``edge`` (half road width incl. sidewalk) [m]."""
    row = {
        "kind": kind,
        "offset": (edge + offset[0], edge + offset[1]),
        "spacing": spacing,
        "start": start,
    }
    if stop is not None:
        row["stop"] = stop
    return row


def half_width(lanes: int, width: float, sidewalk: float) -> float:
    return lanes * width + sidewalk


# --------------------------------------------------------------------------- car following
def road_spec(
    *,
    name: str,
    variant: str,
    lanes: int,
    width: float,
    amplitude: float,
    wavelength: float,
    speed: float,
    rows: list[dict],
    background: str,
    rng: np.random.Generator,
    length: float = 520.0,
    traffic: dict | None = None,
) -> TownSpec:
    """A long two-way road ``A``–``B`` (the car-following family): a sine curve of
    ``amplitude`` [m] and ``wavelength`` [m]; ``rows`` are roadside rows (:func:`row` plus a
    ``side``: +1 left, −1 right), placed in order with ``rng``."""
    xs = np.linspace(0.0, length, 105)
    pts = np.stack([xs, amplitude * np.sin(2 * np.pi * xs / wavelength)], axis=1)
    edges = _pair("A", "B", pts.tolist(), lanes, width, speed, 0.0)
    path = Path(pts)
    pl = _Placer([(path, half_width(lanes, width, 0.0))], rng)
    for row in rows:
        row = dict(row)
        pl.along(path, side=row.pop("side"), kind=row.pop("kind"), **row)
    nodes = (
        ("A", float(pts[0, 0]), float(pts[0, 1]), "priority"),
        ("B", float(pts[-1, 0]), float(pts[-1, 1]), "priority"),
    )
    meta = {"lanes": lanes, "lane_width": width, "curve_amplitude": amplitude}
    if traffic:
        meta["traffic"] = traffic
    return TownSpec(
        name=name,
        family="car_following",
        variant=variant,
        nodes=nodes,
        edges=tuple(edges),
        polys=tuple(pl.polys),
        background=background,
        meta=meta,
    )


def side_row(side: int, *args, **kwargs) -> dict:
    return {"side": side, **row(*args, **kwargs)}


# --------------------------------------------------------------------------- junction towns
def arm_point(angle_deg: float, dist: float) -> tuple[float, float]:
    a = np.radians(angle_deg)
    return (round(dist * np.cos(a), 3), round(dist * np.sin(a), 3))


def junction_spec(
    *,
    name: str,
    family: str,
    variant: str,
    arms: dict[str, tuple[float, float]],
    lanes: int,
    width: float,
    sidewalk: float,
    speed: float,
    tl: bool,
    mid: tuple[str, float] | None,
    roadside: dict[str, list[dict]],
    background: str,
    seed: int | np.random.Generator,
    bridge_arm: str | None = None,
    traffic: dict | None = None,
) -> TownSpec:
    nodes = [("C", 0.0, 0.0, "traffic_light" if tl else "priority")]
    edges: list[EdgeDef] = []
    crossings = []
    corridors = []
    half = half_width(lanes, width, sidewalk)
    for arm, (angle, length) in arms.items():
        end = arm_point(angle, length)
        nodes.append((arm, end[0], end[1], "priority"))
        if mid is not None and mid[0] == arm:
            m = arm_point(angle, mid[1])
            nodes.append(("M", m[0], m[1], "priority"))
            edges += _pair(arm, "M", [end, m], lanes, width, speed, sidewalk)
            edges += _pair("M", "C", [m, (0.0, 0.0)], lanes, width, speed, sidewalk)
            crossings.append(("M", (f"{arm}M", f"M{arm}")))
        else:
            edges += _pair(arm, "C", [end, (0.0, 0.0)], lanes, width, speed, sidewalk)
        corridors.append((Path(np.array([(0.0, 0.0), end])), half))
    rng = np.random.default_rng(seed)
    pl = _Placer(corridors, rng)
    ground: list[PolyDef] = []
    bridge_edges: tuple[str, ...] = ()
    if bridge_arm is not None:
        angle, length = arms[bridge_arm]
        a, b = 0.45 * length, 0.8 * length
        mid_pt = arm_point(angle, (a + b) / 2)
        ground.append(
            PolyDef(
                "water0",
                "water",
                _rect(mid_pt[0], mid_pt[1], 30.0, b - a, np.radians(angle) + np.pi / 2),
            )
        )
        bpath = Path(np.array([arm_point(angle, a), arm_point(angle, b)]))
        for side in (1, -1):
            pl.along(
                bpath, side=side, offset=(half + 0.3, half + 0.35), spacing=(0, 0), kind="bridge"
            )
        bridge_edges = (f"{bridge_arm}C", f"C{bridge_arm}")
    for arm, (angle, length) in arms.items():
        p = Path(np.array([(0.0, 0.0), arm_point(angle, length)]))
        for item in roadside.get(arm, roadside.get("*", [])):
            item = dict(item)
            kind = item.pop("kind")
            for side in (1, -1):
                pl.along(p, side=side, kind=kind, **item)
    return TownSpec(
        name=name,
        family=family,
        variant=variant,
        nodes=tuple(nodes),
        edges=tuple(edges),
        crossings=tuple(crossings),
        polys=tuple(ground + pl.polys),
        background=background,
        bridge_edges=bridge_edges,
        meta={
            "lanes": lanes,
            "lane_width": width,
            "sidewalk": sidewalk,
            "arms": {k: list(v) for k, v in arms.items()},
            "traffic_light": tl,
            **({"traffic": traffic} if traffic else {}),
        },
    )


# --------------------------------------------------------------------------- build
def cache_dir() -> FsPath:
    root = os.environ.get("AEGIS_CACHE_DIR") or os.path.join(FsPath.home(), ".cache", "aegis")
    return FsPath(root) / "towns"


def _netconvert() -> str:
    import sumo  # eclipse-sumo wheel

    exe = FsPath(sumo.SUMO_HOME) / "bin" / "netconvert"
    if exe.exists():
        return str(exe)
    found = shutil.which("netconvert")
    if found is None:
        raise RuntimeError("netconvert not found: install the eclipse-sumo wheel")
    return found


def _write_inputs(spec: TownSpec, d: FsPath) -> None:
    nod = (
        ["<nodes>"]
        + [f'  <node id="{i}" x="{x}" y="{y}" type="{t}"/>' for i, x, y, t in spec.nodes]
        + ["</nodes>"]
    )
    edg = ["<edges>"]
    for e in spec.edges:
        shape = " ".join(f"{x},{y}" for x, y in e.shape)
        sw = f' sidewalkWidth="{e.sidewalk}"' if e.sidewalk > 0 else ""
        n = e.lanes  # sidewalkWidth adds the sidewalk lane (index 0) itself
        edg.append(
            f'  <edge id="{e.id}" from="{e.src}" to="{e.dst}" numLanes="{n}" speed="{e.speed}"'
            f' width="{e.lane_width}"{sw} shape="{shape}"/>'
        )
    edg.append("</edges>")
    con = (
        ["<connections>"]
        + [
            f'  <crossing node="{n}" edges="{" ".join(es)}" priority="true"/>'
            for n, es in spec.crossings
        ]
        + ["</connections>"]
    )
    add = ["<additional>"]
    for p in spec.polys:
        shape = " ".join(f"{x},{y}" for x, y in p.shape)
        add.append(
            f'  <poly id="{p.id}" type="{p.cls}" color="0,0,0" fill="1" '
            f'shape="{shape}"><param key="height" value="{p.height}"/></poly>'
        )
    add.append("</additional>")
    for name, lines in (
        ("town.nod.xml", nod),
        ("town.edg.xml", edg),
        ("town.con.xml", con),
        ("town.poly.xml", add),
    ):
        (d / name).write_text("\n".join(lines) + "\n")
    (d / "types.rou.xml").write_text(TYPES_XML)
    (d / "spec.json").write_text(json.dumps(asdict(spec), indent=1, default=str))


def build_town(spec: TownSpec, *, root: FsPath | None = None) -> TownFiles:
    """Build (or reuse) a town; returns the net and polygon files."""
    root = cache_dir() if root is None else FsPath(root)
    out = root / f"{spec.name}-{spec.digest()}"
    if not (out / "town.net.xml").exists():
        root.mkdir(parents=True, exist_ok=True)
        tmp = FsPath(tempfile.mkdtemp(prefix=f".{spec.name}-", dir=root))
        try:
            _write_inputs(spec, tmp)
            cmd = [
                _netconvert(),
                "--node-files",
                "town.nod.xml",
                "--edge-files",
                "town.edg.xml",
                "--connection-files",
                "town.con.xml",
                "--crossings.guess",
                "--walkingareas",
                "--no-turnarounds",
                "true",
                "--offset.disable-normalization",
                "true",
                "--junctions.corner-detail",
                "5",
                "--tls.default-type",
                "static",
                "--no-warnings",
                "true",
                "-o",
                "town.net.xml",
            ]
            res = subprocess.run(cmd, cwd=tmp, capture_output=True, text=True, check=False)
            if res.returncode != 0:
                raise RuntimeError(
                    f"netconvert failed for town {spec.name!r}: {res.stderr[-2000:]}"
                )
            try:
                os.replace(tmp, out)
            except OSError:  # another process built it first
                shutil.rmtree(tmp, ignore_errors=True)
        except BaseException:
            shutil.rmtree(tmp, ignore_errors=True)
            raise
        log.info("built town %s in %s", spec.name, out)
    return TownFiles(spec, out / "town.net.xml", out / "town.poly.xml", out / "types.rou.xml")
