"""Simulator-agnostic world snapshot consumed by the rasteriser, rewards and observers.

SUMO is the first producer (``aegis.envs.sumo``); nothing here knows about SUMO.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from aegis.envs import geometry


@dataclass(frozen=True)
class Prism:
    """A vertical extrusion of a convex footprint (building, fence piece, tree, ...).

    Attributes:
        cls: semantic class id.
        footprint: ``(K, 2)`` convex polygon [m], K ≤ 8.
        z0: bottom height [m].
        z1: top height [m].
    """

    cls: int
    footprint: np.ndarray
    z0: float
    z1: float


@dataclass
class StaticScene:
    """Static geometry of a town, read once.

    Attributes:
        ground: ``(class id, (N, 2) polygon)`` painted in list order (later on top).
        lines: ``(class id, (N, 2) polyline, width [m])`` painted after the ground.
        prisms: extruded 3D objects.
        bounds: ``(xmin, ymin, xmax, ymax)`` [m].
        background: class id of everything off the listed ground.
    """

    ground: list[tuple[int, np.ndarray]]
    lines: list[tuple[int, np.ndarray, float]]
    prisms: list[Prism]
    bounds: tuple[float, float, float, float]
    background: int


#: per-snapshot values :class:`Actors` computes once (``_name`` in the instance dict)
_CACHED = ("corners", "bound_radius", "foot_radius")


@dataclass
class Actors:
    """Dynamic boxes as a structure of arrays (length ``A``).

    Attributes:
        ids: simulator ids (strings), for bookkeeping.
        cls: semantic class ids ``(A,)``.
        inst: instance ids ``(A,)`` (> 0; 0 is "no instance").
        xy: box centres ``(A, 2)`` [m].
        yaw: headings ``(A,)`` [rad].
        length, width, height: extents ``(A,)`` [m].
        speed: ``(A,)`` [m/s].
    """

    ids: list[str] = field(default_factory=list)
    cls: np.ndarray = field(default_factory=lambda: np.zeros(0, np.int64))
    inst: np.ndarray = field(default_factory=lambda: np.zeros(0, np.int64))
    xy: np.ndarray = field(default_factory=lambda: np.zeros((0, 2)))
    yaw: np.ndarray = field(default_factory=lambda: np.zeros(0))
    length: np.ndarray = field(default_factory=lambda: np.zeros(0))
    width: np.ndarray = field(default_factory=lambda: np.zeros(0))
    height: np.ndarray = field(default_factory=lambda: np.zeros(0))
    speed: np.ndarray = field(default_factory=lambda: np.zeros(0))

    def __len__(self) -> int:
        return len(self.ids)

    def corners(self) -> np.ndarray:
        """Footprint corners ``(A, 4, 2)`` [m] (computed once per snapshot)."""
        c = self.__dict__.get("_corners")
        if c is None:
            c = self._store(
                "corners", geometry.box_corners(self.xy, self.yaw, self.length, self.width)
            )
        return c

    def bound_radius(self) -> np.ndarray:
        """Radius of each box's bounding sphere ``(A,)`` [m] (centre at half height)."""
        r = self.__dict__.get("_bound_radius")
        if r is None:
            r = self._store(
                "bound_radius", geometry.bound_radius(self.length, self.width, self.height)
            )
        return r

    def foot_radius(self) -> np.ndarray:
        """Radius of each footprint's circumscribed circle ``(A,)`` [m]."""
        r = self.__dict__.get("_foot_radius")
        if r is None:
            r = self._store("foot_radius", geometry.foot_radius(self.length, self.width))
        return r

    def prime(self, **values: np.ndarray) -> Actors:
        """Store already computed ``corners``, ``bound_radius`` or ``foot_radius`` (a producer
        that has them anyway saves the recomputation); returns ``self``."""
        for name, value in values.items():
            if name not in _CACHED:
                raise ValueError(f"unknown Actors cache {name!r}; valid: {list(_CACHED)}")
            self._store(name, value)
        return self

    def _store(self, name: str, value: np.ndarray) -> np.ndarray:
        self.__dict__["_" + name] = value
        return value

    def index(self, actor_id: str) -> int:
        return self.ids.index(actor_id)

    @staticmethod
    def concat(parts: list[Actors]) -> Actors:
        parts = [p for p in parts if len(p)]
        if not parts:
            return Actors()
        if len(parts) == 1:
            return parts[0]
        out = Actors(
            ids=[i for p in parts for i in p.ids],
            **{
                k: np.concatenate([getattr(p, k) for p in parts])
                for k in ("cls", "inst", "xy", "yaw", "length", "width", "height", "speed")
            },
        )
        # carry the per-part caches (static parts keep theirs across steps)
        return out.prime(
            **{name: np.concatenate([getattr(p, name)() for p in parts]) for name in _CACHED}
        )


@dataclass(frozen=True)
class EgoState:
    """Ego pose and size: centre ``xy`` [m], ``yaw`` [rad], ``speed`` [m/s], box [m]."""

    xy: np.ndarray
    yaw: float
    speed: float
    length: float
    width: float


@dataclass
class WorldSnapshot:
    """Everything the renderer and the reward see at one time step."""

    time: float
    ego: EgoState
    actors: Actors
