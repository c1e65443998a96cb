from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import aegis.envs  # noqa: F401  (registers the ids)
from aegis.envs import ENV_IDS


@pytest.mark.parametrize("env_id", sorted(ENV_IDS))
def test_check_env(env_id):
    kw = {"case": 7} if "DOS" in env_id else {}
    env = gym.make(env_id, town="test", **kw)
    try:
        check_env(env.unwrapped, skip_render_check=True)
        obs, info = env.reset(seed=1)
        assert obs["pixels"].dtype == np.uint8
        assert {"ttc", "collision", "goal", "reward_terms"} <= set(info)
        _, _, _, _, info = env.step(np.array([0.2], np.float32))
        assert set(info["reward_terms"]) == {
            "goal",
            "collision",
            "idle",
            "gap",
            "speed",
            "timeout",
            "ttc",
        }
    finally:
        env.close()


def test_gym_seed_determinism_and_render():
    env = gym.make("aegis/LeftTurn-v0", render_mode="rgb_array", attention=True)
    try:
        o1, _ = env.reset(seed=5)
        traj1 = [env.step(np.array([0.5], np.float32))[0]["pixels"] for _ in range(20)]
        _o2, _ = env.reset(seed=5)
        traj2 = [env.step(np.array([0.5], np.float32))[0]["pixels"] for _ in range(20)]
        np.testing.assert_array_equal(np.stack(traj1), np.stack(traj2))
        assert o1["attention_pixels"].shape == (1, 72, 128)
        frame = env.render()
        assert frame.ndim == 3 and frame.shape[2] == 3 and frame.dtype == np.uint8
    finally:
        env.close()


def test_action_repeat_holds_the_action_and_sums_the_reward():
    """k SUMO steps per action: same trajectory as k single steps, reward and terms summed,
    stopping at the episode's end (one libsumo per process: the two envs run in turn)."""
    a = np.array([0.5], np.float32)
    one = gym.make("aegis/CarFollowing-v0", action_repeat=1)
    try:
        one.reset(seed=2)
        ref = []
        for _ in range(3):
            rs, idle = 0.0, 0.0
            for _ in range(4):
                o1, r1, _, _, i1 = one.step(a)
                rs += r1
                idle += i1["reward_terms"]["gap"]
            ref.append((o1["pixels"], rs, idle))
    finally:
        one.close()
    four = gym.make("aegis/CarFollowing-v0", action_repeat=4)
    try:
        four.reset(seed=2)
        for px, rs, gap in ref:
            o4, r4, _, _, i4 = four.step(a)
            assert np.array_equal(px, o4["pixels"])
            assert abs(r4 - rs) < 1e-6 and abs(i4["reward_terms"]["gap"] - gap) < 1e-9
        four.reset(seed=0)
        steps, done = 0, False
        while not done:
            _, _, term, trunc, info = four.step(np.array([1.0], np.float32))
            done, steps = term or trunc, steps + 1
        assert info["collision"]  # full throttle still crashes, within fewer decisions
        assert steps < four.unwrapped.core.steps <= 4 * steps
    finally:
        four.close()
