"""Visibility against a slow, obviously-correct reference: per-pixel ray casting.

The reference casts each pixel's ray from the camera centre against every prism (a vertical
extrusion of a convex footprint: a slab in height intersected with the footprint's edge
half-planes) and every actor box, keeps the nearest hit, and otherwise reads the ground
class where the ray meets the ground plane (the rasteriser's own ground raster, so only the
occlusion of objects is under test) or sky. It shares one convention with the rasteriser,
the far clip: objects whose footprint lies wholly beyond ``max_range`` of the ego are not
drawn. It knows nothing of the rasteriser's culling, clipping or painting order.

Compared: every pixel (≥ 99.5 % agree) and each actor's visible-pixel count.
"""

from __future__ import annotations

import math

import numpy as np

from aegis.envs import classes as C
from aegis.envs.camera import CameraSpec, rig
from aegis.envs.raster import Rasteriser
from aegis.envs.world import Actors, EgoState, Prism, StaticScene


def _rays(cam: CameraSpec, ego: EgoState) -> tuple[np.ndarray, np.ndarray]:
    """Camera centre (3,) and unit world-frame ray directions (H·W, 3) through pixel centres."""
    P, c = cam.projection(ego.xy, ego.yaw)
    M = P[:, :3]  # K R
    v, u = np.mgrid[0 : cam.height, 0 : cam.width]
    pix = np.stack([u.ravel(), v.ravel(), np.ones(u.size)], axis=1)
    d = np.linalg.solve(M, pix.T).T
    return c, d / np.linalg.norm(d, axis=1, keepdims=True)


def _prism_hits(c: np.ndarray, d: np.ndarray, foot: np.ndarray, z0: float, z1: float):
    """Ray parameter [m] of each ray's first hit of one prism (inf: none); Cyrus–Beck."""
    foot = np.asarray(foot, dtype=np.float64)
    n = len(d)
    t_in, t_out = np.zeros(n), np.full(n, np.inf)
    # height slab
    with np.errstate(divide="ignore", invalid="ignore"):
        ta, tb = (z0 - c[2]) / d[:, 2], (z1 - c[2]) / d[:, 2]
    flat = np.abs(d[:, 2]) < 1e-12
    inside_z = (c[2] >= z0) & (c[2] <= z1)
    lo, hi = np.minimum(ta, tb), np.maximum(ta, tb)
    t_in = np.where(flat, np.where(inside_z, 0.0, np.inf), np.maximum(t_in, lo))
    t_out = np.where(flat, np.where(inside_z, np.inf, -np.inf), np.minimum(t_out, hi))
    # edge half-planes of the convex footprint (either orientation)
    area = 0.5 * np.sum(foot[:, 0] * np.roll(foot[:, 1], -1) - np.roll(foot[:, 0], -1) * foot[:, 1])
    sign = 1.0 if area > 0 else -1.0
    for k in range(len(foot)):
        a, b = foot[k], foot[(k + 1) % len(foot)]
        e = b - a
        if math.hypot(*e) < 1e-9:
            continue
        nrm = sign * np.array([e[1], -e[0]])  # outward normal
        num = nrm @ (a - c[:2])  # inside: nrm·(p − a) <= 0
        den = d[:, :2] @ nrm
        with np.errstate(divide="ignore", invalid="ignore"):
            t = num / den
        entering = den < 0
        parallel = np.abs(den) < 1e-12
        t_in = np.where(~parallel & entering, np.maximum(t_in, t), t_in)
        t_out = np.where(~parallel & ~entering, np.minimum(t_out, t), t_out)
        t_out = np.where(parallel & (num < 0), -np.inf, t_out)
    hit = (t_in <= t_out) & (t_out > 0)
    return np.where(hit, np.maximum(t_in, 0.0), np.inf)


def reference_render(raster: Rasteriser, ego: EgoState, actors: Actors):
    """Class and instance images of every camera by ray casting (slow; tests only)."""
    scene = raster.scene
    objects = [(p.footprint, p.z0, p.z1, p.cls, 0) for p in scene.prisms]
    corners = actors.corners() if len(actors) else []
    for j in range(len(actors)):
        objects.append(
            (corners[j], 0.0, float(actors.height[j]), int(actors.cls[j]), int(actors.inst[j]))
        )

    def in_range(foot) -> bool:
        ctr = np.asarray(foot, dtype=np.float64).mean(axis=0)
        rad = np.linalg.norm(np.asarray(foot) - ctr, axis=1).max()
        return bool(np.linalg.norm(ctr - ego.xy) < raster.max_range + rad)

    objects = [o for o in objects if in_range(o[0])]
    out_c, out_i = [], []
    for cam in raster.cameras:
        c, d = _rays(cam, ego)
        best = np.full(len(d), np.inf)
        cls = np.full(len(d), C.SKY, np.uint8)
        inst = np.zeros(len(d), np.int32)
        # ground: where the ray meets z = 0, the class of the ground raster there
        with np.errstate(divide="ignore", invalid="ignore"):
            tg = -c[2] / d[:, 2]
        down = d[:, 2] < -1e-9
        g = c[None] + tg[:, None] * d
        col = np.floor((g[:, 0] - raster._A[0, 2]) / raster.res + 0.5).astype(np.int64)
        row = np.floor((raster._A[1, 2] - g[:, 1]) / raster.res + 0.5).astype(np.int64)
        h, w = raster.bev_raster.shape
        inb = down & (col >= 0) & (col < w) & (row >= 0) & (row < h)
        cls[down] = scene.background
        cls[inb] = raster.bev_raster[row[inb], col[inb]]
        for foot, z0, z1, k, i in objects:
            t = _prism_hits(c, d, foot, z0, z1)
            nearer = t < np.minimum(best, np.where(down, tg, np.inf))
            best = np.where(nearer, t, best)
            cls[nearer] = k
            inst[nearer] = i
        out_c.append(cls.reshape(cam.height, cam.width))
        out_i.append(inst.reshape(cam.height, cam.width))
    return np.stack(out_c), np.stack(out_i)


def _random_scene(rng: np.random.Generator) -> tuple[StaticScene, Actors, EgoState]:
    """Long buildings and walls beside a road, small trees and poles, cars and pedestrians
    in between — the cases a painter's order by object centre gets wrong."""
    road = np.array([[-60.0, -4.0], [60.0, -4.0], [60.0, 4.0], [-60.0, 4.0]])
    prisms = []
    for side in (-1.0, 1.0):
        x = -40.0
        while x < 50.0:
            length = rng.uniform(6.0, 30.0)
            depth = rng.uniform(5.0, 12.0)
            y0 = side * rng.uniform(7.0, 9.0)
            y1 = y0 + side * depth
            if rng.random() < 0.3:  # a thin fence or wall instead
                y1, cls, z1 = y0 + side * 0.2, C.FENCE, rng.uniform(1.0, 2.5)
            else:
                cls, z1 = C.BUILDING, rng.uniform(4.0, 15.0)
            foot = np.array([[x, y0], [x + length, y0], [x + length, y1], [x, y1]])
            prisms.append(Prism(cls, foot, 0.0, z1))
            x += length + rng.uniform(0.5, 6.0)
        for _ in range(4):  # trees and poles on the verge
            r = rng.uniform(0.15, 0.9)
            px, py = rng.uniform(-30, 50), side * rng.uniform(4.1 + r, 6.0 - r)
            ang = np.linspace(0, 2 * np.pi, 7)[:-1]
            foot = np.stack([px + r * np.cos(ang), py + r * np.sin(ang)], axis=1)
            prisms.append(Prism(C.VEGETATION if r > 0.4 else C.POLE, foot, 0.0, 3.0 + 3 * r))
    scene = StaticScene(
        ground=[(C.ROAD, road)],
        lines=[],
        prisms=prisms,
        bounds=(-80.0, -80.0, 80.0, 80.0),
        background=C.TERRAIN,
    )
    n = int(rng.integers(3, 9))
    ped = rng.random(n) < 0.4
    actors = Actors(
        ids=[f"a{k}" for k in range(n)],
        cls=np.where(ped, C.PEDESTRIAN, C.CAR),
        inst=np.arange(1, n + 1),
        # on the road: footprints never overlap the verge's trees or the buildings
        xy=np.stack([rng.uniform(-10, 45, n), np.where(ped, 3.8, 2.3) * rng.uniform(-1, 1, n)], 1),
        yaw=np.where(ped, rng.uniform(-np.pi, np.pi, n), rng.uniform(-0.3, 0.3, n)),
        length=np.where(ped, 0.5, rng.uniform(4.0, 5.5, n)),
        width=np.where(ped, 0.5, 1.8),
        height=np.where(ped, 1.75, rng.uniform(1.4, 2.4, n)),
        speed=np.zeros(n),
    )
    ego = EgoState(
        np.array([rng.uniform(-20, 0), rng.uniform(-2, 2)]), rng.uniform(-0.4, 0.4), 0.0, 4.5, 1.8
    )
    # keep actors off the ego and out of each other (the scenes of a running episode)
    keep = []
    for k in range(n):
        far_from_ego = np.linalg.norm(actors.xy[k] - ego.xy) > 5.0
        apart = all(np.linalg.norm(actors.xy[k] - actors.xy[j]) > 6.0 for j in keep)
        if far_from_ego and apart:
            keep.append(k)
    actors = Actors(
        ids=[actors.ids[k] for k in keep],
        **{
            f: getattr(actors, f)[keep]
            for f in ("cls", "inst", "xy", "yaw", "length", "width", "height", "speed")
        },
    )
    return scene, actors, ego


def _agreement(raster: Rasteriser, ego: EgoState, actors: Actors) -> tuple[float, dict]:
    """Share of pixels that agree, and (ours, reference) visible-pixel counts per actor."""
    cls, inst = raster.render(ego, actors, instance=True)
    ref_c, ref_i = reference_render(raster, ego, actors)
    agree = float(np.mean(cls == ref_c))
    counts = {
        int(i): (int((inst == i).sum()), int((ref_i == i).sum())) for i in actors.inst.tolist()
    }
    return agree, counts


def _counts_match(ours: int, ref: int) -> bool:
    """Visible-pixel counts equal up to slanted outline pixels (one column of a far, thin
    pedestrian, a tenth of a large object)."""
    return abs(ours - ref) <= max(6, 0.1 * ref)


def test_random_scenes_match_ray_casting():
    cams = [
        CameraSpec("front", 0.0, 80, 45, 90.0),
        CameraSpec("left", 60.0, 80, 45, 90.0),
        CameraSpec("right", -60.0, 80, 45, 90.0),
    ]
    agree = []
    for seed in range(8):
        scene, actors, ego = _random_scene(np.random.default_rng(seed))
        a, counts = _agreement(Rasteriser(scene, cams), ego, actors)
        agree.append(a)
        for inst, (ours, ref) in counts.items():
            assert _counts_match(ours, ref), (seed, inst, ours, ref)
    assert np.mean(agree) >= 0.995 and min(agree) >= 0.99, agree


def test_long_building_behind_a_car_stays_behind():
    """A long building whose footprint centre is nearer to the camera than the car in front
    of it: the car must stay visible in front of the facade."""
    facade = np.array([[-40.0, 6.0], [30.0, 6.0], [30.0, 8.0], [-40.0, 8.0]])
    scene = StaticScene(
        ground=[],
        lines=[],
        prisms=[Prism(C.BUILDING, facade, 0.0, 10.0)],
        bounds=(-80.0, -80.0, 80.0, 80.0),
        background=C.ROAD,
    )
    car = Actors(
        ids=["car"],
        cls=np.array([C.CAR]),
        inst=np.array([7]),
        xy=np.array([[14.0, 4.0]]),
        yaw=np.zeros(1),
        length=np.array([4.5]),
        width=np.array([1.8]),
        height=np.array([1.5]),
        speed=np.zeros(1),
    )
    ego = EgoState(np.array([0.0, 0.0]), 0.0, 0.0, 4.5, 1.8)
    raster = Rasteriser(scene, rig("tri"))
    # the premise: by their centres the building is nearer than the car in front of it
    cam = np.array([0.5, 0.0, 1.5])
    building_centre, car_centre = np.array([-5.0, 7.0, 5.0]), np.array([14.0, 4.0, 0.75])
    assert np.linalg.norm(building_centre - cam) < np.linalg.norm(car_centre - cam) + 1.0
    agree, counts = _agreement(raster, ego, car)
    ours, ref = counts[7]
    assert ref > 20 and _counts_match(ours, ref), (ours, ref)
    assert agree >= 0.995


def test_recorded_scenario_frames_match_ray_casting():
    """Frames of the scripted driver in the four DOS scenarios (every 25th step of an episode
    in the unseen town): ≥ 99.5 % of all their pixels agree (≥ 99 % in every frame), and the
    hidden actor's visible-pixel counts match."""
    from aegis.envs.core import DrivingCore
    from aegis.envs.scenarios import make_scenario

    agree_all = []
    for name, case in (("dos1", 6), ("dos2", 9), ("dos3", 11), ("dos4", 7)):
        core = DrivingCore(make_scenario(name, town="test", case=case), instance=True)
        try:
            core.reset(0)
            for k in range(300):
                _, _, term, trunc, _ = core.step(core.expert_action())
                if term or trunc:
                    break
                if k % 25:
                    continue
                w = core.world
                agree, counts = _agreement(core.raster, w.ego, w.actors)
                agree_all.append(agree)
                hid = core.scenario.hidden_id
                if hid in w.actors.ids:
                    ours, ref = counts[int(w.actors.inst[w.actors.index(hid)])]
                    assert _counts_match(ours, ref), (name, k, ours, ref)
        finally:
            core.close()
    assert len(agree_all) >= 12
    assert min(agree_all) >= 0.99 and np.mean(agree_all) >= 0.995, agree_all
