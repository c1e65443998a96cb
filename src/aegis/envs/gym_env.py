"""Gymnasium interface of the driving scenarios (``gymnasium.make("aegis/LeftTurn-v0")``)."""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from aegis.envs import classes as C
from aegis.envs.camera import ATTENTION_SIZE, POLICY_SIZE
from aegis.envs.core import DrivingCore
from aegis.envs.frames import compose_frame
from aegis.envs.scenarios import make_scenario


class DrivingEnv(gym.Env):
    """One scenario in this process's libsumo (one env per process).

    Observation: ``{"pixels": uint8 class ids (n_cameras, 45, 80)}`` (+ ``attention_pixels``
    at 72×128 with ``attention=True``, + ``instance`` ids with ``instance=True``). Action: a
    longitudinal command in [-1, 1] (−1 full brake, +1 full throttle). ``info`` carries
    ``ttc`` [s], ``collision``, ``goal``, ``reward_terms``, ``ego_speed`` [m/s], ``distance``
    [m] and ``travelled`` [m].

    Args:
        scenario: scenario name (see ``aegis.envs.scenarios.SCENARIOS``).
        town: ``"train"``, ``"test"`` or an int seed of a drawn town.
        case: DOS case index or ``"train"`` / ``"eval"`` split.
        config: scenario config overrides.
        fixed_action: replace every action by this value (paper: throttle 0.6).
        attention: also render 72×128 frames for the human-attention network.
        instance: also return instance-id images.
        action_repeat: SUMO steps per action (see :class:`~aegis.envs.core.DrivingCore`).
        render_mode: ``"rgb_array"`` or None.
    """

    metadata = {"render_modes": ["rgb_array"], "render_fps": 10}

    def __init__(
        self,
        scenario: str,
        *,
        town: str | int = "train",
        case: int | str | None = None,
        config: dict[str, Any] | None = None,
        fixed_action: float | None = None,
        attention: bool = False,
        instance: bool = False,
        action_repeat: int = 1,
        render_mode: str | None = None,
    ) -> None:
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(
                f"render_mode must be one of {self.metadata['render_modes']}, got {render_mode!r}"
            )
        self.render_mode = render_mode
        self.scenario = make_scenario(scenario, town=town, case=case, config=config)
        self.core = DrivingCore(
            self.scenario,
            attention_size=ATTENTION_SIZE if attention else None,
            instance=instance,
            fixed_action=fixed_action,
            action_repeat=action_repeat,
        )
        self.metadata = {**self.metadata, "render_fps": 10 / action_repeat}
        n = len(self.core.cameras)
        obs = {"pixels": spaces.Box(0, C.NUM_CLASSES - 1, (n, *POLICY_SIZE), np.uint8)}
        if attention:
            obs["attention_pixels"] = spaces.Box(
                0, C.NUM_CLASSES - 1, (n, *ATTENTION_SIZE), np.uint8
            )
        if instance:
            obs["instance"] = spaces.Box(0, np.iinfo(np.int32).max, (n, *POLICY_SIZE), np.int32)
        self.observation_space = spaces.Dict(obs)
        self.action_space = spaces.Box(-1.0, 1.0, (1,), np.float32)

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        super().reset(seed=seed)
        obs, info = self.core.reset(int(self.np_random.integers(0, 2**31 - 1)))
        return obs, info

    def step(self, action):
        a = np.asarray(action, dtype=np.float64).reshape(-1)
        if a.size != 1:
            raise ValueError(f"action must be a single value in [-1, 1], got {action!r}")
        return self.core.step(float(a[0]))

    def render(self) -> np.ndarray | None:
        if self.render_mode != "rgb_array" or self.core.world is None:
            return None
        return compose_frame(self.core)

    def close(self) -> None:
        self.core.close()
