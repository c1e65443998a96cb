"""DOS2 — moving vehicles in the next lane hide a pedestrian crossing near the junction."""

from __future__ import annotations

import numpy as np

from aegis.envs.scenarios.dos_common import PedestrianDOS
from aegis.envs.sumo_session import SumoSession


class DOS2(PedestrianDOS):
    """Vehicles in the left lane, just ahead of the ego, yield to a pedestrian crossing at
    ``M`` (30 m before the junction) from the far side; they hide the pedestrian from the ego
    in the right lane until it steps out in front of them, timed to meet the ego (see
    :mod:`aegis.envs.scenarios.dos_common`). The ego must slow on approach.
    """

    name = "dos2"
    env_id = "aegis/DOS2-v0"
    case_seed = 1002
    ego_lane_index = 1

    def make_case(self, rng: np.random.Generator) -> dict[str, float]:
        return {
            "n_occluders": int(rng.integers(2, 4)),
            "lead": rng.uniform(6.0, 12.0),
            "spacing": rng.uniform(9.0, 13.0),
            "occluder_speed": rng.uniform(0.75, 0.95),
            "ego_speed": rng.uniform(6.0, 9.0),
            "ego_start": rng.uniform(85.0, 110.0),
            "ped_speed": rng.uniform(1.2, 1.8),
            "walk": rng.uniform(2.0, 6.0),
            "emerge": rng.uniform(0.2, 0.8),
            "timing": rng.uniform(0.9, 1.0),
        }

    def walk_start(self) -> tuple[str, float, bool]:
        return "MS", self.params["walk"], False

    def place(self, sim: SumoSession, rng: np.random.Generator) -> None:
        p = self.params
        front = self._sm_len - p["ego_start"] + p["lead"] + 4.5
        for k in range(p["n_occluders"]):
            pos = front + k * p["spacing"]
            if pos > self._sm_len - 3.0:
                break
            kind = "bus" if k == 0 and p["n_occluders"] == 2 else "car"
            sim.add_vehicle(
                f"occ{k}",
                self.ego_route(),
                type_id=kind,
                lane=2,
                pos=pos,
                speed=p["ego_speed"] * p["occluder_speed"],
            )
