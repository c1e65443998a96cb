"""The rasteriser on hand-made scenes: ground warp, painter's occlusion, near-plane clipping."""

from __future__ import annotations

import numpy as np
import pytest

from aegis.envs import classes as C
from aegis.envs.camera import CameraSpec, rig
from aegis.envs.raster import Rasteriser
from aegis.envs.world import Actors, EgoState, Prism, StaticScene


def _scene(prisms=()):
    road = np.array([[-5.0, -4.0], [200.0, -4.0], [200.0, 4.0], [-5.0, 4.0]])
    return StaticScene(
        ground=[(C.ROAD, road)],
        lines=[],
        prisms=list(prisms),
        bounds=(-50.0, -50.0, 250.0, 50.0),
        background=C.TERRAIN,
    )


def _box(x, y, length=4.5, width=1.8, height=1.5, cls=C.CAR, inst=1):
    return Actors(
        ids=[f"a{inst}"],
        cls=np.array([cls]),
        inst=np.array([inst]),
        xy=np.array([[x, y]]),
        yaw=np.zeros(1),
        length=np.array([length]),
        width=np.array([width]),
        height=np.array([height]),
        speed=np.zeros(1),
    )


EGO = EgoState(np.array([0.0, 0.0]), 0.0, 0.0, 4.5, 1.8)


def test_ground_sky_and_terrain():
    r = Rasteriser(_scene(), rig("forward"))
    img = r.render(EGO, Actors())[0]
    assert img.shape == (45, 80) and img.dtype == np.uint8
    assert (img[0] == C.SKY).all()
    assert img[-1, 40] == C.ROAD  # road straight ahead, bottom row
    assert C.TERRAIN in img[30]  # terrain beside the 8 m road further ahead


def test_near_object_occludes_far_object():
    r = Rasteriser(_scene(), rig("forward"))
    near, far = _box(10.0, 0.0, inst=1), _box(25.0, 0.0, cls=C.TRUCK, height=1.4, inst=2)
    _, inst = r.render(EGO, Actors.concat([far, near]), instance=True)
    assert (inst == 1).sum() > 0
    assert (inst == 2).sum() == 0  # the lower far truck is fully hidden
    _, inst_alone = r.render(EGO, far, instance=True)
    assert (inst_alone == 2).sum() > 0


def test_order_of_actors_does_not_matter():
    r = Rasteriser(_scene(), rig("forward"))
    a, b = _box(10.0, 0.5, inst=1), _box(20.0, -0.5, cls=C.BUS, height=3.0, inst=2)
    one = r.render(EGO, Actors.concat([a, b]))
    two = r.render(EGO, Actors.concat([b, a]))
    np.testing.assert_array_equal(one, two)


def test_overlapping_objects_of_one_class_paint_their_union():
    # two buildings of one class (instance 0) overlapping in the image: OpenCV fills several
    # polygons of one fillPoly call even-odd, which would leave their overlap unpainted
    def block(x, y):
        return Prism(C.BUILDING, np.array([[x, y], [x + 6, y], [x + 6, y + 6], [x, y + 6]]), 0, 8)

    near, far = block(15.0, 5.0), block(25.0, 3.0)
    scene_both = _scene([near, far])
    both = Rasteriser(scene_both, rig("forward")).render(EGO, Actors())[0]
    a = Rasteriser(_scene([near]), rig("forward")).render(EGO, Actors())[0]
    b = Rasteriser(_scene([far]), rig("forward")).render(EGO, Actors())[0]
    overlap = (a == C.BUILDING) & (b == C.BUILDING)
    assert overlap.sum() > 20  # the scene does overlap
    union = (a == C.BUILDING) | (b == C.BUILDING)
    assert (both == C.BUILDING)[overlap].all()  # no even-odd hole
    # the union, up to a pixel or two where the two outlines meet (see Rasteriser._paint)
    assert ((both == C.BUILDING) != union).sum() <= 2


def test_near_plane_clipping_of_object_around_camera():
    wall = Prism(
        C.BUILDING, np.array([[-20.0, 3.0], [30.0, 3.0], [30.0, 4.0], [-20.0, 4.0]]), 0.0, 5.0
    )
    r = Rasteriser(_scene([wall]), [CameraSpec("front", 0.0, 80, 45, 90.0)])
    img = r.render(EGO, Actors())[0]
    # the wall starts behind the camera and runs along the left: it fills the left edge
    assert (img[:, 0] == C.BUILDING).mean() > 0.5
    assert (img[:, -1] == C.BUILDING).sum() == 0


def test_multi_camera_rig_sees_different_things():
    r = Rasteriser(_scene(), rig("tri"))
    imgs = r.render(EGO, _box(0.0, 8.0, inst=5))
    left, _front, right = imgs
    assert (left == C.CAR).sum() > 0 and (right == C.CAR).sum() == 0


def test_bev_shows_actor_and_ego():
    r = Rasteriser(_scene(), rig("forward"))
    bev = r.bev(EGO, _box(10.0, 0.0), size=120)
    assert (bev == C.CAR).sum() > 0 and (bev == C.OTHER).sum() > 0


def test_camera_validation():
    with pytest.raises(ValueError, match="hfov"):
        CameraSpec(hfov=200.0)
    with pytest.raises(ValueError, match="unknown camera rig"):
        rig("fisheye")
    with pytest.raises(ValueError, match="share one image size"):
        Rasteriser(_scene(), [CameraSpec(width=80), CameraSpec(width=64)])


def test_camera_projection_is_k_times_r_t():
    # reference: the camera frame built from its forward / left / up vectors
    for cam in rig("tri") + rig("left30"):
        xy, yaw = np.array([3.0, -7.0]), 0.7
        P, c = cam.projection(xy, yaw)
        a, th = yaw + np.radians(cam.yaw), np.radians(cam.pitch)
        fwd, left, up = (
            np.array([np.cos(a), np.sin(a), 0.0]),
            np.array([-np.sin(a), np.cos(a), 0.0]),
            np.eye(3)[2],
        )
        R = np.stack(
            [-left, -(np.cos(th) * up - np.sin(th) * fwd), np.cos(th) * fwd + np.sin(th) * up]
        )
        c_ref = np.array(
            [*(xy + cam.forward * np.array([np.cos(yaw), np.sin(yaw)])), cam.mount_height]
        )
        np.testing.assert_allclose(c, c_ref)
        ref = cam.intrinsics @ np.concatenate([R, -(R @ c_ref)[:, None]], axis=1)
        np.testing.assert_allclose(P, ref, atol=1e-12)
