"""Car following (paper §Scenario design): keep a safe gap to a lead that brakes abruptly."""

from __future__ import annotations

from typing import Any

import libsumo
import numpy as np

from aegis.envs.scenarios.base import Scenario
from aegis.envs.sumo_session import SumoSession
from aegis.envs.world import WorldSnapshot


class CarFollowing(Scenario):
    """A lead vehicle in the ego's lane cruises at up to 8 m/s and brakes abruptly at random
    times; the ego must not collide and must keep following for ``goal_distance`` metres.
    Forward camera. Reward adds the time-gap term (paper Eq. 2) with weight ``gap``.
    """

    name = "car_following"
    env_id = "aegis/CarFollowing-v0"
    family = "car_following"
    rig = "forward"

    @classmethod
    def default_config(cls) -> dict[str, Any]:
        cfg = super().default_config()
        cfg.update(
            time_limit=600,
            goal_distance=120.0,
            lead={
                "max_speed": 8.0,
                "min_cruise": 3.0,
                "accel": 1.5,  # [m/s, m/s, m/s²]
                "brake": [5.0, 7.5],
                "brake_prob": 0.5,  # [m/s²], per manoeuvre
                "segment": [2.0, 6.0],
                "initial_gap": [12.0, 25.0],
            },  # [s], [m]
        )
        cfg["reward"]["gap"] = 1.0
        cfg["reward"]["idle"] = -0.1
        return cfg

    def ego_route(self) -> list[str]:
        return ["AB"]

    def ego_lane(self) -> int:
        return 0

    def goal_s(self) -> float:
        return float("inf")  # goal by travelled distance (config goal_distance)

    def populate(self, sim: SumoSession, rng: np.random.Generator) -> None:
        lc = self.config["lead"]
        self._rng = rng
        v0 = rng.uniform(3.0, 6.0)
        ego_front = 25.0
        gap = rng.uniform(*lc["initial_gap"])
        sim.add_vehicle("ego", ["AB"], type_id="ego", lane=0, pos=ego_front, speed=v0, speed_mode=0)
        sim.add_vehicle(
            "lead",
            ["AB"],
            type_id="car",
            lane=0,
            pos=ego_front + gap + 4.5,
            speed=v0 + rng.uniform(-1, 1),
            speed_mode=0,
        )
        self._lead_v = v0
        self._new_manoeuvre()

    def _new_manoeuvre(self) -> None:
        lc, rng = self.config["lead"], self._rng
        self._timer = rng.uniform(*lc["segment"])
        if rng.random() < lc["brake_prob"]:
            self._target = rng.uniform(0.0, 2.0)
            self._rate = rng.uniform(*lc["brake"])
        else:
            self._target = rng.uniform(lc["min_cruise"], lc["max_speed"])
            self._rate = lc["accel"]

    def control(self, sim: SumoSession, world: WorldSnapshot, step: int) -> None:
        dt = sim.step_length
        self._timer -= dt
        if self._timer <= 0:
            self._new_manoeuvre()
        dv = np.clip(
            self._target - self._lead_v, -self._rate * dt, self.config["lead"]["accel"] * dt
        )
        self._lead_v = float(max(self._lead_v + dv, 0.0))
        libsumo.vehicle.setSpeed("lead", self._lead_v)

    def expert_action(self, world: WorldSnapshot, s_ego: float) -> float:
        """IDM (Treiber et al. 2000) on the privileged lead gap."""
        a = world.actors
        if "lead" not in a.ids:
            return 0.3
        i = a.index("lead")
        s_lead, _ = self.path.project(a.xy[i : i + 1])
        gap = float(s_lead[0] - s_ego) - 0.5 * (a.length[i] + world.ego.length)
        v, dv = world.ego.speed, world.ego.speed - float(a.speed[i])
        a_max, b, s0, headway, v0 = 2.5, 3.0, 2.5, 1.5, 12.0
        s_star = s0 + max(0.0, v * headway + v * dv / (2 * np.sqrt(a_max * b)))
        acc = a_max * (1 - (v / v0) ** 4 - (s_star / max(gap, 0.1)) ** 2)
        return self.accel_to_action(acc)
