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
        assert set(info["reward_terms"]) == {"goal", "collision", "idle", "gap"}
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
