"""DOS3 — occluded crossing junction: a blocker in the opposite lane hides a car from the left."""

from __future__ import annotations

import libsumo
import numpy as np

from aegis.envs.scenarios.dos_common import VehicleDOS
from aegis.envs.sumo_session import SumoSession


class DOS3(VehicleDOS):
    """The junction's signal is off (priority rules). A truck or bus stands in the opposite
    lane just past the junction and hides the road to the left, from which a car crosses
    without yielding, timed to meet the ego in the junction (see
    :mod:`aegis.envs.scenarios.dos_common`). The ego must slow while passing.
    """

    name = "dos3"
    env_id = "aegis/DOS3-v0"
    case_seed = 1003
    ego_lane_index = 1

    def make_case(self, rng: np.random.Generator) -> dict[str, float]:
        return {
            "blocker_bus": int(rng.integers(0, 2)),
            "blocker_pos": rng.uniform(2.0, 6.0),
            "hidden_lane": int(rng.integers(1, 3)),
            "hidden_speed": rng.uniform(7.0, 10.0),
            "hidden_start": rng.uniform(30.0, 45.0),
            "ego_speed": rng.uniform(6.0, 9.0),
            "ego_start": rng.uniform(40.0, 60.0),
            "timing": rng.uniform(0.9, 1.0),
        }

    def hidden_route(self) -> tuple[list[str], int, float]:
        p = self.params
        return ["WC", "CE"], p["hidden_lane"], p["hidden_start"]

    def place(self, sim: SumoSession, rng: np.random.Generator) -> None:
        libsumo.trafficlight.setProgram("C", "off")
        p = self.params
        kind = "bus" if p["blocker_bus"] else "truck"
        length = 11.0 if kind == "bus" else 8.0
        sim.add_vehicle(
            "blocker",
            ["CM", "MS"],
            type_id=kind,
            lane=2,
            pos=p["blocker_pos"] + length,
            speed=0.0,
            speed_mode=0,
        )
        libsumo.vehicle.setSpeed("blocker", 0.0)
