"""DOS4 — red-light runner seen through the gaps of a queue."""

from __future__ import annotations

import numpy as np

from aegis.envs.scenarios.dos_common import VehicleDOS
from aegis.envs.sumo_session import SumoSession


class DOS4(VehicleDOS):
    """The ego has green. On the road from the right a queue waits at red in the inner lane;
    a vehicle in the outer lane runs the red light, visible only through the queue's gaps,
    timed to meet the ego in the junction (see :mod:`aegis.envs.scenarios.dos_common`).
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
            "hidden_speed": rng.uniform(8.0, 12.0),
            "hidden_start": rng.uniform(40.0, 60.0),
            "ego_speed": rng.uniform(6.0, 9.0),
            "ego_start": rng.uniform(40.0, 60.0),
            "timing": rng.uniform(0.9, 1.0),
        }

    def hidden_route(self) -> tuple[list[str], int, float]:
        return ["EC", "CW"], 1, self.params["hidden_start"]

    def place(self, sim: SumoSession, rng: np.random.Generator) -> None:
        self.set_signals(ns_green=True)
        p = self.params
        front = self.net.getEdge("EC").getLength() - 1.0
        for k in range(p["n_queue"]):
            sim.add_vehicle(f"queue{k}", ["EC", "CW"], type_id="car", lane=2, pos=front, speed=0.0)
            front -= 4.5 + rng.uniform(p["gap_min"], p["gap_max"])
