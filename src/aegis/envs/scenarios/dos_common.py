"""Shared machinery of the four Drive-in-Occlusion (DOS) scenarios (after ReasonNet's DOS).

Each DOS scenario has a seeded table of 25 cases (geometry, speeds, timing); cases 0–4 are
the training cases and 5–24 the evaluation cases, as in ReasonNet and the paper. A hidden
actor (pedestrian or vehicle) is released by a *trigger*: when the ego, at its current speed,
would reach the conflict point after ``timing`` × the actor's own travel time to it. Three
cameras: front and ±60°.
"""

from __future__ import annotations

from typing import Any, ClassVar, Literal

import libsumo
import numpy as np

from aegis.envs import classes as C
from aegis.envs.geometry import Path, polyline_intersection
from aegis.envs.scenarios.base import Scenario, route_path
from aegis.envs.sumo_session import SumoSession
from aegis.envs.world import Actors, WorldSnapshot

N_CASES = 25
TRAIN_CASES = tuple(range(5))
EVAL_CASES = tuple(range(5, N_CASES))

CaseSpec = int | Literal["train", "eval"]


class DOSScenario(Scenario):
    """Base of ``dos1``–``dos4``: case table, trigger, signal control and a cautious expert.

    Args:
        case: a case index in [0, 25), or ``"train"`` / ``"eval"`` to draw a case of that
            split at every reset.
    """

    family = "dos"
    rig = "tri"
    n_cases = N_CASES
    case_seed: ClassVar[int]
    ego_lane_index: ClassVar[int] = 1  # 1 = right driving lane, 2 = left

    def __init__(
        self, *, town: str = "train", case: CaseSpec = "train", config: dict[str, Any] | None = None
    ) -> None:
        self._case_spec = case
        super().__init__(town=town, case=0 if isinstance(case, str) else case, config=config)
        if isinstance(case, str):
            if case not in ("train", "eval"):
                raise ValueError(f"case must be an int in [0, 25), 'train' or 'eval', got {case!r}")
            self.case = None
        self.cases = self.case_table()

    @classmethod
    def default_config(cls) -> dict[str, Any]:
        cfg = super().default_config()
        cfg.update(time_limit=250, goal_after=15.0)
        cfg["reward"]["idle"] = -0.2
        return cfg

    # ---------------------------------------------------------------- cases
    def case_table(self) -> list[dict[str, float]]:
        """The scenario's 25 cases, generated from :attr:`case_seed` (part of the scenario)."""
        rng = np.random.default_rng(self.case_seed)
        return [self.make_case(rng) for _ in range(N_CASES)]

    def make_case(self, rng: np.random.Generator) -> dict[str, float]:
        raise NotImplementedError

    def split_cases(self) -> tuple[int, ...]:
        return TRAIN_CASES if self._case_spec == "train" else EVAL_CASES

    # ---------------------------------------------------------------- geometry
    def ego_route(self) -> list[str]:
        return ["SM", "MC", "CN"]

    def ego_lane(self) -> int:
        return self.ego_lane_index

    def setup(self) -> None:
        cn = self.net.getEdge("CN").getLanes()[self.path_lanes[-1]]
        goal_pt = Path(np.asarray(cn.getShape())).point_at(self.config["goal_after"])
        self._goal_s = float(self.path.project(goal_pt[None])[0][0])
        self._sm_len = self.net.getEdge("SM").getLength()

    def goal_s(self) -> float:
        return self._goal_s

    def conflict(self, other: Path) -> tuple[float, float]:
        """Arc lengths (ego path, other path) [m] where ``other`` crosses the ego's path."""
        hit = polyline_intersection(self.path.points, other.points)
        if hit is None:
            raise RuntimeError(f"{self.name}: actor path does not cross the ego path")
        return float(self.path.project(hit[None])[0][0]), float(other.project(hit[None])[0][0])

    def lane_point(self, edge: str, lane: int, pos: float) -> tuple[np.ndarray, float]:
        shape = Path(np.asarray(self.net.getEdge(edge).getLanes()[lane].getShape()))
        return shape.point_at(pos), shape.heading_at(pos)

    # ---------------------------------------------------------------- reset / control
    def populate(self, sim: SumoSession, rng: np.random.Generator) -> None:
        idx = self.case if self.case is not None else int(rng.choice(self.split_cases()))
        self.active_case = idx
        self.params = dict(self.cases[idx])
        v0 = self.params["ego_speed"]
        start = self._sm_len - self.params["ego_start"]
        sim.add_vehicle(
            "ego",
            self.ego_route(),
            type_id="ego",
            lane=self.ego_lane(),
            pos=start,
            speed=v0,
            speed_mode=0,
        )
        self._triggered = False
        self.walker = None
        self.place(sim, rng)

    def place(self, sim: SumoSession, rng: np.random.Generator) -> None:
        """Insert the occluders (and pre-placed actors) of the case."""

    def release(self, sim: SumoSession) -> None:
        """Insert the hidden actor (called once, at the trigger)."""

    def hidden_travel_time(self) -> float:
        """Time the hidden actor needs from its spawn to the conflict point [s]."""
        raise NotImplementedError

    def conflict_s(self) -> float:
        """Ego-path arc length of the conflict point [m]."""
        raise NotImplementedError

    def control(self, sim: SumoSession, world: WorldSnapshot, step: int) -> None:
        walker = getattr(self, "walker", None)
        if walker is not None and self._triggered:
            walker.advance(sim)
        if self._triggered:
            return
        s_ego = float(self.path.project(world.ego.xy[None])[0][0])
        dist = self.conflict_s() - s_ego
        v = max(world.ego.speed, 1.0)
        if dist / v <= self.params["timing"] * self.hidden_travel_time() or dist < 5.0:
            self._triggered = True
            self.release(sim)

    def set_signals(self, *, ns_green: bool) -> None:
        """Green for the ego's N–S axis, red for the E–W roads and the crosswalks."""
        links = libsumo.trafficlight.getControlledLinks("C")
        state = []
        for group in links:
            in_lane = group[0][0] if group else ""
            edge = in_lane.rsplit("_", 1)[0]
            state.append("G" if ns_green and edge in ("MC", "NC") else "r")
        libsumo.trafficlight.setRedYellowGreenState("C", "".join(state))

    # ---------------------------------------------------------------- expert
    def expert_action(self, world: WorldSnapshot, s_ego: float) -> float:
        """Cautious driver with privileged state: brake when any actor's constant-velocity
        prediction meets the ego's within 4 s, else cruise at 7 m/s (6 m/s near occluders)."""
        ego, a = world.ego, world.actors
        v = ego.speed
        cruise = 7.0
        if len(a):
            ts = np.arange(0.0, 4.01, 0.25)
            ego_s = s_ego + v * ts  # (T,)
            vel = a.speed[:, None] * np.stack([np.cos(a.yaw), np.sin(a.yaw)], axis=1)
            fut = a.xy[None] + ts[:, None, None] * vel[None]  # (T, A, 2)
            fs, fd = self.path.project(fut.reshape(-1, 2))
            fs, fd = fs.reshape(len(ts), -1), fd.reshape(len(ts), -1)
            lat = np.abs(fd) < 0.5 * (a.width + ego.width)[None] + 0.4
            lon = np.abs(fs - ego_s[:, None]) < 0.5 * (a.length + ego.length)[None] + 1.0
            hit = lat & lon & (a.speed > 0.2)[None]
            if hit.any():
                t_hit = float(ts[np.argmax(hit.any(axis=1))])
                if t_hit < 2.5:
                    return -1.0
                cruise = min(cruise, 3.0)
        return self.speed_to_action(v, cruise)


class Walker:
    """A pedestrian scripted along a polyline at constant speed (a SUMO person moved with
    ``moveToXY``, so SUMO's crossing-collision check still sees it)."""

    def __init__(self, pid: str, path: Path, speed: float) -> None:
        self.pid, self.path, self.speed, self.s = pid, path, float(speed), 0.0

    def spawn(self, sim: SumoSession, edge: str) -> None:
        sim.add_walker(self.pid, edge, self.path.point_at(0.0), self.path.heading_at(0.0))

    def advance(self, sim: SumoSession) -> None:
        self.s = min(self.s + self.speed * sim.step_length, self.path.length)
        moving = self.speed if self.s < self.path.length else 0.0
        sim.move_person(self.pid, self.path.point_at(self.s), self.path.heading_at(self.s), moving)


class PedestrianDOS(DOSScenario):
    """A DOS scenario whose hidden actor is a pedestrian crossing at the mid-block crossing
    ``M``: subclasses say where it starts (:meth:`walk_start`)."""

    pedestrians = True

    def walk_start(self) -> tuple[str, float, bool]:
        """(sidewalk edge, position on it [m], whether it starts on the east side)."""
        raise NotImplementedError

    def setup(self) -> None:
        super().setup()
        self._cross = crossing_path(self.net, "M")

    def _walk(self) -> Path:
        edge, pos, from_east = self.walk_start()
        start, _ = self.lane_point(edge, 0, pos)
        return walk_path(start, self._cross, from_east=from_east)

    def populate(self, sim: SumoSession, rng: np.random.Generator) -> None:
        super().populate(sim, rng)
        self._s_conf, s_on = self.conflict(self._walk())
        self._ped_time = s_on / self.params["ped_speed"]

    def conflict_s(self) -> float:
        return self._s_conf

    def hidden_travel_time(self) -> float:
        return self._ped_time

    def release(self, sim: SumoSession) -> None:
        self.walker = Walker("ped", self._walk(), self.params["ped_speed"])
        self.walker.spawn(sim, self.walk_start()[0])


def parked_actor(xy: np.ndarray, yaw: float, inst: int, *, van: bool) -> Actors:
    """One static parked vehicle (class car; vans are taller)."""
    length, width, height = (5.2, 2.0, 2.2) if van else (4.5, 1.8, 1.5)
    return Actors(
        ids=[f"parked{inst}"],
        cls=np.array([C.CAR]),
        inst=np.array([inst]),
        xy=np.asarray(xy, dtype=np.float64)[None],
        yaw=np.array([yaw]),
        length=np.array([length]),
        width=np.array([width]),
        height=np.array([height]),
        speed=np.zeros(1),
    )


def crossing_path(net, node: str) -> Path:
    """Centre line of the pedestrian crossing at ``node``."""
    for e in net.getEdges(withInternal=True):
        if e.getFunction() == "crossing" and e.getID().startswith(f":{node}_c"):
            return Path(np.asarray(e.getLanes()[0].getShape()))
    raise RuntimeError(f"no crossing at node {node!r}")


def walk_path(start: np.ndarray, cross: Path, *, from_east: bool) -> Path:
    """Sidewalk point → near end of the crossing → far end."""
    a, b = cross.points[0], cross.points[-1]
    if (a[0] > b[0]) != from_east:
        a, b = b, a
    return Path(np.stack([start, a, b]))


__all__ = [
    "EVAL_CASES",
    "N_CASES",
    "TRAIN_CASES",
    "DOSScenario",
    "Walker",
    "crossing_path",
    "parked_actor",
    "route_path",
    "walk_path",
]
