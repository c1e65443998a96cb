"""The towns of every family: the paper protocol's named ``train`` and ``test`` towns, and
(:func:`town_spec` with an int) the towns drawn from a seed (:mod:`aegis.envs.town_draw`).

Every scenario family has a *train* and a *test* town that differ in lane width, lane count,
curvature, junction geometry and roadside classes (the paper trains and tests in different
CARLA towns). Building and caching: :mod:`aegis.envs.town_build`.
"""

from __future__ import annotations

import numpy as np

from aegis.envs.town_build import (
    BUILD_VERSION,
    TYPES_XML,
    EdgeDef,
    PolyDef,
    TownFiles,
    TownSpec,
    build_town,
    cache_dir,
    half_width,
    junction_spec,
    road_spec,
    row,
    side_row,
)
from aegis.envs.town_draw import drawn_town

FAMILIES = ("car_following", "left_turn", "dos")
VARIANTS = ("train", "test")


def car_following_town(variant: str) -> TownSpec:
    """A long two-way road: rural and curvy (train) or a wide mountain highway (test)."""
    rng = np.random.default_rng(11 if variant == "train" else 12)
    if variant == "train":
        lanes, width, amp, wave = 1, 3.0, 18.0, 260.0
        h = half_width(lanes, width, 0.0)
        rows = [
            side_row(1, "tree", h, (3, 12), (6, 16), start=0.0),
            side_row(-1, "tree", h, (3, 12), (6, 16), start=0.0),
            side_row(-1, "fence", h, (1.5, 1.6), (0, 0), start=40, stop=260),
            side_row(1, "bush", h, (2, 3), (3, 8), start=0.0),
            side_row(1, "building", h, (25, 40), (40, 90), start=0.0),
        ]
        background = "terrain"
    else:
        lanes, width, amp, wave = 2, 3.75, 8.0, 420.0
        h = half_width(lanes, width, 0.0)
        rows = [
            side_row(1, "guard_rail", h, (1.0, 1.1), (0, 0), start=0.0),
            side_row(-1, "guard_rail", h, (1.0, 1.1), (0, 0), start=0.0),
            side_row(1, "wall", h, (4, 4.5), (0, 0), start=0.0),
            side_row(-1, "tree", h, (5, 20), (10, 25), start=0.0),
            side_row(-1, "pole", h, (3, 3.2), (30, 30), start=0.0),
        ]
        background = "ground"
    return road_spec(
        name=f"car_following-{variant}",
        variant=variant,
        lanes=lanes,
        width=width,
        amplitude=amp,
        wavelength=wave,
        speed=16.0,
        rows=rows,
        background=background,
        rng=rng,
    )


def _named_junction(
    family: str,
    variant: str,
    *,
    lanes: int,
    width: float,
    sidewalk: float,
    arms: dict[str, tuple[float, float]],
    rows: dict[str, list[tuple]],
    speed: float,
    background: str,
    seed: int,
    bridge_arm: str | None = None,
) -> TownSpec:
    """A named junction town: ``rows`` maps an arm (``"*"``: every arm) to its roadside
    rows ``(kind, offset, spacing, start[, stop])`` from the road's edge; DOS towns are
    signalised, with the mid-block crossing 30 m before the junction."""
    edge = lanes * width + sidewalk
    roadside = {
        arm: [
            row(kind, edge, off, sp, start=start, stop=stop[0] if stop else None)
            for kind, off, sp, start, *stop in items
        ]
        for arm, items in rows.items()
    }
    dos = family == "dos"
    return junction_spec(
        name=f"{family}-{variant}",
        family=family,
        variant=variant,
        arms=arms,
        lanes=lanes,
        width=width,
        sidewalk=sidewalk,
        speed=speed,
        tl=dos,
        mid=("S", 30.0) if dos else None,
        roadside=roadside,
        background=background,
        seed=seed,
        bridge_arm=bridge_arm,
    )


#: the left-turn family's named towns as :func:`_named_junction` arguments: a small
#: orthogonal one-lane town (train) and a skewed two-lane cross junction with a bridge over
#: water and vegetation (test). ``benchmarks/test_town_factors.py`` varies them one at a time.
LEFT_TURN_TOWNS: dict[str, dict] = {
    "train": {
        "lanes": 1,
        "width": 3.2,
        "sidewalk": 2.0,
        "arms": {"S": (-90.0, 90.0), "N": (90.0, 110.0), "W": (180.0, 90.0), "E": (0.0, 90.0)},
        "rows": {"*": [("building", (2, 4), (14, 20), 12), ("pole", (-0.4, -0.3), (20, 30), 10)]},
        "speed": 11.0,
        "background": "ground",
        "seed": 21,
    },
    "test": {
        "lanes": 2,
        "width": 3.6,
        "sidewalk": 3.0,
        "arms": {"S": (-90.0, 90.0), "N": (78.0, 110.0), "W": (165.0, 120.0), "E": (-10.0, 90.0)},
        "rows": {
            "*": [("tree", (3, 10), (8, 14), 15), ("fence", (0.8, 0.9), (0, 0), 14, 45)],
            "W": [("building", (2, 5), (14, 22), 100)],
        },
        "speed": 11.0,
        "background": "terrain",
        "seed": 22,
        "bridge_arm": "W",
    },
}


def left_turn_town(variant: str, **changes) -> TownSpec:
    """Unprotected left-turn junction: the named ``variant`` of :data:`LEFT_TURN_TOWNS`, with
    ``changes`` (:func:`_named_junction` arguments) applied on top (none for the paper's
    towns)."""
    if variant not in LEFT_TURN_TOWNS:
        raise ValueError(f"unknown town variant {variant!r}; valid: {list(LEFT_TURN_TOWNS)}")
    return _named_junction("left_turn", variant, **{**LEFT_TURN_TOWNS[variant], **changes})


def dos_town(variant: str) -> TownSpec:
    """Occlusion town: a two-lane-per-direction approach with a mid-block crossing ``M``
    30 m before a signalised junction ``C`` (train: orthogonal, buildings; test: skewed,
    wider lanes, vegetation and fences)."""
    if variant == "train":
        return _named_junction(
            "dos",
            variant,
            lanes=2,
            width=3.2,
            sidewalk=2.5,
            arms={"S": (-90.0, 160.0), "N": (90.0, 90.0), "W": (180.0, 80.0), "E": (0.0, 80.0)},
            rows={"*": [("building", (1.5, 3), (13, 18), 12), ("pole", (-0.4, -0.3), (18, 25), 8)]},
            speed=13.0,
            background="ground",
            seed=31,
        )
    return _named_junction(
        "dos",
        variant,
        lanes=2,
        width=3.5,
        sidewalk=3.0,
        arms={"S": (-90.0, 160.0), "N": (95.0, 90.0), "W": (172.0, 80.0), "E": (-8.0, 80.0)},
        rows={
            "*": [
                ("tree", (2.5, 8), (7, 12), 12),
                ("fence", (0.6, 0.7), (0, 0), 45, 150),
                ("building", (12, 16), (18, 30), 20),
            ]
        },
        speed=13.0,
        background="terrain",
        seed=32,
    )


_GENERATORS = {"car_following": car_following_town, "left_turn": left_turn_town, "dos": dos_town}


def town_spec(family: str, variant: str | int) -> TownSpec:
    """The spec of a town family's ``train`` or ``test`` variant, or of the town drawn from an
    integer seed (:mod:`aegis.envs.town_draw`)."""
    if family not in _GENERATORS:
        raise ValueError(f"unknown town family {family!r}; valid: {sorted(_GENERATORS)}")
    if not isinstance(variant, str):
        return drawn_town(family, variant)
    if variant not in VARIANTS:
        raise ValueError(
            f"unknown town variant {variant!r}; valid: {list(VARIANTS)} or an int seed >= 0"
        )
    return _GENERATORS[family](variant)


__all__ = [
    "BUILD_VERSION",
    "FAMILIES",
    "TYPES_XML",
    "VARIANTS",
    "EdgeDef",
    "PolyDef",
    "TownFiles",
    "TownSpec",
    "build_town",
    "cache_dir",
    "town_spec",
]
