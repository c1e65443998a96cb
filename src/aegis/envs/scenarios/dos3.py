"""DOS3 — occluded crossing junction: a blocker in the opposite lane hides a car from the left."""

from __future__ import annotations

import libsumo
import numpy as np

from aegis.envs.scenarios.base import route_path
from aegis.envs.scenarios.dos_common import DOSScenario
from aegis.envs.sumo_session import SumoSession


class DOS3(DOSScenario):
    """The junction's signal is off (priority rules). A truck or bus stands in the opposite
    lane just past the junction and hides the road to the left, from which a car crosses
    without yielding, timed to meet the ego in the junction. The ego must slow while passing.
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
            "timing": rng.uniform(0.98, 1.15),
        }

    def setup(self) -> None:
        super().setup()
        self._hidden = {}
        for lane in (1, 2):
            p, _ = route_path(self.net, ["WC", "CE"], lane)
            self._hidden[lane] = (p, *self.conflict(p))
        self._wc_len = self.net.getEdge("WC").getLength()

    def conflict_s(self) -> float:
        return self._hidden[self.params["hidden_lane"]][1]

    def hidden_travel_time(self) -> float:
        p = self.params
        _, _, s_on = self._hidden[p["hidden_lane"]]
        start = self._wc_len - p["hidden_start"]
        return max(s_on - start, 0.0) / p["hidden_speed"]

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

    def release(self, sim: SumoSession) -> None:
        p = self.params
        sim.add_vehicle(
            "hidden",
            ["WC", "CE"],
            type_id="car",
            lane=p["hidden_lane"],
            pos=self._wc_len - p["hidden_start"],
            speed=0.0,
            speed_mode=0,
        )
        libsumo.vehicle.setSpeed("hidden", p["hidden_speed"])
