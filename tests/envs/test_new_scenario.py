"""A new scenario is one file: this one. Its class declares what the library needs (name,
gymnasium id, town family, camera rig, its config); nothing else in aegis is edited, and the
gymnasium env, the TorchRL env, the config and the TD3 trainer all take it."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
import pytest

from aegis.config import load_config
from aegis.envs import SCENARIOS, register_envs
from aegis.envs.registration import env_ids
from aegis.envs.scenarios.left_turn import LeftTurn


class LeftTurnRushHour(LeftTurn):
    """The unprotected left turn at rush hour: longer platoons, shorter gaps."""

    name = "left_turn_rush"
    env_id = "aegis/LeftTurnRush-v0"

    @classmethod
    def default_config(cls) -> dict[str, Any]:
        cfg = super().default_config()
        cfg["oncoming"] = {**cfg["oncoming"], "platoon": [3, 5], "gap": [5.0, 8.0]}
        return cfg


ROOT = Path(__file__).resolve().parents[2]


def test_the_new_scenario_is_registered_everywhere():
    assert SCENARIOS["left_turn_rush"] is LeftTurnRushHour
    assert env_ids()["aegis/LeftTurnRush-v0"] == "left_turn_rush"
    cfg = load_config("td3", scenario="left_turn_rush")  # no YAML of its own: the defaults
    assert cfg["env"]["scenario"] == "left_turn_rush"
    register_envs()
    env = gym.make("aegis/LeftTurnRush-v0")
    try:
        obs, _ = env.reset(seed=0)
        assert env.observation_space.contains(obs)
        _, reward, *_ = env.step(np.zeros(1, np.float32))
        assert np.isfinite(reward)
    finally:
        env.close()


def test_a_second_class_cannot_take_its_name():
    with pytest.raises(ValueError, match="'left_turn_rush' is taken"):
        type("Impostor", (LeftTurn,), {"name": "left_turn_rush", "env_id": "aegis/X-v0"})


def test_td3_trains_two_decisions_on_it(tmp_path):
    code = (
        "import sys, tests.envs.test_new_scenario; from aegis.trainers.td3 import main; "
        "sys.exit(main(sys.argv[1:]))"
    )
    args = [
        "--scenario=left_turn_rush",
        f"--run-dir={tmp_path / 'run'}",
        "--total_frames=2",
        "--collector.frames_per_batch=1",
        "--collector.init_random_frames=1",
        "--replay_buffer.batch_size=1",
        "--network.hidden=16",
        "--logger.backend=none",
        "--eval.every_frames=2",
        "--eval.episodes=1",
        "--eval.test_town=false",
        "--threads=1",
    ]
    env = {**os.environ, "WANDB_MODE": "disabled", "PYTHONPATH": str(ROOT)}
    r = subprocess.run(
        [sys.executable, "-c", code, *args], capture_output=True, text=True, env=env, timeout=300
    )
    assert r.returncode == 0, r.stderr[-3000:]
    assert (tmp_path / "run" / "checkpoint.pt").exists()
    assert "left_turn_rush" in (tmp_path / "run" / "config.yaml").read_text()
