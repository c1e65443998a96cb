"""Towns drawn from a seed: deterministic, within their documented ranges, buildable by two
processes at once, drivable by every scenario, and honest (``-m slow``: 20 seeds per family)."""

from __future__ import annotations

import multiprocessing as mp

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import aegis.envs  # noqa: F401  (registers aegis/*-v0)
from aegis.envs.card import drive, honesty_failures
from aegis.envs.registration import ENV_IDS
from aegis.envs.scenarios import SCENARIOS, make_scenario
from aegis.envs.town_draw import GEOMETRY, HELD_OUT_FROM, parse_town, parse_towns
from aegis.envs.towns import FAMILIES, VARIANTS, build_town, town_spec

#: the six shipped scenarios (not one a test module defines: its id is registered by that test)
SHIPPED = sorted(ENV_IDS.values())

#: the paper protocol's towns, as they were before towns could be drawn: they must not move
NAMED_DIGESTS = {
    ("car_following", "train"): "bc8843972ddaaddc",
    ("car_following", "test"): "a3450cfa9f7645e3",
    ("left_turn", "train"): "d0ff61307cd0a9dd",
    ("left_turn", "test"): "710a403ad9cbafdd",
    ("dos", "train"): "70cfef6e25c28466",
    ("dos", "test"): "2ac70ede59d74532",
}
#: 20 random seeds (fixed here so that a failure names its towns)
HONESTY_SEEDS = np.random.default_rng(2026).integers(0, HELD_OUT_FROM, 20).tolist()


def test_named_towns_are_unchanged():
    for fam in FAMILIES:
        for var in VARIANTS:
            assert town_spec(fam, var).digest() == NAMED_DIGESTS[fam, var], (fam, var)


@pytest.mark.parametrize("family", FAMILIES)
def test_a_seed_gives_one_town_and_seeds_differ(family):
    a, b, c = town_spec(family, 5), town_spec(family, 5), town_spec(family, 6)
    assert a.digest() == b.digest() and a.digest() != c.digest()
    assert a.name == f"{family}-s5" and a.meta["seed"] == 5
    specs = [town_spec(family, s) for s in range(12)]
    assert len({s.meta["lane_width"] for s in specs}) == 12
    assert len({frozenset(p.cls for p in s.polys) for s in specs}) > 2, "roadside must vary"


@pytest.mark.parametrize("family", FAMILIES)
def test_drawn_parameters_lie_in_ranges_that_cover_train_and_test(family):
    ranges = GEOMETRY[family]
    named = [town_spec(family, v).meta for v in VARIANTS]
    drawn = [town_spec(family, s).meta for s in range(40)]
    lo, hi = ranges["lane_width"]
    assert all(lo <= m["lane_width"] <= hi for m in drawn)
    if family != "dos":  # DOS keeps two lanes per direction in every town
        assert all(m["lanes"] in ranges["lanes"] for m in named)
        assert {m["lanes"] for m in drawn} == set(ranges["lanes"])
    assert all(lo <= m["lane_width"] <= hi for m in named), "ranges must cover train and test"
    if family == "car_following":
        lo, hi = ranges["curve_amplitude"]
        assert all(lo <= m["curve_amplitude"] <= hi for m in named + drawn)
    else:
        lo, hi = ranges["sidewalk"]
        assert all(lo <= m["sidewalk"] <= hi for m in named + drawn)
        lo, hi = ranges["west_angle"]
        assert all(lo <= m["arms"]["W"][0] <= hi for m in named + drawn)


def test_left_turn_towns_draw_water_and_bridges_sometimes():
    bridged = [bool(town_spec("left_turn", s).bridge_edges) for s in range(30)]
    assert 0 < sum(bridged) < 30


def test_traffic_is_drawn_and_applied_under_the_users_config():
    spec = town_spec("left_turn", 3)
    drawn = spec.meta["traffic"]["oncoming"]["speed"]
    sc = make_scenario("left_turn", town=3)
    assert sc.config["oncoming"]["speed"] == drawn
    mine = make_scenario("left_turn", town=3, config={"oncoming": {"speed": [4.0, 4.0]}})
    assert mine.config["oncoming"]["speed"] == [4.0, 4.0]
    assert "traffic" not in town_spec("left_turn", "train").meta


def test_bad_towns_are_refused_clearly():
    for bad in (-1, 1.5, True, "valid"):
        with pytest.raises(ValueError, match="town"):
            town_spec("dos", bad) if not isinstance(bad, str) else make_scenario("dos1", town=bad)
    assert parse_town("1234") == 1234 and parse_town("test") == "test"
    with pytest.raises(ValueError, match="'train', 'test' or an int seed"):
        parse_town("towns")
    assert parse_towns("0..3") == [0, 1, 2, 3]
    assert parse_towns({"range": [4, 6]}) == [4, 5]
    assert parse_towns(["train", 7]) == ["train", 7]
    with pytest.raises(ValueError, match="start < stop"):
        parse_towns({"range": [5, 5]})


def _build(args):
    root, seed, barrier = args
    barrier.wait()
    files = build_town(town_spec("left_turn", seed), root=root)
    return str(files.net), files.net.read_bytes()


def test_two_processes_building_one_town_at_once(tmp_path):
    ctx = mp.get_context("spawn")
    with ctx.Manager() as m:
        barrier = m.Barrier(2)
        with ctx.Pool(2) as pool:
            (p1, b1), (p2, b2) = pool.map(_build, [(tmp_path, 42, barrier)] * 2)
    assert p1 == p2 and b1 == b2 and len(b1) > 1000
    assert [p.name for p in tmp_path.iterdir() if p.name.startswith(".")] == []


@pytest.mark.parametrize("name", SHIPPED)
def test_gym_make_with_a_town_seed_passes_check_env(name):
    env_id = SCENARIOS[name].env_id
    env = gym.make(env_id, town=1234).unwrapped
    try:
        check_env(env, skip_render_check=True)
        assert env.scenario.files.spec.name.endswith("-s1234")
    finally:
        env.close()


@pytest.mark.slow
@pytest.mark.parametrize("family", FAMILIES)
def test_check_env_on_20_random_seeds(family):
    name = {"car_following": "car_following", "left_turn": "left_turn", "dos": "dos2"}[family]
    rng = np.random.default_rng(7)
    for seed in rng.integers(0, HELD_OUT_FROM, 20).tolist():
        env = gym.make(SCENARIOS[name].env_id, town=int(seed)).unwrapped
        try:
            check_env(env, skip_render_check=True)
        finally:
            env.close()


def _card(name: str) -> tuple[str, dict]:
    pols = ("1.0", "0.6", "0.3", "0.0", "-1", "expert")
    return name, drive(name, HONESTY_SEEDS, policies=pols)


@pytest.mark.slow
def test_drawn_towns_are_honest():
    """The difficulty card's properties (aegis.envs.card) over 20 drawn towns per scenario:
    blind throttles crash, the scripted driver succeeds and earns most, full brake neither
    crashes nor arrives, DOS's hidden actor hides until its occluder, then shows."""
    with mp.get_context("spawn").Pool(2, maxtasksperchild=1) as pool:
        cards = dict(pool.map(_card, SHIPPED))
    bad = {
        name: honesty_failures(rows, dos=SCENARIOS[name].n_cases > 0)
        for name, rows in cards.items()
    }
    assert not any(bad.values()), bad
