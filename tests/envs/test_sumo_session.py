"""The SUMO session's read of the scene into :class:`~aegis.envs.world.Actors`."""

from __future__ import annotations

import libsumo
import numpy as np
import pytest

from aegis.envs.core import DrivingCore
from aegis.envs.geometry import box_corners
from aegis.envs.scenarios import make_scenario


@pytest.fixture
def core():
    c = DrivingCore(make_scenario("left_turn"))
    c.reset(3)
    for _ in range(30):
        c.step(0.2)
    yield c
    c.close()


def test_read_gives_centred_boxes_with_consistent_corners(core):
    ego, actors = core.sim.read()
    assert ego[libsumo.VAR_SPEED] >= 0.0 and "ego" not in actors.ids
    assert len(actors) >= 2
    ref = box_corners(actors.xy, actors.yaw, actors.length, actors.width)
    np.testing.assert_allclose(actors.corners(), ref, atol=1e-9)
    # SUMO reports the front bumper; the box centre is half a length behind it
    veh = libsumo.vehicle.getAllSubscriptionResults()
    vid = actors.ids[0]
    front = np.asarray(veh[vid][libsumo.VAR_POSITION])
    heading = np.array([np.cos(actors.yaw[0]), np.sin(actors.yaw[0])])
    np.testing.assert_allclose(actors.xy[0] + 0.5 * actors.length[0] * heading, front, atol=1e-9)


def test_read_skips_actors_without_a_placed_result(core):
    veh = dict(libsumo.vehicle.getAllSubscriptionResults())
    full = core.sim._actors(veh)
    gone, unplaced = full.ids[0], full.ids[1]
    veh[gone] = {}  # an empty subscription result
    res = dict(veh[unplaced])
    res[libsumo.VAR_POSITION] = (-(2.0**30), -(2.0**30))  # SUMO's "not placed yet"
    veh[unplaced] = res
    part = core.sim._actors(veh)
    keep = [i for i, a in enumerate(full.ids) if a not in (gone, unplaced)]
    assert part.ids == [full.ids[i] for i in keep]
    for name in ("cls", "inst", "xy", "yaw", "length", "width", "height", "speed"):
        np.testing.assert_array_equal(getattr(part, name), getattr(full, name)[keep])
    np.testing.assert_array_equal(part.corners(), full.corners()[keep])
    np.testing.assert_array_equal(part.bound_radius(), full.bound_radius()[keep])
    # the shared per-type constants cannot be changed through a snapshot
    with pytest.raises(ValueError):
        full.length[0] = 1.0
