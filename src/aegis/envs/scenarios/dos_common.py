"""Shared machinery of the four Drive-in-Occlusion (DOS) scenarios (after ReasonNet's DOS).

Each DOS scenario has a seeded table of 25 cases (geometry, speeds, timing); cases 0–4 are
the training cases and 5–24 the evaluation cases, as in ReasonNet and the paper. Three
cameras: front and ±60°.

**How the hidden actor is timed** (why blind driving fails). A hidden actor (pedestrian or
vehicle) follows a fixed path that crosses the ego's path at the *conflict point*. It is in
the scene from the first step. Until it reaches its *commit point* — the point where it
leaves the occluder's shadow (the kerb of the ego's lane for a pedestrian, the stop line for
a vehicle) — it keeps adapting its speed to the ego, as CARLA's scenario runner adapts a
hidden actor's start: it aims to reach the conflict point ``timing`` × the time the ego's
box centre needs to get there, predicted from the ego's speed *and acceleration* (capped at
the ego's top speed). From the commit point on it keeps the speed it committed with — on
schedule for the meeting, floored at half its case speed — whatever the ego does.

So a driver that ignores the cameras arrives with the actor, at any constant throttle, and
crashes; a driver that slows near the occluders makes the actor emerge while it is still
far enough away to stop, and a driver that reacts when the actor appears stops in time. An
actor that can no longer make the meeting (the ego came too fast for its top speed) stops
and waits until the ego has passed: it never walks or drives into the side of an ego that is
already across its path.

**An ego that stops for it releases it.** A stopped ego has no predicted arrival, so an
actor that has not committed would stand with it until the time limit. Instead, once the
ego has stood (speed below :data:`STOPPED_SPEED`) with its front bumper between
``release.gap`` and ``release.within`` metres before the conflict point for ``release.after``
seconds (drawn per episode from that range), the actor commits and crosses at its case
speed, as a pedestrian at the kerb or a car at the stop line goes when the car beside it
waits. Farther away, standing releases nothing: waiting at the start and then driving
blind still meets the actor.
"""

from __future__ import annotations

import math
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
#: a committed actor keeps the speed it committed with, on schedule for the meeting; it is
#: floored only at this share of the case's walking / driving speed, so that it does not
#: crawl. (Floored at the full case speed, an actor whose schedule was slower — a coasting
#: ego — ran ahead of it and crossed in front: holding the throttle at 0 reached the goal
#: in 15–80 % of the cases of every DOS scenario.)
COMMITTED_FLOOR = 0.5
#: below this speed [m/s] the ego counts as standing (for the release, module docstring)
STOPPED_SPEED = 0.1
CaseSpec = int | Literal["train", "eval"]


class DOSScenario(Scenario):
    """Base of ``dos1``–``dos4``: case table, the hidden actor's timing (module docstring),
    signal control and a cautious expert.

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
        self,
        *,
        town: str | int = "train",
        case: CaseSpec = "train",
        config: dict[str, Any] | None = None,
    ) -> None:
        self._case_spec = case
        super().__init__(town=town, case=0 if isinstance(case, str) else case, config=config)
        if isinstance(case, str):
            if case not in ("train", "eval"):
                raise ValueError(f"case must be an int in [0, 25), 'train' or 'eval', got {case!r}")
            self.case = None
        after = self.config["release"]["after"]
        ok = isinstance(after, (list, tuple)) and len(after) == 2 and 0.0 <= after[0] <= after[1]
        if after is not None and not ok:
            raise ValueError(f"release.after must be null or [lo, hi] seconds, got {after!r}")
        self.cases = self.case_table()
        self._timing_scale = 1.0
        self._timing_range: tuple[float, float] | None = None

    @classmethod
    def default_config(cls) -> dict[str, Any]:
        cfg = super().default_config()
        cfg.update(time_limit=300, goal_after=15.0)
        # the scripted driver's speeds: it cruises at ``cruise``, and at ``cruise_past`` once
        # its box centre is past the conflict point (the crosswalk / junction beside the
        # occluder); seeing only what the cameras show (``expert_action``'s ``seen``), it
        # keeps to at most ``approach_speed`` within ``approach_distance`` before the conflict
        # point, so that an actor leaving the shadow is seen in time to stop
        cfg["expert"] = {
            "cruise": 7.0,  # [m/s]
            "cruise_past": 7.0,  # [m/s]
            "approach_speed": 5.0,  # [m/s]
            "approach_distance": 40.0,  # [m]
        }
        cfg["reward"]["idle"] = -0.2
        # an ego standing this close before the conflict point for ``after`` seconds (drawn
        # per episode from the range; null: never) releases the actor (module docstring)
        cfg["release"] = {
            "after": [1.0, 3.0],  # [s]
            "within": 20.0,  # [m] front bumper to the conflict point, at most
            "gap": 1.5,  # [m] ... and at least
        }
        return cfg

    @property
    def timing_scale(self) -> float:
        """The hidden actor's ``timing`` of every case is multiplied by this at each reset
        (a training curriculum, ``env.timing_curriculum``): < 1 makes it cross before the
        ego arrives; 1 = the case table's own."""
        return self._timing_scale

    @timing_scale.setter
    def timing_scale(self, value: float) -> None:
        if not 0.0 < value <= 1.0:
            raise ValueError(f"timing_scale must be in (0, 1], got {value!r}")
        self._timing_scale = float(value)

    @property
    def timing_range(self) -> tuple[float, float] | None:
        """None, or (lo, hi): each reset draws the timing scale uniformly from [lo, hi] with
        the episode's generator (``env.timing_draw``), in place of :attr:`timing_scale`."""
        return self._timing_range

    @timing_range.setter
    def timing_range(self, value: tuple[float, float] | None) -> None:
        if value is not None:
            lo, hi = (float(v) for v in value)
            if not 0.0 < lo <= hi <= 1.0:
                raise ValueError(
                    f"timing_range must be (lo, hi) with 0 < lo <= hi <= 1, got {value!r}"
                )
            value = (lo, hi)
        self._timing_range = value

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
        scale = self.timing_scale
        if self.timing_range is not None:
            scale = float(rng.uniform(*self.timing_range))
        self.params["timing"] *= scale
        start = self._sm_len - self.params["ego_start"]
        sim.add_vehicle(
            "ego",
            self.ego_route(),
            type_id="ego",
            lane=self.ego_lane(),
            pos=start,
            speed=self.params["ego_speed"],
            speed_mode=0,
        )
        self._v_prev: float | None = None
        self.place(sim, rng)
        self.hidden = self.spawn_hidden(sim)
        after = self.config["release"]["after"]
        self._release_after = math.inf if after is None else float(rng.uniform(*after))
        self._stood = 0.0

    def place(self, sim: SumoSession, rng: np.random.Generator) -> None:
        """Insert the occluders (and other pre-placed actors) of the case."""

    def spawn_hidden(self, sim: SumoSession) -> HiddenActor:
        """Insert the hidden actor at its start and return its controller."""
        raise NotImplementedError

    @property
    def hidden_id(self) -> str:
        """Simulator id of the hidden actor."""
        return self.hidden.aid

    def control(self, sim: SumoSession, world: WorldSnapshot, step: int) -> None:
        ego = world.ego
        dt = sim.step_length
        accel = 0.0 if self._v_prev is None else (ego.speed - self._v_prev) / dt
        self._v_prev = ego.speed
        s_ego = float(self.path.project(ego.xy[None])[0][0])
        to_conflict = self.hidden.ego_s_conflict - (s_ego + self.hidden.meet_at)
        t_ego = arrival_time(to_conflict, ego.speed, accel, v_max=self.config["ego"]["max_speed"])
        rel = self.config["release"]
        bumper_gap = self.hidden.ego_s_conflict - (s_ego + 0.5 * ego.length)
        near = rel["gap"] <= bumper_gap <= rel["within"]
        self._stood = self._stood + dt if ego.speed < STOPPED_SPEED and near else 0.0
        if self._stood >= self._release_after:
            self.hidden.release()
        self.hidden.advance(sim, world, t_ego, dt)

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
    def expert_action(
        self, world: WorldSnapshot, s_ego: float, *, seen: np.ndarray | None = None
    ) -> float:
        """Cautious driver: full brake when a moving actor's constant-velocity prediction
        meets the ego's within 2.5 s, 3 m/s when within 4 s, else cruise at the config's
        ``expert.cruise`` (7 m/s by default; ``expert.cruise_past`` once past the conflict
        point).

        Args:
            seen: ``None``: privileged — every actor counts, also one behind an occluder;
                a boolean mask over ``world.actors``: only the actors the cameras showed
                (the env's ``teacher="seen"``), and within ``expert.approach_distance`` of
                the conflict point the cruise is at most ``expert.approach_speed``: the
                driver slows where an actor may come out of the shadow instead of seeing it
                coming.
        """
        ego, a = world.ego, world.actors
        v = ego.speed
        speeds = self.config["expert"]
        to_conflict = self.hidden.ego_s_conflict - s_ego
        cruise = speeds["cruise"] if to_conflict > 0.0 else speeds["cruise_past"]
        moving = a.speed > 0.2
        if seen is not None:
            if seen.shape != (len(a),):
                raise ValueError(f"seen must be a mask over {len(a)} actors, got {seen.shape}")
            moving = moving & seen
            if 0.0 < to_conflict < speeds["approach_distance"]:
                cruise = min(cruise, speeds["approach_speed"])
        if moving.any():
            ts = np.arange(0.0, 4.01, 0.25)
            ego_s = s_ego + v * ts  # (T,)
            vel = a.speed[:, None] * np.stack([np.cos(a.yaw), np.sin(a.yaw)], axis=1)
            fut = a.xy[None] + ts[:, None, None] * vel[None]  # (T, A, 2)
            fs, fd = self.path.project(fut.reshape(-1, 2))
            fs, fd = fs.reshape(len(ts), -1), fd.reshape(len(ts), -1)
            lat = np.abs(fd) < 0.5 * (a.width + ego.width)[None] + 0.4
            lon = np.abs(fs - ego_s[:, None]) < 0.5 * (a.length + ego.length)[None] + 1.0
            hit = lat & lon & moving[None]
            if hit.any():
                t_hit = float(ts[np.argmax(hit.any(axis=1))])
                if t_hit < 2.5:
                    return -1.0
                cruise = min(cruise, 3.0)
        return self.speed_to_action(v, cruise)


def arrival_time(dist: float, v: float, accel: float, *, v_max: float) -> float:
    """Time [s] to cover ``dist`` [m] from speed ``v`` [m/s] at constant ``accel`` [m/s²]
    up to ``v_max`` [m/s]; ``inf`` when the motion stops first, never starts, or the point is
    not ahead (``dist <= 0``: no meeting to plan for)."""
    if dist <= 0.0:
        return math.inf
    if accel > 1e-3:
        t_cap = max(v_max - v, 0.0) / accel
        d_cap = v * t_cap + 0.5 * accel * t_cap * t_cap
        if dist <= d_cap:
            return (-v + math.sqrt(v * v + 2.0 * accel * dist)) / accel
        return t_cap + (dist - d_cap) / v_max
    if accel < -1e-3:
        d_stop = v * v / (-2.0 * accel)
        if dist >= d_stop:
            return math.inf
        return (v - math.sqrt(max(v * v + 2.0 * accel * dist, 0.0))) / -accel
    return dist / v if v > 1e-3 else math.inf


class HiddenActor:
    """The occluded actor of a DOS case on its path (see the module docstring).

    Args:
        aid: simulator id.
        path: its path [m].
        s_conflict: arc length on ``path`` of the conflict point [m].
        s_commit: arc length where it leaves the occluder's shadow [m].
        ego_s_conflict: arc length of the conflict point on the ego's path [m].
        timing: it aims to reach the conflict point at ``timing`` × the ego's predicted
            arrival there [1]; < 1 means just before the ego.
        meet_at: the point of the ego it aims at, ahead of the box centre [m]: the front
            bumper for a slow pedestrian, the middle of the ego's side for a fast car (which
            is in the ego's path only for a fraction of a second).
        v_max: top speed while adapting [m/s].
        v_min: least speed once committed [m/s].
        v_case: the case's walking / driving speed [m/s], kept once released.
        accel: speed change limit [m/s²].
        pedestrian: moved by the scenario (``moveToXY``) rather than driven by SUMO.
    """

    def __init__(
        self,
        aid: str,
        path: Path,
        *,
        s_conflict: float,
        s_commit: float,
        ego_s_conflict: float,
        timing: float,
        v_max: float,
        v_min: float,
        v_case: float,
        accel: float,
        pedestrian: bool,
        meet_at: float,
        s0: float = 0.0,
    ) -> None:
        if not 0.0 <= s_commit <= s_conflict:
            raise ValueError(f"{aid}: need 0 <= s_commit <= s_conflict, got {s_commit!r}")
        self.aid, self.path, self.pedestrian = aid, path, pedestrian
        self.s_conflict, self.s_commit, self.ego_s_conflict = s_conflict, s_commit, ego_s_conflict
        self.timing, self.v_max, self.v_min, self.accel = timing, v_max, v_min, accel
        self.v_case, self.meet_at = v_case, meet_at
        self.s, self.v = float(s0), 0.0
        self.committed = False
        #: released by a standing ego (:meth:`release`): it goes at its case speed
        self.released = False
        #: simulation time at which it reached the conflict point [s] (None: not yet)
        self.reached_at: float | None = None

    def target_speed(self, t_ego: float) -> float:
        """Speed [m/s] that meets the ego at the conflict point, 0 when no meeting is
        possible (the ego stops first or is already there)."""
        if self.released:
            return self.v_case
        if self.committed:
            return max(self.v, self.v_min)
        if not math.isfinite(t_ego):
            return 0.0
        remaining = self.s_conflict - self.s
        return remaining / max(self.timing * t_ego, 1e-3)

    def release(self) -> None:
        """The ego stands for it: an actor not yet committed commits and goes at its case
        speed (a committed one keeps its schedule)."""
        if not self.committed:
            self.committed = self.released = True

    def advance(self, sim: SumoSession, world: WorldSnapshot, t_ego: float, dt: float) -> None:
        """Set this step's speed from the ego's predicted arrival ``t_ego`` [s]."""
        if not self.pedestrian:
            if self.aid not in world.actors.ids:
                return  # not inserted yet
            i = world.actors.index(self.aid)
            self.s = float(self.path.project(world.actors.xy[i : i + 1])[0][0])
        if not self.committed and self.s >= self.s_commit and math.isfinite(t_ego):
            # commit only on schedule: an actor too late for the meeting waits instead
            self.committed = self.target_speed(t_ego) <= self.v_max
        want = min(self.target_speed(t_ego), self.v_max)
        if not self.committed and self.s >= self.s_commit:
            want = 0.0
        dv = min(max(want - self.v, -self.accel * dt), self.accel * dt)
        self.v = max(self.v + dv, 0.0)
        if self.reached_at is None and self.s >= self.s_conflict:
            self.reached_at = sim.time
        if self.pedestrian:
            self.s = min(self.s + self.v * dt, self.path.length)
            moving = self.v if self.s < self.path.length else 0.0
            xy, yaw = self.path.point_at(self.s), self.path.heading_at(self.s)
            sim.move_person(self.aid, xy, yaw, moving)
        else:
            libsumo.vehicle.setSpeed(self.aid, self.v)


class PedestrianDOS(DOSScenario):
    """A DOS scenario whose hidden actor is a pedestrian crossing at the mid-block crossing
    ``M``: subclasses say where it starts (:meth:`walk_start`). It commits at ``emerge``
    metres (case parameter) beyond the kerb of the ego's lane."""

    pedestrians = True

    def walk_start(self) -> tuple[str, float, bool]:
        """(sidewalk edge, position on it [m], whether it starts on the east side)."""
        raise NotImplementedError

    def setup(self) -> None:
        super().setup()
        self._cross = crossing_path(self.net, "M")
        self._half_lane = 0.5 * self.net.getEdge("SM").getLanes()[self.ego_lane()].getWidth()

    def _walk(self) -> Path:
        edge, pos, from_east = self.walk_start()
        start, _ = self.lane_point(edge, 0, pos)
        return walk_path(start, self._cross, from_east=from_east)

    def spawn_hidden(self, sim: SumoSession) -> HiddenActor:
        p = self.params
        walk = self._walk()
        s_conf_ego, s_conf = self.conflict(walk)
        # commit where the walk comes within (half a lane + emerge) of the ego's lane centre
        ss = np.arange(0.0, s_conf, 0.05)
        _, lat = self.path.project(walk.point_at(ss))
        out = (np.abs(lat) > self._half_lane + p["emerge"]).nonzero()[0]
        s_commit = float(ss[out[-1]]) if out.size else 0.0
        hidden = HiddenActor(
            "ped",
            walk,
            s_conflict=s_conf,
            s_commit=s_commit,
            ego_s_conflict=s_conf_ego,
            timing=p["timing"],
            v_max=4.0,
            v_min=COMMITTED_FLOOR * p["ped_speed"],
            v_case=p["ped_speed"],
            accel=4.0,
            pedestrian=True,
            meet_at=2.25,
        )
        sim.add_walker("ped", self.walk_start()[0], walk.point_at(0.0), walk.heading_at(0.0))
        return hidden


class VehicleDOS(DOSScenario):
    """A DOS scenario whose hidden actor is a car on ``hidden_route`` that commits at the
    stop line of its first edge (then runs through the junction at constant speed)."""

    def hidden_route(self) -> tuple[list[str], int, float]:
        """(edges, lane index, start: distance before the stop line [m])."""
        raise NotImplementedError

    def spawn_hidden(self, sim: SumoSession) -> HiddenActor:
        edges, lane, start = self.hidden_route()
        path, _ = route_path(self.net, edges, lane)
        s_conf_ego, s_conf = self.conflict(path)
        stop_line = self.net.getEdge(edges[0]).getLanes()[lane].getLength()
        pos = stop_line - start
        sim.add_vehicle("hidden", edges, type_id="car", lane=lane, pos=pos, speed=0.0, speed_mode=0)
        return HiddenActor(
            "hidden",
            path,
            s_conflict=s_conf,
            s_commit=min(stop_line, s_conf),
            ego_s_conflict=s_conf_ego,
            timing=self.params["timing"],
            v_max=20.0,
            v_min=COMMITTED_FLOOR * self.params["hidden_speed"],
            v_case=self.params["hidden_speed"],
            accel=6.0,
            pedestrian=False,
            meet_at=0.0,
            s0=pos - 2.25,
        )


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
    """Sidewalk point → near end of the crossing → far end → 2 m on into the far sidewalk
    (off the carriageway: a pedestrian who has crossed does not stand at the kerb)."""
    a, b = cross.points[0], cross.points[-1]
    if (a[0] > b[0]) != from_east:
        a, b = b, a
    beyond = b + 2.0 * (b - a) / np.linalg.norm(b - a)
    return Path(np.stack([start, a, b, beyond]))


__all__ = [
    "EVAL_CASES",
    "N_CASES",
    "TRAIN_CASES",
    "DOSScenario",
    "HiddenActor",
    "PedestrianDOS",
    "VehicleDOS",
    "arrival_time",
    "crossing_path",
    "parked_actor",
    "route_path",
    "walk_path",
]
