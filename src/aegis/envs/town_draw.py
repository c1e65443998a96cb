"""Towns drawn from an integer seed: every family's parameters from documented ranges.

``town_spec("left_turn", 1234)`` draws a town of the left-turn family from seed 1234: its
geometry (junction angles, arm lengths, lane count and width, sidewalk), its speed limit,
its roadside (each class of :data:`ROADSIDE` present with its probability, at drawn offsets
and spacings; water under a bridge on one arm) and its traffic (the scenario config keys of
:data:`TRAFFIC`, which the scenario applies under the user's own overrides). The ranges
cover the hand-made ``train`` and ``test`` towns of each family (:mod:`aegis.envs.towns`),
which stay exactly as they are. What the scenarios need of a town's topology — the edge ids
they drive on, DOS's crossing ``M`` 30 m before the junction and its 130 m approach, the
car-following road's 520 m — is the same in every town, so every scenario case (DOS's 25)
is defined on every drawn town.

The split: seeds in ``[0, HELD_OUT_FROM)`` are for training, seeds from
:data:`HELD_OUT_FROM` on are never trained on (the trainers refuse them) and are the unseen
towns of the generalisation evaluation. A town is a pure function of (family, seed,
:data:`DRAW_VERSION`): the same seed gives the same digest, hence the same cached net.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from aegis.envs.town_build import (
    TownSpec,
    half_width,
    junction_spec,
    road_spec,
    row,
    side_row,
)

#: seeds from here on are never trained on: the unseen towns
HELD_OUT_FROM = 1_000_000
#: bump when the draw changes (it seeds the generator, so every drawn town changes)
DRAW_VERSION = 1
_FAMILY_KEY = {"car_following": 1, "left_turn": 2, "dos": 3}

#: per family: parameter → (low, high) uniform range, or a tuple of choices; lengths [m],
#: angles [deg], speeds [m/s]. Documented in docs/scenarios.md "Towns from a seed".
GEOMETRY: dict[str, dict[str, Any]] = {
    "car_following": {
        "lanes": (1, 2),
        "lane_width": (3.0, 3.8),
        "curve_amplitude": (0.0, 20.0),
        "curve_wavelength": (250.0, 450.0),
        "speed_limit": (11.0, 16.0),
    },
    "left_turn": {
        "lanes": (1, 2),
        "lane_width": (3.0, 3.8),
        "sidewalk": (1.5, 3.2),
        "speed_limit": (10.0, 13.9),
        "north_angle": (75.0, 105.0),  # the oncoming arm; the ego's arm S is at −90°
        "west_angle": (162.0, 198.0),  # the exit arm
        "east_angle": (-12.0, 12.0),
        "north_length": (100.0, 120.0),
        "west_length": (85.0, 125.0),
        "east_length": (80.0, 100.0),
        "bridge": 0.3,  # probability of water under a bridge on the exit arm
    },
    "dos": {
        "lanes": (2,),  # DOS's cases put actors in the second lane of each direction
        "lane_width": (3.1, 3.6),
        "sidewalk": (2.0, 3.2),
        "speed_limit": (12.0, 14.0),
        "north_angle": (82.0, 98.0),
        "west_angle": (170.0, 190.0),
        "east_angle": (-10.0, 10.0),
    },
}

#: roadside classes: kind → (probability per town, offset from the road edge [m], spacing [m]);
#: junction families place a row on both sides of every arm, the road on each side apart
ROADSIDE: dict[str, dict[str, tuple]] = {
    "car_following": {
        "tree": (0.7, (3.0, 12.0), (6.0, 18.0)),
        "bush": (0.3, (2.0, 3.0), (3.0, 8.0)),
        "fence": (0.3, (1.5, 1.6), (0.0, 0.0)),
        "guard_rail": (0.35, (1.0, 1.1), (0.0, 0.0)),
        "wall": (0.2, (4.0, 4.5), (0.0, 0.0)),
        "building": (0.4, (12.0, 35.0), (35.0, 90.0)),
        "pole": (0.3, (3.0, 3.2), (25.0, 40.0)),
        "parked": (0.2, (4.0, 6.0), (6.0, 30.0)),
    },
    "left_turn": {
        "building": (0.5, (2.0, 4.0), (14.0, 22.0)),
        "tree": (0.5, (3.0, 10.0), (8.0, 14.0)),
        "fence": (0.35, (0.8, 0.9), (0.0, 0.0)),
        "pole": (0.5, (-0.4, -0.3), (20.0, 30.0)),
        "parked": (0.25, (3.0, 5.0), (6.0, 25.0)),
    },
    "dos": {  # built up: the corners of the junction hide the cross roads (DOS3, DOS4)
        "building": (1.0, (1.5, 3.0), (13.0, 18.0)),
        "tree": (0.5, (2.5, 8.0), (7.0, 12.0)),
        "fence": (0.35, (0.6, 0.7), (0.0, 0.0)),
        "pole": (0.5, (-0.4, -0.3), (18.0, 25.0)),
        "parked": (0.2, (3.0, 5.0), (6.0, 25.0)),
    },
}

#: traffic drawn per town: dotted scenario config key → (low, high); a pair of ranges
#: draws a [low, high] config range. DOS's actors are timed by its case table instead.
TRAFFIC: dict[str, dict[str, Any]] = {
    "car_following": {
        "lead.max_speed": (7.0, 9.0),
        "lead.brake_prob": (0.4, 0.6),
    },
    "left_turn": {
        "oncoming.speed": ((2.6, 3.4), (4.4, 5.6)),
        "oncoming.gap": ((5.5, 6.5), (9.0, 11.0)),
    },
    "dos": {},
}


def _uniform(rng: np.random.Generator, spec: Any) -> Any:
    if len(spec) == 2 and all(isinstance(v, float) for v in spec):
        return round(float(rng.uniform(*spec)), 3)
    return spec[int(rng.integers(len(spec)))]


def _traffic(family: str, rng: np.random.Generator) -> dict:
    """Nested scenario config overrides drawn from :data:`TRAFFIC`."""
    out: dict = {}
    for key, spec in TRAFFIC[family].items():
        if isinstance(spec[0], tuple):
            value: Any = [_uniform(rng, spec[0]), _uniform(rng, spec[1])]
        else:
            value = _uniform(rng, spec)
        head, leaf = key.split(".")
        out.setdefault(head, {})[leaf] = value
    return out


def _kinds(family: str, rng: np.random.Generator) -> list[str]:
    """The roadside classes present: each with its probability, at least one."""
    kinds = [k for k, (p, _, _) in ROADSIDE[family].items() if rng.random() < p]
    return kinds or [str(rng.choice(list(ROADSIDE[family])))]


def _spacing(rng: np.random.Generator, spacing: tuple[float, float]) -> tuple[float, float]:
    if spacing == (0.0, 0.0):
        return spacing
    lo = round(float(rng.uniform(spacing[0], 0.5 * (spacing[0] + spacing[1]))), 2)
    return lo, round(max(lo, float(rng.uniform(lo, spacing[1]))), 2)


def _car_following(seed: int, rng: np.random.Generator) -> TownSpec:
    g = {k: _uniform(rng, v) for k, v in GEOMETRY["car_following"].items()}
    h = half_width(g["lanes"], g["lane_width"], 0.0)
    rows = []
    for kind in _kinds("car_following", rng):
        _, offset, spacing = ROADSIDE["car_following"][kind]
        sides = (1, -1) if rng.random() < 0.6 else (int(rng.choice((1, -1))),)
        for side in sides:
            start = float(rng.uniform(0.0, 120.0)) if kind == "fence" else 0.0
            stop = start + float(rng.uniform(150.0, 400.0)) if kind == "fence" else None
            rows.append(
                side_row(side, kind, h, offset, _spacing(rng, spacing), start=start, stop=stop)
            )
    return road_spec(
        name=f"car_following-s{seed}",
        variant="seed",
        lanes=g["lanes"],
        width=g["lane_width"],
        amplitude=g["curve_amplitude"],
        wavelength=g["curve_wavelength"],
        speed=g["speed_limit"],
        rows=rows,
        background="terrain" if rng.random() < 0.6 else "ground",
        rng=rng,
        traffic=_traffic("car_following", rng),
    )


def _junction(family: str, seed: int, rng: np.random.Generator) -> TownSpec:
    g = {k: _uniform(rng, v) for k, v in GEOMETRY[family].items() if k != "bridge"}
    lanes, width, sw = g["lanes"], g["lane_width"], g["sidewalk"]
    edge = half_width(lanes, width, sw)
    if family == "left_turn":
        arms = {
            "S": (-90.0, 90.0),
            "N": (g["north_angle"], g["north_length"]),
            "W": (g["west_angle"], g["west_length"]),
            "E": (g["east_angle"], g["east_length"]),
        }
        bridge = "W" if rng.random() < GEOMETRY["left_turn"]["bridge"] else None
    else:
        arms = {
            "S": (-90.0, 160.0),
            "N": (g["north_angle"], 90.0),
            "W": (g["west_angle"], 80.0),
            "E": (g["east_angle"], 80.0),
        }
        bridge = None
    rows = []
    for kind in _kinds(family, rng):
        _, offset, spacing = ROADSIDE[family][kind]
        start = round(float(rng.uniform(8.0, 16.0)), 2)
        stop = round(start + float(rng.uniform(25.0, 110.0)), 2) if kind == "fence" else None
        rows.append(row(kind, edge, offset, _spacing(rng, spacing), start=start, stop=stop))
    return junction_spec(
        name=f"{family}-s{seed}",
        family=family,
        variant="seed",
        arms=arms,
        lanes=lanes,
        width=width,
        sidewalk=sw,
        speed=g["speed_limit"],
        tl=family == "dos",
        mid=("S", 30.0) if family == "dos" else None,
        roadside={"*": rows},
        background="terrain" if rng.random() < 0.5 else "ground",
        seed=rng,
        bridge_arm=bridge,
        traffic=_traffic(family, rng),
    )


def drawn_town(family: str, seed: int) -> TownSpec:
    """The town of ``family`` drawn from ``seed`` (an int >= 0)."""
    if family not in _FAMILY_KEY:
        raise ValueError(f"unknown town family {family!r}; valid: {sorted(_FAMILY_KEY)}")
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0:
        raise ValueError(f"a town seed must be an int >= 0, got {seed!r}")
    seed = int(seed)
    rng = np.random.default_rng([DRAW_VERSION, _FAMILY_KEY[family], seed])
    spec = _car_following(seed, rng) if family == "car_following" else _junction(family, seed, rng)
    spec.meta["seed"] = seed
    return spec


def parse_town(value: str | int) -> str | int:
    """A town as a command line or config gives it: ``"train"``, ``"test"`` or an int seed
    (``"1234"`` → 1234)."""
    if isinstance(value, str) and value not in ("train", "test"):
        try:
            value = int(value)
        except ValueError:
            raise ValueError(
                f"a town is 'train', 'test' or an int seed >= 0, got {value!r}"
            ) from None
    if isinstance(value, str):
        return value
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < 0:
        raise ValueError(f"a town is 'train', 'test' or an int seed >= 0, got {value!r}")
    return int(value)


def parse_towns(value: Any) -> list[str | int]:
    """The towns of a training run: one town, a list of towns, or a seed range — ``"0..15"``
    (both ends included) or ``{"range": [0, 16]}`` (end excluded, as Python's ``range``)."""
    if isinstance(value, dict):
        if set(value) != {"range"} or len(value["range"]) != 2:
            raise ValueError(f"a town range is {{'range': [start, stop]}}, got {value!r}")
        a, b = (parse_town(v) for v in value["range"])
        if not isinstance(a, int) or not isinstance(b, int) or b <= a:
            raise ValueError(f"a town range needs int seeds start < stop, got {value!r}")
        return list(range(a, b))
    if isinstance(value, str) and ".." in value:
        lo, _, hi = value.partition("..")
        return parse_towns({"range": [lo, int(parse_town(hi)) + 1]})
    if isinstance(value, (list, tuple)):
        if not value:
            raise ValueError("a list of towns must not be empty")
        return [parse_town(v) for v in value]
    return [parse_town(value)]
