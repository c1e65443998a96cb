"""DOS4 — red-light runner seen through the gaps of a queue."""

from __future__ import annotations

import libsumo
import numpy as np

from aegis.envs.scenarios.base import route_path
from aegis.envs.scenarios.dos_common import DOSScenario
from aegis.envs.sumo_session import SumoSession


class DOS4(DOSScenario):
    """The ego has green. On the road from the right a queue waits at red in the inner lane;
    a vehicle in the outer lane runs the red light, visible only through the queue's gaps,
    timed to meet the ego in the junction.
    """

    name = "dos4"
    env_id = "aegis/DOS4-v0"
    case_seed = 1004
    ego_lane_index = 1

    def make_case(self, rng: np.random.Generator) -> dict[str, float]:
        return {
            "n_queue": int(rng.integers(3, 6)),
            "gap_min": rng.uniform(1.0, 2.0),
            "gap_max": rng.uniform(2.5, 5.0),
            "runner_speed": rng.uniform(8.0, 12.0),
            "runner_start": rng.uniform(40.0, 60.0),
            "ego_speed": rng.uniform(6.0, 9.0),
            "ego_start": rng.uniform(40.0, 60.0),
            "timing": rng.uniform(0.98, 1.15),
        }

    def setup(self) -> None:
        super().setup()
        p, _ = route_path(self.net, ["EC", "CW"], 1)
        self._runner = (p, *self.conflict(p))
        self._ec_len = self.net.getEdge("EC").getLength()

    def conflict_s(self) -> float:
        return self._runner[1]

    def hidden_travel_time(self) -> float:
        p = self.params
        return max(self._runner[2] - (self._ec_len - p["runner_start"]), 0.0) / p["runner_speed"]

    def place(self, sim: SumoSession, rng: np.random.Generator) -> None:
        self.set_signals(ns_green=True)
        p = self.params
        front = self._ec_len - 1.0
        for k in range(p["n_queue"]):
            sim.add_vehicle(f"queue{k}", ["EC", "CW"], type_id="car", lane=2, pos=front, speed=0.0)
            front -= 4.5 + rng.uniform(p["gap_min"], p["gap_max"])

    def release(self, sim: SumoSession) -> None:
        p = self.params
        sim.add_vehicle(
            "runner",
            ["EC", "CW"],
            type_id="car",
            lane=1,
            pos=self._ec_len - p["runner_start"],
            speed=0.0,
            speed_mode=0,
        )
        libsumo.vehicle.setSpeed("runner", p["runner_speed"])
