"""The libsumo simulation of one environment (libsumo is one simulation per process)."""

from __future__ import annotations

import functools
import logging
import math
from dataclasses import dataclass
from typing import ClassVar

import libsumo
import numpy as np

from aegis.envs import classes as C
from aegis.envs.geometry import bound_radius, corner_offsets, foot_radius
from aegis.envs.town_build import TownFiles
from aegis.envs.world import Actors

log = logging.getLogger(__name__)

_VEH_VARS = (libsumo.VAR_POSITION, libsumo.VAR_ANGLE, libsumo.VAR_SPEED)
_EGO_VARS = (*_VEH_VARS, libsumo.VAR_DISTANCE)

#: SUMO's default speed-factor distribution for cars: normc(1, 0.1, 0.2, 2)
_SPEED_FACTOR = (1.0, 0.1, 0.2, 2.0)

#: vType id → (semantic class, height [m]).
TYPE_INFO: dict[str, tuple[int, float]] = {
    "ego": (C.CAR, 1.5),
    "car": (C.CAR, 1.5),
    "truck": (C.TRUCK, 3.2),
    "bus": (C.BUS, 3.0),
    "ped": (C.PEDESTRIAN, 1.75),
}
_TYPE_SIZE = {
    "ego": (4.5, 1.8),
    "car": (4.5, 1.8),
    "truck": (8.0, 2.5),
    "bus": (11.0, 2.5),
    "ped": (0.5, 0.5),
}
#: the widest actor type [m]
MAX_ACTOR_WIDTH = max(w for _, w in _TYPE_SIZE.values())


@dataclass
class _Info:
    cls: int
    inst: int
    length: float
    width: float
    height: float
    person: bool

    def __post_init__(self) -> None:
        r, rf, offsets = _box_constants(self.length, self.width, self.height)
        #: (length, width, height, class, instance, bounding-sphere radius, footprint
        #: circle radius) as one row
        self.meta = (self.length, self.width, self.height, float(self.cls), float(self.inst), r, rf)
        self.half_length = 0.5 * self.length
        #: footprint corners relative to the centre, heading along +real
        self.corner_offsets = offsets


@functools.lru_cache(maxsize=32)
def _box_constants(length: float, width: float, height: float) -> tuple[float, float, np.ndarray]:
    """Bounding-sphere radius, footprint circle radius [m] and corner offsets of a box size
    (one per actor type: computed once, not per inserted actor)."""
    offsets = corner_offsets(length, width)
    offsets.flags.writeable = False
    return float(bound_radius(length, width, height)), float(foot_radius(length, width)), offsets


class _ActorTable:
    """The per-actor constants of one set of subscribed ids, in :meth:`SumoSession.read`
    order (vehicles, then persons; the ego and ids the session did not add left out).
    Snapshots taken while the set is unchanged share its (read-only) arrays."""

    def __init__(self, key: tuple, info: dict[str, _Info], veh: dict, per: dict) -> None:
        self.key = key
        self.veh_ids = [v for v in veh if v != "ego" and v in info]
        self.per_ids = [p for p in per if p in info]
        self.ids = self.veh_ids + self.per_ids
        rows = [info[i] for i in self.ids]
        #: back from the reported point to the box centre: half a length for vehicles
        #: (SUMO reports their front bumper), 0 for persons [m]
        self.half_lengths = [0.0 if r.person else r.half_length for r in rows]
        meta = np.array([r.meta for r in rows], dtype=np.float64).reshape(-1, 7).T
        self.arrays = {
            "cls": meta[3].astype(np.int64),
            "inst": meta[4].astype(np.int64),
            "length": meta[0].copy(),
            "width": meta[1].copy(),
            "height": meta[2].copy(),
            "bound_radius": meta[5].copy(),
            "foot_radius": meta[6].copy(),
            "offsets": np.array([r.corner_offsets for r in rows]).reshape(-1, 4),
        }
        for a in self.arrays.values():
            a.flags.writeable = False

    def results(self, veh: dict, per: dict) -> list[dict]:
        """This step's subscription results of :attr:`ids`, in order."""
        res = [veh[v] for v in self.veh_ids]
        return res + [per[p] for p in self.per_ids] if self.per_ids else res


def sumo_yaw(angle_deg: float) -> float:
    """SUMO angle (degrees, 0 = north, clockwise) → yaw [rad] (counter-clockwise from +x)."""
    return math.radians(90.0 - angle_deg)


class SumoSession:
    """Owns the process's libsumo simulation for one town.

    Starting a second session in the same process while one is open raises, because
    ``libsumo.start`` would silently replace the running simulation. Parallel environments
    must live in separate processes (TorchRL ``ParallelEnv`` / multi-process collectors).

    Args:
        town: built town files.
        step_length: simulation step [s].
        junction_collisions: let SUMO also check collisions inside junctions — needed to
            see pedestrians hit on crossings, and ~3 % of an env step; without it the env's
            footprint test still finds vehicles colliding there.
    """

    _active: ClassVar[SumoSession | None] = None

    def __init__(
        self, town: TownFiles, *, step_length: float = 0.1, junction_collisions: bool = True
    ) -> None:
        if step_length <= 0:
            raise ValueError(f"step_length must be > 0 s, got {step_length!r}")
        self.town = town
        self.step_length = float(step_length)
        self.junction_collisions = bool(junction_collisions)
        self._started = False
        self._info: dict[str, _Info] = {}
        self._scripted_speed: dict[str, float] = {}
        self._next_inst = 1
        self.time = 0.0
        self._routes: dict[tuple[str, ...], str] = {}
        self.rng = np.random.default_rng(0)
        self._n_persons = 0
        self._table: _ActorTable | None = None

    def _args(self) -> list[str]:
        return [
            "-n",
            str(self.town.net),
            "-r",
            str(self.town.types),
            "--step-length",
            str(self.step_length),
            "--seed",  # fixed: SUMO draws nothing at random here (see below and reset())
            "0",
            "--collision.action",
            "warn",
            "--collision.check-junctions",
            str(self.junction_collisions).lower(),
            "--collision.mingap-factor",
            "0",
            "--time-to-teleport",
            "-1",
            "--no-step-log",
            "true",
            "--no-warnings",
            "true",
            "--begin",
            "0",
            "--default.action-step-length",
            str(self.step_length),
            # SUMO draws nothing at random (its generator is not reset between episodes):
            # speed factors come from ``rng``, pedestrians do not dawdle
            "--default.speeddev",
            "0",
            "--pedestrian.striping.dawdling",
            "0",
        ]

    def reset(self, seed: int) -> None:
        """Start an episode: an empty road network, episode time 0; ``seed`` seeds :attr:`rng`.

        The first call starts SUMO. After an episode without pedestrians, later calls remove
        every vehicle (waiting ones included) and step once — ~0.3 ms here against ~5 ms
        for ``simulation.load``, which re-reads the network; SUMO's clock keeps running
        (:attr:`time` is the episode's). Trajectories are identical to reloading (checked
        on every scenario). After an episode with pedestrians the simulation is reloaded:
        a pedestrian removed mid-crossing left a DOS2 bus waiting at that crossing forever.
        ``simulation.loadState`` of an empty state saved at 0 s is not used either: SUMO
        1.28 keeps per-edge insertion bookkeeping keyed by simulation time across it, so
        vehicles waiting for insertion in one episode blocked insertions at the same times
        in the next. SUMO draws nothing at random here (``--default.speeddev 0``, no
        pedestrian dawdling): what varies with ``seed`` — actor speed factors, everything
        the scenario places — comes from :attr:`rng`, so an episode does not depend on the
        ones before it.
        """
        active = SumoSession._active
        if active is not None and active is not self:
            raise RuntimeError(
                "libsumo runs one simulation per process and another aegis env holds it; "
                "close() that env first, or run each env in its own process (ParallelEnv)"
            )
        if not self._started:
            libsumo.start(["sumo", *self._args()])
            self._started = True
            SumoSession._active = self
            self._routes.clear()
        elif self._n_persons:
            libsumo.load(self._args())
            self._routes.clear()
        else:
            for vid in libsumo.vehicle.getLoadedIDList():
                libsumo.vehicle.unsubscribe(vid)
                libsumo.vehicle.remove(vid)
            libsumo.simulationStep()
        self.rng = np.random.default_rng(seed)
        self._info.clear()
        self._scripted_speed.clear()
        self._next_inst = 1
        self._n_persons = 0
        self._table = None
        self.time = 0.0

    def close(self) -> None:
        if self._started:
            libsumo.close()
            self._started = False
        if SumoSession._active is self:
            SumoSession._active = None

    # ------------------------------------------------------------------ actors
    def _register(self, vid: str, type_id: str, person: bool) -> None:
        if type_id not in TYPE_INFO:
            raise ValueError(f"unknown actor type {type_id!r}; valid: {sorted(TYPE_INFO)}")
        cls, height = TYPE_INFO[type_id]
        length, width = _TYPE_SIZE[type_id]
        self._info[vid] = _Info(cls, self._next_inst, length, width, height, person)
        self._next_inst += 1
        self._n_persons += person
        self._table = None  # rebuilt on the next read

    def add_vehicle(
        self,
        vid: str,
        route: list[str],
        *,
        type_id: str = "car",
        lane: int = 0,
        pos: float = 0.0,
        speed: float = 0.0,
        speed_mode: int | None = None,
    ) -> None:
        """Insert a vehicle now on ``route`` (edge ids) at ``lane``/``pos`` [m], ``speed`` [m/s]."""
        rid = self._routes.get(tuple(route))
        if rid is None:  # SUMO keeps routes for the whole simulation: one id per edge list
            rid = self._routes[tuple(route)] = f"r{len(self._routes)}"
            libsumo.route.add(rid, route)
        libsumo.vehicle.add(
            vid,
            rid,
            typeID=type_id,
            depart="now",
            departLane=str(lane),
            departPos=f"{pos:.3f}",
            departSpeed=f"{max(speed, 0.0):.3f}",
        )
        libsumo.vehicle.setLaneChangeMode(vid, 0)
        if vid != "ego":
            mean, dev, lo, hi = _SPEED_FACTOR
            f = min(max(float(self.rng.normal(mean, dev)), lo), hi)
            libsumo.vehicle.setSpeedFactor(vid, f)
        if speed_mode is not None:
            libsumo.vehicle.setSpeedMode(vid, speed_mode)
        libsumo.vehicle.subscribe(vid, _EGO_VARS if vid == "ego" else _VEH_VARS)
        self._register(vid, type_id, person=False)

    def add_person(
        self, pid: str, edges: list[str], *, pos: float, arrival: float, speed: float
    ) -> None:
        """A pedestrian walking ``edges`` from ``pos`` to ``arrival`` [m] at ``speed`` [m/s]."""
        libsumo.person.add(pid, edges[0], pos=pos, depart=-3, typeID="ped")
        libsumo.person.appendWalkingStage(pid, edges, arrivalPos=arrival, speed=speed)
        libsumo.person.subscribe(pid, _VEH_VARS)
        self._register(pid, "ped", person=True)

    def add_walker(self, pid: str, edge: str, xy: np.ndarray, yaw: float) -> None:
        """A pedestrian whose position the scenario scripts with :meth:`move_person`."""
        libsumo.person.add(pid, edge, pos=0.0, depart=-3, typeID="ped")
        libsumo.person.appendWaitingStage(pid, 10_000.0)
        libsumo.person.subscribe(pid, _VEH_VARS)
        self._register(pid, "ped", person=True)
        self.move_person(pid, xy, yaw)

    def move_person(self, pid: str, xy: np.ndarray, yaw: float, speed: float = 0.0) -> None:
        """Place a person at ``xy`` [m] facing ``yaw`` [rad] (mapped to the nearest lane);
        ``speed`` [m/s] is what the snapshot reports for it (SUMO's own reading of a moved
        person is a per-step displacement)."""
        self._scripted_speed[pid] = float(speed)
        libsumo.person.moveToXY(
            pid, "", float(xy[0]), float(xy[1]), angle=90.0 - math.degrees(yaw), keepRoute=2
        )

    def step(self) -> None:
        libsumo.simulationStep()
        self.time += self.step_length

    # ------------------------------------------------------------------ state
    def read(self) -> tuple[dict[int, object], Actors]:
        """This step's subscription results of the ego and all other actors as centred
        boxes (with their footprint corners, which the renderer and the collision test both
        need), from one read of SUMO's vehicle subscriptions."""
        veh = libsumo.vehicle.getAllSubscriptionResults()
        ego = veh.get("ego")
        if not ego:
            raise RuntimeError("the ego vehicle is not in the simulation (not inserted or gone)")
        return ego, self._actors(veh)

    def _actors(self, veh: dict[str, dict[int, object]]) -> Actors:
        per = libsumo.person.getAllSubscriptionResults() if self._n_persons else {}
        key = (tuple(veh), tuple(per))
        t = self._table
        if t is None or t.key != key:
            t = self._table = _ActorTable(key, self._info, veh, per)
        P, A, V = libsumo.VAR_POSITION, libsumo.VAR_ANGLE, libsumo.VAR_SPEED
        scripted = self._scripted_speed
        rad, cos, sin = math.radians, math.cos, math.sin
        rows, heading, placed = [], [], []
        results = t.results(veh, per)
        for i, (res, vid, hl) in enumerate(zip(results, t.ids, t.half_lengths, strict=True)):
            if res:
                x, y = res[P]
                if x > -1e8:  # else not yet placed: SUMO's INVALID_DOUBLE_VALUE (-2**30)
                    yaw = rad(90.0 - res[A])
                    c, s = cos(yaw), sin(yaw)
                    rows.append((x - hl * c, y - hl * s, yaw, scripted.get(vid, res[V])))
                    heading.append(complex(c, s))
                    placed.append(i)
        if not rows:
            return Actors()
        m = np.array(rows, dtype=np.float64)  # (A, 4): x, y, yaw, speed
        xy = np.ascontiguousarray(m[:, :2])
        const = t.arrays
        ids = t.ids
        if len(placed) < len(ids):
            ids = [ids[i] for i in placed]
            const = {k: v[placed] for k, v in const.items()}
        # corners = centre + e^{i·yaw} · (along + i·across), as (x, y) pairs
        z = xy.view(np.complex128) + np.array(heading)[:, None] * const["offsets"]
        out = Actors(
            ids=ids,
            cls=const["cls"],
            inst=const["inst"],
            xy=xy,
            yaw=m[:, 2],
            length=const["length"],
            width=const["width"],
            height=const["height"],
            speed=m[:, 3],
        )
        return out.prime(
            corners=z.view(np.float64).reshape(-1, 4, 2),
            bound_radius=const["bound_radius"],
            foot_radius=const["foot_radius"],
        )

    def ego_collided(self) -> bool:
        """True when SUMO's own collision list names the ego this step."""
        return any("ego" in (c.collider, c.victim) for c in libsumo.simulation.getCollisions())
