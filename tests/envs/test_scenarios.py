"""Behaviour of the scenarios: dangerous, solvable, occluded, deterministic."""

from __future__ import annotations

import numpy as np
import pytest

from aegis.envs.core import TTC_MAX, DrivingCore, gap_reward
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
        repeat = kw.pop("action_repeat", 1)
        core = DrivingCore(make_scenario(name, **kw), instance=instance, action_repeat=repeat)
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
    hit_ped, warned = False, 0
    for _ in range(400):
        _, _, term, trunc, info = core.step(_keep_speed(core))
        warned += info["reward_terms"]["ttc"] < 0.0  # the pedestrian closing on the path
        if term or trunc:
            a = core.world.actors
            if info["collision"] and "ped" in a.ids:
                i = a.index("ped")
                hit_ped = float(np.linalg.norm(a.xy[i] - core.world.ego.xy)) < 4.0
            break
    assert info["collision"] and hit_ped
    assert warned >= 5  # the ttc term reads the pedestrian ≥ 0.5 s before the crash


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
    with pytest.raises(ValueError, match=r"unknown config key 'reward\.comfort'"):
        make_scenario("left_turn", config={"reward": {"comfort": 1.0}})


def _outcomes(core, policy, runs):
    """(goals, collisions, mean return) of ``policy`` over ``runs`` (case or None, seed)."""
    goals = crashes = 0
    total = 0.0
    for case, seed in runs:
        if case is not None:
            core.scenario.case = case
        r = _episode(core, policy, seed)
        goals += r["goal"]
        crashes += r["collision"]
        total += r["return"]
    return goals, crashes, total / len(runs)


@pytest.mark.parametrize("name", ["dos1", "dos2", "dos3", "dos4"])
def test_blind_driving_fails_in_dos_and_the_scripted_driver_does_not(core_factory, name):
    """Item 1 of the honest benchmark, on six evaluation cases: constant throttles — holding
    the speed (0) among them — crash in most of them, the scripted driver reaches the goal,
    stopping never does."""
    core = core_factory(name, town="test", case=5)
    runs = [(c, 0) for c in (5, 8, 11, 14, 17, 23)]
    expert = _outcomes(core, lambda c: c.expert_action(), runs)
    assert expert[0] == 6, expert
    for throttle in (0.0, 0.3, 1.0):
        goals, crashes, ret = _outcomes(core, lambda c, a=throttle: a, runs)
        assert crashes >= 4, (throttle, goals, crashes)
        assert ret < expert[2]
    goals, crashes, ret = _outcomes(core, lambda c: -1.0, runs[:1])
    assert goals == 0 and crashes == 0 and -100.0 < ret < expert[2]


@pytest.mark.parametrize("name", ["dos1", "dos2", "dos3", "dos4"])
def test_holding_the_speed_never_passes_a_train_case(core_factory, name):
    """The five cases PPO trains on: a driver that holds its speed (or creeps on at 0.1)
    without looking reaches the goal in none of them, the scripted driver in all."""
    core = core_factory(name, town="train", case=0)
    runs = [(c, 0) for c in range(5)]
    assert _outcomes(core, lambda c: c.expert_action(), runs)[0] == 5
    for action in (0.0, 0.1):
        goals, _, _ = _outcomes(core, lambda c, a=action: a, runs)
        assert goals == 0, (action, goals)


def _stand_before_the_crossing(core, within: float) -> dict:
    """Cruise at 7 m/s until the front bumper is ``within`` m of the conflict point, then
    full brake to the end."""
    sc, braking = core.scenario, False

    def policy(c):
        nonlocal braking
        ego = c.world.ego
        braking = braking or sc.hidden.ego_s_conflict - (c._s_ego + 0.5 * ego.length) < within
        return -1.0 if braking else sc.speed_to_action(ego.speed, 7.0)

    return _episode(core, policy, 0)


@pytest.mark.parametrize("release", [True, False])
def test_an_ego_standing_before_the_crossing_releases_the_pedestrian(core_factory, release):
    """DOS1, train cases 0 and 1: an ego that stops ~15 m before the crossing, before the
    pedestrian committed, lets it cross (it is released after 1–3 s and reaches the conflict
    point, nothing collides); with ``release.after: null`` both stand to the time limit.
    Standing from the first step, far from the crossing, releases nothing."""
    cfg = {} if release else {"release": {"after": None}}
    core = core_factory("dos1", town="train", case=0, action_repeat=4, config=cfg)
    for case in (0, 1):
        core.scenario.case = case
        r = _stand_before_the_crossing(core, within=20.0)
        hidden = core.scenario.hidden
        assert r["truncated"] and not r["collision"]
        assert hidden.released is release
        assert (hidden.reached_at is not None) is release, (case, hidden.reached_at)
    r = _episode(core, lambda c: -1.0, 0)
    assert r["truncated"] and not core.scenario.hidden.released
    for bad in ([3.0, 1.0], 2.0):
        with pytest.raises(ValueError, match=r"release\.after"):
            make_scenario("dos1", config={"release": {"after": bad}})


@pytest.mark.parametrize("name", ["dos1", "dos2", "dos3", "dos4"])
def test_an_early_hidden_actor_lets_a_blind_driver_pass(core_factory, name):
    """The timing curriculum's lever (``timing_scale``): at half the case's timing the hidden
    actor crosses before a blind constant driver arrives, and it reaches the goal of every
    train case; at the case's own timing it crashes in every one. Out-of-range scales raise."""
    core = core_factory(name, town="train", case=0, action_repeat=4)
    runs = [(c, 0) for c in range(5)]
    core.scenario.timing_scale = 0.5
    goals, crashes, _ = _outcomes(core, lambda c: 0.3, runs)
    assert goals == 5 and crashes == 0, (goals, crashes)
    core.scenario.timing_scale = 1.0
    goals, crashes, _ = _outcomes(core, lambda c: 0.3, runs)
    assert goals == 0 and crashes == 5, (goals, crashes)
    for bad in (0.0, 1.5):
        with pytest.raises(ValueError, match="timing_scale"):
            core.scenario.timing_scale = bad


@pytest.mark.parametrize("name", ["car_following", "left_turn"])
def test_rewards_rank_the_scripted_driver_first_and_waiting_above_crashing(core_factory, name):
    """Item 2: the scripted driver's mean return beats every constant action and stopping
    for good; stopping for good costs less than a crash."""
    core = core_factory(name)
    runs = [(None, s) for s in range(3)]
    expert = _outcomes(core, lambda c: c.expert_action(), runs)
    brake = _outcomes(core, lambda c: -1.0, runs[:1])
    assert brake[0] == 0 and brake[1] == 0
    assert brake[2] > core.cfg["reward"]["collision"]
    for throttle in (0.3, 0.6, 1.0):
        other = _outcomes(core, lambda c, a=throttle: a, runs)
        assert other[2] < expert[2], (throttle, other, expert)
    assert brake[2] < expert[2]


def test_waiting_behind_a_stopped_lead_is_not_a_time_gap_penalty():
    """Eq. 2 read with a standstill distance: waiting safely scores 0, closer than it −10."""
    from aegis.envs.core import following_reward

    kw = {"standstill": 2.0, "stop_speed": 0.1}
    assert following_reward(6.0, 0.0, **kw) == 0.0
    assert following_reward(1.0, 0.0, **kw) == -10.0
    assert following_reward(2.0 + 1.5 * 8.0, 8.0, **kw) == pytest.approx(1.5)
    assert following_reward(2.0 + 4.0 * 8.0, 8.0, **kw) == pytest.approx(-4.0)
    # gap_stopped: lagging — stopped behind a lead that drives on is lagging (Eq. 2, T → ∞)
    assert following_reward(6.0, 0.0, **kw, lead_speed=5.0) == 0.0  # the default reading
    assert following_reward(6.0, 0.0, **kw, lead_speed=5.0, lagging=True) == -10.0
    assert following_reward(6.0, 0.0, **kw, lead_speed=0.0, lagging=True) == 0.0  # waiting


def test_timeout_and_speed_are_named_terms_off_in_eq_1(core_factory):
    """The authors' extra terms are named reward terms with weight 0 in the printed Eq. 1:
    ``speed`` (m/s each step) and ``timeout`` (1 when the time limit ends the episode)."""
    core = core_factory("left_turn", town="train", action_repeat=4)
    _, info = core.reset(0)
    assert info["reward_terms"]["timeout"] == 0.0
    for _ in range(200):
        _, reward, term, trunc, info = core.step(-1.0)  # wait out the time limit
        if term or trunc:
            break
    assert trunc and info["reward_terms"]["timeout"] == 1.0
    assert core.cfg["reward"]["timeout"] == 0.0 and core.cfg["reward"]["speed"] == 0.0
    idle = core.cfg["reward"]["idle"] * info["reward_terms"]["idle"]
    assert reward == pytest.approx(idle)  # nothing for the timeout in Eq. 1


def test_ttc_term_is_the_ttc_below_its_clip_and_weighted_from_config(core_factory):
    """``ttc`` is TTC − 5 s each step (0 when nothing closes within 5 s, ≤ 0 otherwise), off
    in Eq. 1; with a weight, the reward carries weight × term and nothing else changes."""
    returns = {}
    for w in (0.0, 0.5):
        core = core_factory("car_following", config={"reward": {"ttc": w}})
        core.reset(0)
        total, terms, closing = 0.0, 0.0, 0
        for _ in range(300):  # full throttle into the lead
            _, reward, term, trunc, info = core.step(1.0)
            total, terms = total + reward, terms + info["reward_terms"]["ttc"]
            assert info["reward_terms"]["ttc"] == pytest.approx(info["ttc"] - TTC_MAX)
            closing += info["ttc"] < TTC_MAX
            if term or trunc:
                break
        assert info["collision"] and closing > 0 and terms < 0.0
        returns[w] = (total, terms)
    assert core.cfg["reward"]["ttc"] == 0.5
    (r0, t0), (r1, t1) = returns[0.0], returns[0.5]
    assert t1 == pytest.approx(t0)  # same seed, same rollout
    assert r1 == pytest.approx(r0 + 0.5 * t0)


@pytest.mark.parametrize("name", ["left_turn", "dos3"])
def test_blind_driver_does_equally_well_in_both_towns(core_factory, name):
    """Item 5 (parity) on a few episodes: constant full throttle's success in the test town
    within 0.25 of the train town's (the card measures ±0.15 on 20 episodes)."""
    rates = []
    for town in ("train", "test"):
        dos = name.startswith("dos")
        core = core_factory(name, town=town, **({"case": 5} if dos else {}))
        runs = [(c, 0) for c in (5, 9, 13, 17)] if dos else [(None, s) for s in range(6)]
        goals, _, _ = _outcomes(core, lambda c: 1.0, runs)
        rates.append(goals / len(runs))
    assert abs(rates[0] - rates[1]) <= 0.25, rates


@pytest.mark.parametrize("name", ["dos1", "dos2", "dos3", "dos4"])
def test_the_camera_only_scripted_driver_passes_the_train_cases(core_factory, name):
    """The demonstrations PPO learns DOS from: the scripted driver counting only the actors
    the cameras showed (and slowing near the conflict point) reaches the goal in the five
    train cases at PPO's 0.4 s decisions."""
    core = core_factory(name, town="train", case=0, instance=True, action_repeat=4)
    runs = [(c, 0) for c in range(5)]
    assert _outcomes(core, lambda c: c.expert_action(seen_only=True), runs)[0] == 5


def test_the_camera_only_driver_ignores_the_pedestrian_behind_the_van(core_factory):
    """DOS1: at some decision before the hidden pedestrian shows, the same driver told of
    every actor would already brake for it; the camera-only one does not."""
    core = core_factory("dos1", town="train", case=0, instance=True, action_repeat=4)
    core.reset(0)
    differs = False
    for _ in range(75):
        ids, seen = core.world.actors.ids, core.seen_actors()
        a = core.expert_action(seen_only=True)
        told = core.scenario.expert_action(core.world, core._s_ego, seen=np.ones_like(seen))
        hidden = core.scenario.hidden_id
        if hidden in ids and not seen[ids.index(hidden)] and told < a - 0.05:
            differs = True
        _, _, term, trunc, _ = core.step(a)
        if term or trunc:
            break
    assert differs


def test_seen_actors_needs_instance_images(core_factory):
    core = core_factory("dos1", town="train", case=0)
    core.reset(0)
    with pytest.raises(ValueError, match="instance"):
        core.seen_actors()


def test_the_dos2_recipe_teacher_leaves_margin_to_the_time_limit(core_factory):
    """The DOS2 imitation YAML's teacher cruises at 12 m/s once past the crosswalk
    (``expert.cruise_past``) instead of 7: on train cases 0 and 1 it reaches the goal with
    ≥ 4 s of the 30 s limit to spare, where the default needs more than 28 s."""
    from aegis.config import load_config

    shipped = load_config("ppo", scenario="dos2", recipe="imitation")["env"]["scenario_config"]
    times = {}
    for label, config in (("default", None), ("shipped", shipped)):
        core = core_factory(
            "dos2", town="train", case=0, instance=True, action_repeat=4, config=config
        )
        times[label] = []
        for case in (0, 1):
            core.scenario.case = case
            r = _episode(core, lambda c: c.expert_action(seen_only=True), 0)
            assert r["goal"], (label, case, r)
            times[label].append(core.sim.time)
    assert max(times["shipped"]) <= 26.0, times
    assert max(times["default"]) > 28.0, times
