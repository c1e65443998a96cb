from __future__ import annotations

import torch
from torchrl.envs.utils import check_env_specs

from aegis.envs.torchrl_env import AegisEnv


def _policy(td):
    td["action"] = torch.full((1,), 0.4)
    return td


def test_specs_keys_and_determinism():
    env = AegisEnv("dos1", case=3)
    try:
        check_env_specs(env)
        env.set_seed(0)
        r1 = env.rollout(40, _policy)
        env.set_seed(0)
        r2 = env.rollout(40, _policy)
        assert torch.equal(r1["next", "pixels"], r2["next", "pixels"])
        assert r1["pixels"].shape[-3:] == (3, 45, 80)
        for key in ("ttc", "ego_speed", "distance", "collision", "goal"):
            assert ("next", key) in r1.keys(True)
        assert ("next", "reward_terms", "idle") in r1.keys(True)
        assert (r1["next", "ttc"] >= 0).all() and (r1["next", "ttc"] <= 5).all()
    finally:
        env.close()


def test_expert_action_key_drives_the_left_turn():
    """``expert=True`` adds the scripted driver's action; following it reaches the goal."""
    env = AegisEnv("left_turn", expert=True)
    try:
        check_env_specs(env)
        env.set_seed(3)

        def follow(td):
            td["action"] = td["expert_action"].clone()
            return td

        r = env.rollout(300, follow)
        a = r["expert_action"]
        assert ((a >= -1) & (a <= 1)).all() and a.unique().numel() > 2
        assert bool(r["next", "goal"][-1]) and not bool(r["next", "collision"].any())
    finally:
        env.close()


def test_pixel_teacher_labels_from_the_frames_and_speed_the_policy_sees():
    """``teacher="pixels"``: ``expert_action`` is the pixel driver's label of this step's
    frames at the true ego speed; following it clears a DOS1 train case (it reads 1.0 on
    them, 10 episodes)."""
    import pytest

    from aegis.envs.pixel_driver import PixelDriver

    env = AegisEnv("dos1", case=2, expert=True, teacher="pixels", action_repeat=4)
    try:
        check_env_specs(env)
        env.set_seed(0)
        ref = PixelDriver("dos1", env.core.cameras)

        def follow(td):
            want = ref.teach(td["pixels"].numpy(), float(td["ego_speed"]))
            assert float(td["expert_action"]) == pytest.approx(want, abs=1e-6)
            td["action"] = td["expert_action"].clone()
            return td

        r = env.rollout(200, follow)
        assert bool(r["next", "goal"][-1]) and not bool(r["next", "collision"].any())
    finally:
        env.close()
    with pytest.raises(ValueError, match="teacher must be one of"):
        AegisEnv("dos1", expert=True, teacher="oracle")
    with pytest.raises(ValueError, match="DOS scenarios only"):
        AegisEnv("left_turn", expert=True, teacher="pixels")
    with pytest.raises(ValueError, match="DOS scenarios only"):
        AegisEnv("left_turn", expert=True, teacher="seen")


def test_seen_teacher_labels_with_the_camera_only_driver_and_leaves_the_frames_alone():
    """``teacher="seen"``: following its labels reaches the goal; replaying those actions
    in an env with the privileged teacher gives the same frames (the instance images the
    teacher reads change nothing the policy sees) and labels that differ somewhere."""
    env = AegisEnv("dos2", case=1, expert=True, teacher="seen", action_repeat=4)
    try:
        check_env_specs(env)
        env.set_seed(0)
        r = env.rollout(200, lambda td: td.set("action", td["expert_action"].clone()))
    finally:
        env.close()
    assert bool(r["next", "goal"][-1]) and not bool(r["next", "collision"].any())
    actions = iter(r["action"])
    env = AegisEnv("dos2", case=1, expert=True, action_repeat=4)  # libsumo: one at a time
    try:
        env.set_seed(0)
        p = env.rollout(len(r), lambda td: td.set("action", next(actions).clone()))
    finally:
        env.close()
    assert torch.equal(p["pixels"], r["pixels"])
    assert ((p["expert_action"] - r["expert_action"]).abs() > 0.05).any()


def test_privileged_state_lists_the_ego_and_the_nearest_actors():
    """``state=True``: the critic-only state — ego speed, progress, time left, then the
    nearest actors in the ego's frame; the oncoming cars of the left turn come towards the
    ego (negative forward velocity) and the episode's progress grows from 0."""
    from aegis.envs.core import STATE_ACTORS, STATE_SIZE

    env = AegisEnv("left_turn", state=True, action_repeat=4)
    try:
        check_env_specs(env)
        env.set_seed(1)
        r = env.rollout(12, _policy)
        s = r["next", "state"]
        assert s.shape == (12, STATE_SIZE) and torch.isfinite(s).all()
        assert r["state"][0, 1] == 0.0 and (s[1:, 1] > s[:-1, 1]).all()  # progress
        assert (s[:, 2] < 1.0).all() and (s[1:, 2] < s[:-1, 2]).all()  # time left
        torch.testing.assert_close(s[:, 0], r["next", "ego_speed"][:, 0] / 10.0)
        actors = s[:, 5:].reshape(12, STATE_ACTORS, 6)
        present = actors[..., 0] == 1.0
        assert present.any()
        dist = actors[..., 1:3].norm(dim=-1)
        # nearest first, absent slots after the present ones and zero
        assert (dist[:, 1:][present[:, 1:]] >= dist[:, :-1][present[:, 1:]] - 1e-6).all()
        assert (actors[~present] == 0).all()
        assert (actors[..., 3][present] < 0).any()  # oncoming traffic
    finally:
        env.close()
    env = AegisEnv("left_turn")
    try:
        assert "state" not in env.observation_spec.keys()
    finally:
        env.close()


def _towns_driven(env, resets: int) -> list:
    out = []
    for _ in range(resets):
        env.reset()
        out.append(env.town)
    return out


def test_many_towns_one_per_reset_seeded_and_switching_keeps_the_specs():
    env = AegisEnv("left_turn", town=[0, 1, 2], attention=True)
    try:
        env.set_render_attention(False)
        env.set_seed(3)
        first = _towns_driven(env, 8)
        env.set_seed(3)
        again = _towns_driven(env, 8)
        assert first == again and set(first) == {0, 1, 2}
        assert env.town_switches > 0
        assert env.core.render_attention is False, "a town switch keeps the attention setting"
        check_env_specs(env)
        r = env.rollout(5, _policy)
        assert r["next", "pixels"].shape[-3:] == (1, 45, 80)
        env.set_town(7)
        assert _towns_driven(env, 2) == [7, 7] and env.scenario.files.spec.name == "left_turn-s7"
    finally:
        env.close()
