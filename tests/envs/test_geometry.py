from __future__ import annotations

import numpy as np
import pytest

from aegis.envs.geometry import (
    Path,
    box_corners,
    oriented_boxes_overlap,
    polyline_intersection,
)


def test_boxes_overlap_and_separation():
    ego = (0.0, 0.0, 0.0, 4.0, 2.0)
    others = [
        (3.0, 0.0, 0.0, 2.0, 2.0),  # overlaps the front
        (5.0, 0.0, 0.0, 2.0, 2.0),  # 1 m ahead of it
        (0.0, 2.5, 0.0, 2.0, 2.0),  # beside it
        (2.9, 1.9, np.pi / 4, 1.0, 1.0),  # off the corner (its bounding circles overlap)
    ]
    assert [oriented_boxes_overlap(ego, o) for o in others] == [True, False, False, False]
    assert oriented_boxes_overlap(ego, (4.0, 0.0, 0.0, 4.0, 2.0))  # touching counts


def test_rotated_box_overlap_found_by_separating_axis():
    # overlaps the ego's front-left corner
    assert oriented_boxes_overlap((0.0, 0.0, 0.0, 4.0, 2.0), (2.6, 1.6, np.pi / 4, 2.0, 0.5))
    # off the ego's corner, within its extent along both of its axes: only the rotated
    # box's heading separates them
    assert not oriented_boxes_overlap((0.0, 0.0, 0.0, 4.0, 2.0), (2.75, 1.75, np.pi / 4, 2.0, 0.2))


def test_path_projection_signed_offset_and_arc_length():
    p = Path(np.array([[0.0, 0.0], [10.0, 0.0], [10.0, 10.0]]))
    s, d = p.project(np.array([[5.0, 1.0], [11.0, 5.0], [5.0, -2.0]]))
    np.testing.assert_allclose(s, [5.0, 15.0, 5.0])
    np.testing.assert_allclose(d, [1.0, -1.0, -2.0])
    np.testing.assert_allclose(p.point_at(12.0), [10.0, 2.0])
    assert p.length == pytest.approx(20.0)


def test_path_rejects_degenerate_input():
    with pytest.raises(ValueError, match="Path needs"):
        Path(np.zeros((1, 2)))


def test_polyline_intersection():
    hit = polyline_intersection(
        np.array([[0.0, -5.0], [0.0, 5.0]]), np.array([[-5.0, 1.0], [5.0, 1.0]])
    )
    np.testing.assert_allclose(hit, [0.0, 1.0])
    assert (
        polyline_intersection(
            np.array([[0.0, 0.0], [1.0, 0.0]]), np.array([[0.0, 1.0], [1.0, 1.0]])
        )
        is None
    )


def test_boxes_overlap_agrees_with_opencv_polygon_intersection():
    import cv2

    rng = np.random.default_rng(0)
    ego = (0.0, 0.0, 0.3, 4.5, 1.8)
    others = np.stack(
        [
            *rng.uniform(-5, 5, (2, 300)),
            rng.uniform(-np.pi, np.pi, 300),
            rng.uniform(0.5, 10.0, 300),
            rng.uniform(0.5, 2.5, 300),
        ],
        axis=1,
    )
    got = np.array([oriented_boxes_overlap(ego, tuple(o)) for o in others.tolist()])

    def poly(b):
        x, y, yaw, length, width = b
        c = box_corners(np.array([[x, y]]), np.array([yaw]), np.array([length]), [width])
        return c[0].astype(np.float32)

    ref = [cv2.intersectConvexConvex(poly(ego), poly(o))[0] > 1e-6 for o in others.tolist()]
    assert 50 < got.sum() < 250  # both outcomes occur
    assert (got == np.array(ref)).mean() > 0.99  # float32 contact cases may differ
    # corners: centre ± half extents along and across the heading, counter-clockwise
    c = box_corners(np.array([[1.0, 2.0]]), np.array([np.pi / 2]), np.array([4.0]), [2.0])[0]
    np.testing.assert_allclose(c, [[2.0, 4.0], [2.0, 0.0], [0.0, 0.0], [0.0, 4.0]], atol=1e-12)


def test_path_corridor_never_rejects_a_point_within_the_radius():
    t = np.linspace(0.0, np.pi, 40)
    p = Path(np.stack([30.0 * np.cos(t), 30.0 * np.sin(t)], axis=1))  # a bend
    pts = np.random.default_rng(1).uniform(-40.0, 40.0, (20000, 2))
    dist = np.abs(p.project(pts)[1])
    got = p.maybe_within(pts, 2.45)
    assert got[dist <= 2.45].all()  # conservative: never a false rejection
    assert not got[dist > 3.5].any()  # and tight to within the raster's margin


def test_actor_caches_match_their_formulas_through_concat():
    from aegis.envs.world import Actors

    def box(i, x, yaw):
        return Actors(
            ids=[f"a{i}"], cls=np.array([14]), inst=np.array([i]), xy=np.array([[x, 1.0]]),
            yaw=np.array([yaw]), length=np.array([4.5]), width=np.array([1.8]),
            height=np.array([1.5]), speed=np.zeros(1),
        )  # fmt: skip

    a, b = box(1, 0.0, 0.3), box(2, 9.0, -1.0)
    both = Actors.concat([a, b])
    np.testing.assert_allclose(
        both.corners(), box_corners(both.xy, both.yaw, both.length, both.width)
    )
    np.testing.assert_allclose(both.foot_radius(), 0.5 * np.hypot(4.5, 1.8))
    np.testing.assert_allclose(both.bound_radius(), 0.5 * np.sqrt(4.5**2 + 1.8**2 + 1.5**2))
    with pytest.raises(ValueError, match="unknown Actors cache"):
        a.prime(radius=np.zeros(1))


def test_path_projection_matches_brute_force_and_the_windowed_search():
    rng = np.random.default_rng(1)
    angle = np.cumsum(rng.uniform(-0.6, 0.6, 12))
    pts = np.cumsum(np.stack([np.cos(angle), np.sin(angle)], axis=1) * 5.0, axis=0)
    p = Path(pts)
    xy = pts[rng.integers(0, 12, 200)] + rng.normal(0.0, 4.0, (200, 2))
    s, d = p.project(xy)
    # brute force: the nearest of 20,000 points sampled along the path
    ss = np.linspace(0.0, p.length, 20_001)
    dense = p.point_at(ss)
    dist = np.linalg.norm(xy[:, None] - dense[None], axis=2)
    np.testing.assert_allclose(np.abs(d), dist.min(axis=1), atol=1e-3)
    np.testing.assert_allclose(s, ss[dist.argmin(axis=1)], atol=0.02)
    for k in range(0, 200, 7):  # a window around the right answer finds it again
        assert p.project_near(xy[k], float(s[k])) == pytest.approx(s[k], abs=1e-9)
