"""DOS1 — parked cars: a pedestrian crosses from behind vehicles parked at the kerb."""

from __future__ import annotations

import numpy as np

from aegis.envs.scenarios.dos_common import PedestrianDOS, parked_actor
from aegis.envs.world import Actors


class DOS1(PedestrianDOS):
    """Vehicles are parked in the right lane before the mid-block crossing ``M``; the ego
    drives in the left lane. A pedestrian walks along the right sidewalk beyond the parked
    cars (visible early to a driver who looks), steps onto the crossing where the nearest
    parked van hides it, and emerges into the ego's lane.
    """

    name = "dos1"
    env_id = "aegis/DOS1-v0"
    case_seed = 1001
    ego_lane_index = 2

    def make_case(self, rng: np.random.Generator) -> dict[str, float]:
        return {
            "n_parked": int(rng.integers(3, 6)),
            "spacing": rng.uniform(6.5, 8.5),
            "parked_offset": rng.uniform(2.5, 5.0),
            "ego_speed": rng.uniform(6.0, 9.0),
            "ego_start": rng.uniform(75.0, 105.0),
            "ped_speed": rng.uniform(1.1, 1.7),
            "walk": rng.uniform(5.0, 10.0),
            "emerge": rng.uniform(0.2, 0.8),
            "timing": rng.uniform(0.9, 1.0),
        }

    def walk_start(self) -> tuple[str, float, bool]:
        return "MC", self.params["walk"], True

    def static_actors(self) -> Actors:
        if not hasattr(self, "params"):
            return Actors()
        parts = []
        for k in range(self.params["n_parked"]):
            van = k == 0 or k % 2 == 1
            length = 5.2 if van else 4.5
            pos = (
                self._sm_len
                - self.params["parked_offset"]
                - length / 2
                - k * self.params["spacing"]
            )
            xy, yaw = self.lane_point("SM", 1, pos)
            parts.append(parked_actor(xy, yaw, 1000 + k, van=van))
        return Actors.concat(parts)
