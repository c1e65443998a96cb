"""Behaviour of the scenarios: dangerous, solvable, occluded, deterministic."""

from __future__ import annotations

import numpy as np
import pytest

from aegis.envs.core import DrivingCore, gap_reward
from aegis.envs.scenarios import SCENARIOS, make_scenario
from aegis.envs.sumo_session import SumoSession
from aegis.envs.world import Actors


def _episode(core: DrivingCore, policy, seed: int, max_steps: int = 2000) -> dict:
    core.reset(seed)
    total, idle = 0.0, 0.0
    for _ in range(max_steps):
        _, r, term, trunc, info = core.step(policy(core))
        total += r
        idle += info["reward_terms"]["idle"]
        if term or trunc:
            break
    return {**info, "return": total, "idle_steps": idle, "truncated": trunc}


@pytest.fixture
def core_factory():
    made = []

    def make(name, **kw):
        for c in made:
            c.close()
        made.clear()
        instance = kw.pop("instance", False)
        core = DrivingCore(make_scenario(name, **kw), instance=instance)
        made.append(core)
        return core

    yield make
    for c in made:
        c.close()


def test_full_throttle_collides_in_car_following(core_factory):
    core = core_factory("car_following")
    results = [_episode(core, lambda c: 1.0, seed) for seed in range(3)]
    assert all(r["collision"] for r in results)
    assert all(r["return"] < -100 for r in results)


def test_full_brake_never_collides_and_pays_idle(core_factory):
    core = core_factory("car_following")
    r = _episode(core, lambda c: -1.0, 0)
    assert not r["collision"] and not r["goal"] and r["truncated"]
    assert r["idle_steps"] > 0.9 * core.cfg["time_limit"]
    # idle convention: weight -1 times the stopped indicator → a penalty per stopped step
    assert core.cfg["reward"]["idle"] < 0


@pytest.mark.parametrize("name", ["car_following", "left_turn"])
@pytest.mark.parametrize("town", ["train", "test"])
def test_scripted_driver_succeeds_in_most_cases(core_factory, name, town):
    core = core_factory(name, town=town)
    results = [_episode(core, lambda c: c.expert_action(), seed) for seed in range(6)]
    goals = sum(r["goal"] for r in results)
    assert goals >= 5, [(r["goal"], r["collision"]) for r in results]


def test_left_turn_is_dangerous(core_factory):
    core = core_factory("left_turn")
    # no pedestrians: SUMO skips its junction collision check, so the crashes in the
    # junction counted here come from the env's own footprint test
    assert not core.sim.junction_collisions
    assert core_factory("dos1", case=0).sim.junction_collisions
    core = core_factory("left_turn")
    results = [_episode(core, lambda c: 1.0, seed) for seed in range(8)]
    assert sum(r["collision"] for r in results) >= 4


def _keep_speed(core):
    v0 = core._v0
    return core.scenario.speed_to_action(core.world.ego.speed, v0)


@pytest.mark.parametrize("name", ["dos1", "dos2"])
def test_pedestrian_collision_detected(core_factory, name):
    core = core_factory(name, case=1)
    core.reset(0)
    core._v0 = core.world.ego.speed
    hit_ped = False
    for _ in range(400):
        _, _, term, trunc, info = core.step(_keep_speed(core))
        if term or trunc:
            a = core.world.actors
            if info["collision"] and "ped" in a.ids:
                i = a.index("ped")
                hit_ped = float(np.linalg.norm(a.xy[i] - core.world.ego.xy)) < 4.0
            break
    assert info["collision"] and hit_ped


@pytest.mark.parametrize(("name", "occluders"), [("dos1", "parked"), ("dos2", "occ")])
def test_pedestrian_hidden_by_geometry_then_visible(core_factory, name, occluders):
    """Zero pedestrian pixels while occluded (but visible with the occluders removed), and
    non-zero pixels after it emerges."""
    core = core_factory(name, case=1, instance=True)
    core.reset(0)
    core._v0 = core.world.ego.speed
    occluded_at, visible_after = None, None
    for k in range(400):
        obs, _, term, trunc, _ = core.step(_keep_speed(core))
        a = core.world.actors
        if "ped" in a.ids:
            inst = a.inst[a.index("ped")]
            seen = int((obs["instance"] == inst).sum())
            keep = [i for i, n in enumerate(a.ids) if not n.startswith(occluders)]
            bare = Actors(
                ids=[a.ids[i] for i in keep],
                **{
                    f: getattr(a, f)[keep]
                    for f in ("cls", "inst", "xy", "yaw", "length", "width", "height", "speed")
                },
            )
            _, inst_bare = core.raster.render(core.world.ego, bare, instance=True)
            unblocked = int((inst_bare == inst).sum())
            if seen == 0 and unblocked > 0 and occluded_at is None:
                occluded_at = k
            if occluded_at is not None and seen > 0:
                visible_after = k
                break
        if term or trunc:
            break
    assert occluded_at is not None, "pedestrian never hidden by the occluders"
    assert visible_after is not None, "pedestrian never emerged"


@pytest.mark.parametrize("name", sorted(SCENARIOS))
def test_same_seed_same_trajectory(core_factory, name):
    kw = {"case": 2} if name.startswith("dos") else {}
    core = core_factory(name, **kw)

    def run(seed):
        obs, _ = core.reset(seed)
        frames, xs = [obs["pixels"].copy()], []
        for k in range(60):
            obs, r, term, trunc, _ = core.step(np.sin(k / 7.0))
            frames.append(obs["pixels"].copy())
            xs.append((*core.world.ego.xy, r))
            if term or trunc:
                break
        return np.stack(frames), np.array(xs)

    # the first episode starts SUMO, later ones clear (or reload) it: an episode must not
    # depend on the episodes before it — including one cut short with vehicles still
    # waiting for insertion
    f1, x1 = run(3)
    f3, _ = run(4)
    core.reset(5)
    core.step(0.0)
    f2, x2 = run(3)
    np.testing.assert_array_equal(f1, f2)
    np.testing.assert_array_equal(x1, x2)
    if not name.startswith("dos"):  # a fixed DOS case is the same episode for every seed
        assert f3.shape != f1.shape or not np.array_equal(f1, f3)


def test_fixed_action_mode_ignores_actions():
    core = DrivingCore(make_scenario("car_following"), fixed_action=0.6)
    try:
        core.reset(0)
        v = core.world.ego.speed
        core.step(-1.0)
        assert core.world.ego.speed == pytest.approx(v + 0.6 * 3.0 * 0.1, abs=1e-6)
    finally:
        core.close()


def test_unknown_scenario_lists_valid_ones():
    with pytest.raises(ValueError, match=r"valid scenarios: .*left_turn"):
        make_scenario("roundabout")


def test_case_validation():
    with pytest.raises(ValueError, match="case must be in"):
        make_scenario("dos1", case=25)
    with pytest.raises(ValueError, match="has no cases"):
        make_scenario("left_turn", case=1)
    s = make_scenario("dos3", case="eval")
    assert s.split_cases()[0] == 5 and len(s.cases) == 25


def test_second_simulation_in_one_process_is_refused():
    a = DrivingCore(make_scenario("left_turn"))
    b = DrivingCore(make_scenario("car_following"))
    try:
        a.reset(0)
        with pytest.raises(RuntimeError, match="one simulation per process"):
            b.reset(0)
    finally:
        a.close()
        b.close()
    assert SumoSession._active is None


def test_gap_reward_matches_paper_eq2():
    assert gap_reward(1.5) == 1.5
    assert gap_reward(0.5) == -2.0
    assert gap_reward(0.05) == -10.0
    assert gap_reward(3.0) == -3.0
    assert gap_reward(20.0) == -10.0


def test_unknown_config_key_raises():
    with pytest.raises(ValueError, match=r"unknown config key 'reward\.speed'"):
        make_scenario("left_turn", config={"reward": {"speed": 1.0}})
