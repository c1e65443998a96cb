"""Unprotected left turn (paper §Scenario design, after Wu et al. 2022)."""

from __future__ import annotations

from typing import Any

import libsumo
import numpy as np

from aegis.envs.geometry import Path, polyline_intersection
from aegis.envs.scenarios.base import Scenario, route_path
from aegis.envs.sumo_session import SumoSession
from aegis.envs.world import WorldSnapshot


class LeftTurn(Scenario):
    """The ego turns left across a stream of oncoming vehicles that drive at 3–5 m/s and do
    not yield (SUMO speed mode 0: no right of way, constant speed). Platoons with short
    headways alternate with gaps wide enough to turn; the goal lies 12 m into the exit road.
    Camera yawed 30° left.
    """

    name = "left_turn"
    env_id = "aegis/LeftTurn-v0"
    family = "left_turn"
    rig = "left30"

    @classmethod
    def default_config(cls) -> dict[str, Any]:
        cfg = super().default_config()
        cfg["reward"]["idle"] = -0.2
        cfg.update(
            time_limit=300,
            oncoming={
                "speed": [3.0, 5.0],
                "platoon": [2, 4],
                "headway": [1.5, 2.2],
                "gap": [6.0, 10.0],
                "first_arrival": [1.0, 4.0],
            },
            # [m/s], [vehicles], [s], [s], first vehicle at the conflict point [s]
            # the ego's box centre to the first conflict point [m], its speed [m/s]: measured
            # to the conflict, not to the stop line, so that a blind driver needs the same
            # time to reach the stream in every town
            start_distance=[24.0, 32.0],
            start_speed=[0.0, 3.0],
            goal_after=12.0,  # [m] into the exit edge
        )
        return cfg

    def ego_route(self) -> list[str]:
        return ["SC", "CW"]

    def ego_lane(self) -> int:
        return len(self.net.getEdge("SC").getLanes()) - 1  # leftmost driving lane

    def setup(self) -> None:
        edge = self.net.getEdge("NC")
        self._on_lanes = [
            ln.getIndex()
            for ln in edge.getLanes()
            if "pedestrian" not in ln.getPermissions() or len(ln.getPermissions()) > 1
        ]
        self._on_paths = {}
        self._conflicts = {}
        for lane in self._on_lanes:
            p, _ = route_path(self.net, ["NC", "CS"], lane)
            self._on_paths[lane] = p
            hit = polyline_intersection(self.path.points, p.points)
            if hit is None:
                raise RuntimeError(f"left-turn path does not cross oncoming lane {lane}")
            self._conflicts[lane] = (
                float(self.path.project(hit[None])[0][0]),
                float(p.project(hit[None])[0][0]),
            )
        exit_lane = self.net.getEdge("CW").getLanes()[self.path_lanes[-1]]
        shape = np.asarray(exit_lane.getShape())
        goal_pt = Path(shape).point_at(self.config["goal_after"])
        self._goal_s = float(self.path.project(goal_pt[None])[0][0])
        self._nc_len = edge.getLength()

    def goal_s(self) -> float:
        return self._goal_s

    def populate(self, sim: SumoSession, rng: np.random.Generator) -> None:
        c = self.config
        oc = c["oncoming"]
        s_first = min(conf[0] for conf in self._conflicts.values())
        ego_pos = s_first - rng.uniform(*c["start_distance"]) + 2.25  # SUMO places the front
        ego_speed = rng.uniform(*c["start_speed"])
        v = float(rng.uniform(*oc["speed"]))
        # long enough for a car spawned at the end of the oncoming edge to be past every
        # conflict point when the ego appears
        warm = max(conf[1] for conf in self._conflicts.values()) - (self._nc_len - 2.0)
        warm = round(max(warm / v, 0.0) + 1.0, 1)
        horizon = warm + c["time_limit"] * c["step_length"]
        # one stream (each platoon in a random lane), timed so that its first vehicle meets a
        # hurried ego in the junction. ``t`` is a vehicle's arrival at its own lane's conflict
        # point after the ego appears, shifted by the time a hurried ego (6 m/s) needs from
        # the first conflict point to that lane's; spawns happen at the start of the oncoming
        # edge (front 4.5 m in). The stream runs ``warm`` seconds before the ego appears, so
        # vehicles that are already inside the junction then are really there (an edge
        # position cannot place them) — in a large junction as in a small one.
        self._schedule: list[tuple[float, int]] = []
        t = float(rng.uniform(*oc["first_arrival"]))
        while t < horizon:
            lane = int(rng.choice(self._on_lanes))
            s_ego_conf, s_on_conf = self._conflicts[lane]
            lead_time = (s_on_conf - 4.5) / v - (s_ego_conf - s_first) / 6.0
            for _ in range(int(rng.integers(oc["platoon"][0], oc["platoon"][1] + 1))):
                self._schedule.append((warm + t - lead_time, lane))
                t += float(rng.uniform(*oc["headway"]))
            t += float(rng.uniform(*oc["gap"]))
        self._schedule.sort()
        self._v_on = v
        self._lane_of: dict[str, int] = {}
        self._n = 0
        pending = []
        for t_k, lane in self._schedule:
            if t_k <= 0:
                front = 4.5 + v * (-t_k)
                if front < self._nc_len - 2.0:
                    self._spawn(sim, lane, front)
            else:
                pending.append((t_k, lane))
        self._schedule = pending
        for _ in range(round(warm / sim.step_length)):
            self.control(sim, None, 0)
            sim.step()
        sim.add_vehicle(
            "ego",
            self.ego_route(),
            type_id="ego",
            lane=self.ego_lane(),
            pos=ego_pos,
            speed=ego_speed,
            speed_mode=0,
        )

    def _spawn(self, sim: SumoSession, lane: int, front: float) -> None:
        vid = f"on{self._n}"
        self._n += 1
        # depart at 0 m/s (SUMO's insertion check refuses fast departures near a junction),
        # then speed mode 0 applies the stream speed from the first step on
        sim.add_vehicle(
            vid, ["NC", "CS"], type_id="car", lane=lane, pos=front, speed=0.0, speed_mode=0
        )
        libsumo.vehicle.setSpeed(vid, self._v_on)
        self._lane_of[vid] = lane

    def control(self, sim: SumoSession, world: WorldSnapshot, step: int) -> None:
        while self._schedule and self._schedule[0][0] <= sim.time:
            _, lane = self._schedule.pop(0)
            self._spawn(sim, lane, 4.5)

    def expert_action(self, world: WorldSnapshot, s_ego: float) -> float:
        """Gap acceptance: go when every oncoming vehicle reaches the conflict zone after the
        ego has cleared it (with a margin), else stop before the zone."""
        ego, a = world.ego, world.actors
        s_front = s_ego + 0.5 * ego.length
        enter = min(c[0] for c in self._conflicts.values()) - 5.0
        exit_ = max(c[0] for c in self._conflicts.values()) + 3.0 + ego.length
        if s_front > enter + 1.0:
            return self.speed_to_action(ego.speed, 7.0)
        v, acc = max(ego.speed, 0.0), 2.8

        def t_to(dist: float) -> float:
            if dist <= 0:
                return 0.0
            return float((-v + np.sqrt(v * v + 2 * acc * dist)) / acc)

        t_in, t_out = t_to(enter - s_front), t_to(exit_ - s_front)
        safe = True
        for i, vid in enumerate(a.ids):
            lane = self._lane_of.get(vid)
            if lane is None:
                continue
            s_on = float(self._on_paths[lane].project(a.xy[i : i + 1])[0][0])
            d = self._conflicts[lane][1] - (s_on + 0.5 * a.length[i]) - 2.0
            if d < -(a.length[i] + 4.0):
                continue  # passed
            vi = max(float(a.speed[i]), 0.1)
            t_arr, t_leave = max(d, 0.0) / vi, (d + a.length[i] + 4.0) / vi
            if not (t_out + 1.0 < t_arr or t_in > t_leave + 0.5):
                safe = False
                break
        if safe:
            return self.speed_to_action(ego.speed, 7.0)
        stop = enter - 1.0 - s_front
        v_des = min(np.sqrt(2 * 2.5 * max(stop, 0.0)), 6.0) if stop > 0.3 else 0.0
        return self.speed_to_action(ego.speed, v_des, gain=3.0)
