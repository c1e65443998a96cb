from __future__ import annotations

import numpy as np
import pytest

from aegis.envs import classes as C
from aegis.envs.sumo_scene import scene_for
from aegis.envs.towns import FAMILIES, build_town, town_spec


def test_spec_is_deterministic():
    for fam in FAMILIES:
        assert town_spec(fam, "train").digest() == town_spec(fam, "train").digest()


@pytest.mark.parametrize("family", FAMILIES)
def test_train_and_test_towns_differ(family):
    a, b = town_spec(family, "train"), town_spec(family, "test")
    assert a.digest() != b.digest()
    differs = [
        k
        for k in ("lanes", "lane_width", "curve_amplitude", "arms", "sidewalk")
        if a.meta.get(k) != b.meta.get(k)
    ]
    assert differs, "train and test towns must differ in road geometry"
    assert {p.cls for p in a.polys} != {p.cls for p in b.polys}, "roadside classes must differ"


@pytest.mark.parametrize("family", FAMILIES)
def test_build_and_scene(family, tmp_path):
    files = build_town(town_spec(family, "test"), root=tmp_path)
    assert files.net.exists() and files.polys.exists()
    scene = scene_for(files)
    ground = {c for c, _ in scene.ground}
    assert C.ROAD in ground
    prism_classes = {p.cls for p in scene.prisms}
    assert prism_classes & {C.BUILDING, C.FENCE, C.VEGETATION, C.WALL, C.GUARD_RAIL}
    assert len(scene.lines) > 0
    # a second build reuses the cache
    assert build_town(town_spec(family, "test"), root=tmp_path).net == files.net


def test_unknown_family_and_variant():
    with pytest.raises(ValueError, match="unknown town family"):
        town_spec("highway", "train")
    with pytest.raises(ValueError, match="unknown town variant"):
        town_spec("dos", "validation")


def test_left_turn_test_town_has_bridge_and_water():
    scene = scene_for(build_town(town_spec("left_turn", "test")))
    assert C.BRIDGE in {p.cls for p in scene.prisms}
    assert C.WATER in {c for c, _ in scene.ground}
    assert np.isfinite(scene.bounds).all()


def test_left_turn_town_with_changes():
    """A named left-turn town with one factor changed (benchmarks/test_town_factors.py):
    only that factor differs, the named town itself is untouched, bad names are refused."""
    from aegis.envs.towns import left_turn_town

    paper = town_spec("left_turn", "test")
    one_lane = left_turn_town("test", lanes=1)
    assert one_lane.meta["lanes"] == 1 and paper.meta["lanes"] == 2
    assert one_lane.meta["arms"] == paper.meta["arms"]
    assert one_lane.digest() != paper.digest()
    assert (
        left_turn_town("test").digest() == paper.digest() == town_spec("left_turn", "test").digest()
    )
    with pytest.raises(ValueError, match="unknown town variant"):
        left_turn_town("validation")
