"""The pixel-only reference driver: geometry from its cameras, decisions from frames only."""

from __future__ import annotations

import math

import numpy as np
import pytest

from aegis.envs import classes as C
from aegis.envs.camera import CameraSpec, rig
from aegis.envs.pixel_driver import PixelDriver, ground_lookup
from aegis.envs.scenarios.dos_common import arrival_time


def test_ground_lookup_inverts_the_camera_projection():
    cam = CameraSpec("left", 60.0, 80, 45, 90.0)
    g = ground_lookup(cam)
    P, _ = cam.projection(np.zeros(2), 0.0)
    v, u = 40, 17
    x, y = g[v, u]
    pix = P @ np.array([x, y, 0.0, 1.0])
    np.testing.assert_allclose(pix[:2] / pix[2], [u, v + 0.5], atol=1e-6)
    assert np.isnan(g[0]).all()  # the sky row meets no ground ahead


def test_road_user_points_are_the_lowest_pixels_of_road_users():
    driver = PixelDriver("dos1", rig("tri"))
    frames = np.full((3, 45, 80), C.ROAD, np.uint8)
    frames[:, :22] = C.SKY
    frames[1, 20:35, 38:42] = C.PEDESTRIAN  # front camera, lowest row 34
    frames[1, 10:30, 60:70] = C.BUILDING  # not a road user
    pts = driver.road_user_points(frames)
    assert pts.shape == (4, 2)
    expect = ground_lookup(rig("tri")[1])[34, 38:42]
    np.testing.assert_allclose(pts, expect)
    assert (pts[:, 0] > 2.0).all() and (np.abs(pts[:, 1]) < 1.0).all()  # ahead, central


def test_pixel_driver_brakes_for_a_pedestrian_in_its_lane_and_cruises_otherwise():
    cams = rig("tri")
    frames = np.full((3, 45, 80), C.ROAD, np.uint8)
    frames[:, :22] = C.SKY
    free = PixelDriver("dos1", cams)
    assert free.act(frames) > 0.0  # nothing ahead: back up to its cruise speed
    blocked = PixelDriver("dos1", cams)
    frames[1, 20:32, 38:42] = C.PEDESTRIAN  # a few metres ahead in its lane
    assert blocked.act(frames) == -1.0
    with pytest.raises(ValueError, match="no pixel driver"):
        PixelDriver("roundabout", cams)


def test_arrival_time_with_acceleration_and_speed_cap():
    assert arrival_time(20.0, 10.0, 0.0, v_max=15.0) == pytest.approx(2.0)
    # 0 → 10 m at 2 m/s²: t = sqrt(2·10/2)
    assert arrival_time(10.0, 0.0, 2.0, v_max=15.0) == pytest.approx(math.sqrt(10.0))
    # capped: reaches 15 m/s after 2.5 s (31.25 m), then 18.75 m at 15 m/s
    assert arrival_time(50.0, 10.0, 2.0, v_max=15.0) == pytest.approx(2.5 + 1.25)
    assert math.isinf(arrival_time(50.0, 10.0, -2.0, v_max=15.0))  # stops after 25 m
    assert math.isinf(arrival_time(5.0, 0.0, 0.0, v_max=15.0))


def test_pixel_teacher_labels_by_the_true_speed_and_keeps_no_episode_state():
    cams = rig("tri")
    frames = np.full((3, 45, 80), C.ROAD, np.uint8)
    frames[:, :22] = C.SKY
    teacher = PixelDriver("dos1", cams)
    # nothing in sight: back to 8 m/s — throttle below it, brake above it
    assert teacher.teach(frames, 7.0) == pytest.approx(1.5 * 1.0 / 3.0)
    assert teacher.teach(frames, 6.0) == pytest.approx(1.0)  # 1.5·2 = 3 m/s² = full throttle
    assert teacher.teach(frames, 10.0) == pytest.approx(1.5 * -2.0 / 8.0)
    assert teacher.speed_change == 0.0  # labels change nothing the driver remembers
    # the same frames and speed as the driver's own belief: the driver's own action
    driver = PixelDriver("dos1", cams)
    assert teacher.teach(frames, driver.speed) == pytest.approx(driver.act(frames))
    frames[1, 20:32, 38:42] = C.PEDESTRIAN  # a few metres ahead in its lane
    assert teacher.teach(frames, 3.0) == -1.0
    with pytest.raises(ValueError, match="DOS"):
        PixelDriver("left_turn", cams).teach(frames, 3.0)
