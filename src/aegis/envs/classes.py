"""Semantic class ids (CARLA 0.9.14 / Cityscapes-style tags) and a display palette."""

from __future__ import annotations

import numpy as np

UNLABELED = 0
ROAD = 1
SIDEWALK = 2
BUILDING = 3
WALL = 4
FENCE = 5
POLE = 6
TRAFFIC_LIGHT = 7
TRAFFIC_SIGN = 8
VEGETATION = 9
TERRAIN = 10
SKY = 11
PEDESTRIAN = 12
RIDER = 13
CAR = 14
TRUCK = 15
BUS = 16
TRAIN = 17
MOTORCYCLE = 18
BICYCLE = 19
STATIC = 20
DYNAMIC = 21
OTHER = 22
WATER = 23
ROAD_LINE = 24
GROUND = 25
BRIDGE = 26
RAIL_TRACK = 27
GUARD_RAIL = 28

NUM_CLASSES = 29

CLASS_NAMES: dict[int, str] = {
    UNLABELED: "unlabeled",
    ROAD: "road",
    SIDEWALK: "sidewalk",
    BUILDING: "building",
    WALL: "wall",
    FENCE: "fence",
    POLE: "pole",
    TRAFFIC_LIGHT: "traffic_light",
    TRAFFIC_SIGN: "traffic_sign",
    VEGETATION: "vegetation",
    TERRAIN: "terrain",
    SKY: "sky",
    PEDESTRIAN: "pedestrian",
    RIDER: "rider",
    CAR: "car",
    TRUCK: "truck",
    BUS: "bus",
    TRAIN: "train",
    MOTORCYCLE: "motorcycle",
    BICYCLE: "bicycle",
    STATIC: "static",
    DYNAMIC: "dynamic",
    OTHER: "other",
    WATER: "water",
    ROAD_LINE: "road_line",
    GROUND: "ground",
    BRIDGE: "bridge",
    RAIL_TRACK: "rail_track",
    GUARD_RAIL: "guard_rail",
}
CLASS_IDS: dict[str, int] = {name: cid for cid, name in CLASS_NAMES.items()}

#: Classes a driver must not hit (used by the focus-category analysis and the observers).
ACTOR_CLASSES = (PEDESTRIAN, RIDER, CAR, TRUCK, BUS, MOTORCYCLE, BICYCLE)

#: The policy encoder's one-hot class groups (``network.class_encoding: groups``): one input
#: channel per group, 1 where a pixel's class is in it; sky and unlabeled are in none (all 0).
CLASS_GROUPS: dict[str, tuple[int, ...]] = {
    "drivable": (ROAD, ROAD_LINE, BRIDGE),
    "walkable": (SIDEWALK, TERRAIN, GROUND),
    "structure": (
        BUILDING,
        WALL,
        FENCE,
        POLE,
        TRAFFIC_LIGHT,
        TRAFFIC_SIGN,
        VEGETATION,
        STATIC,
        DYNAMIC,
        OTHER,
        WATER,
        RAIL_TRACK,
        GUARD_RAIL,
    ),
    "vehicle": (CAR, TRUCK, BUS, TRAIN, MOTORCYCLE, BICYCLE),
    "person": (PEDESTRIAN, RIDER),
}


# CARLA's Cityscapes palette (RGB), indexed by class id.
PALETTE = np.array(
    [
        (0, 0, 0),
        (128, 64, 128),
        (244, 35, 232),
        (70, 70, 70),
        (102, 102, 156),
        (190, 153, 153),
        (153, 153, 153),
        (250, 170, 30),
        (220, 220, 0),
        (107, 142, 35),
        (152, 251, 152),
        (70, 130, 180),
        (220, 20, 60),
        (255, 0, 0),
        (0, 0, 142),
        (0, 0, 70),
        (0, 60, 100),
        (0, 80, 100),
        (0, 0, 230),
        (119, 11, 32),
        (110, 190, 160),
        (170, 120, 50),
        (55, 90, 80),
        (45, 60, 150),
        (157, 234, 50),
        (81, 0, 81),
        (150, 100, 100),
        (230, 150, 140),
        (180, 165, 180),
    ],
    dtype=np.uint8,
)


def class_id(name: str) -> int:
    """Return the class id for a class name such as ``"building"``."""
    try:
        return CLASS_IDS[name]
    except KeyError:
        raise ValueError(f"unknown semantic class {name!r}; valid: {sorted(CLASS_IDS)}") from None


def colorize(mask: np.ndarray) -> np.ndarray:
    """Map a class-id image ``(..., H, W)`` to RGB ``(..., H, W, 3)`` with :data:`PALETTE`."""
    return PALETTE[np.asarray(mask, dtype=np.intp) % NUM_CLASSES]
