"""Gymnasium ids (versioned: a change of reward or observation meaning is a new id)."""

from __future__ import annotations

import gymnasium

ENV_IDS: dict[str, str] = {
    "aegis/CarFollowing-v0": "car_following",
    "aegis/LeftTurn-v0": "left_turn",
    "aegis/DOS1-v0": "dos1",
    "aegis/DOS2-v0": "dos2",
    "aegis/DOS3-v0": "dos3",
    "aegis/DOS4-v0": "dos4",
}


def register_envs() -> None:
    """Register every aegis id with gymnasium (idempotent)."""
    for env_id, scenario in ENV_IDS.items():
        if env_id not in gymnasium.registry:
            gymnasium.register(
                id=env_id,
                entry_point="aegis.envs.gym_env:DrivingEnv",
                kwargs={"scenario": scenario},
            )


register_envs()
