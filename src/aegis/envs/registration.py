"""Gymnasium ids (versioned: a change of reward or observation meaning is a new id)."""

from __future__ import annotations

import gymnasium

from aegis.envs.scenarios import SCENARIOS


def env_ids() -> dict[str, str]:
    """Gymnasium id → scenario name, as each scenario class declares it (``env_id``)."""
    return {cls.env_id: name for name, cls in SCENARIOS.items()}


#: the ids of the shipped scenarios (a scenario defined later: :func:`env_ids`)
ENV_IDS: dict[str, str] = env_ids()


def register_envs() -> None:
    """Register every scenario's id with gymnasium (idempotent; call it again after defining
    a new scenario class)."""
    for env_id, scenario in env_ids().items():
        if env_id not in gymnasium.registry:
            gymnasium.register(
                id=env_id,
                entry_point="aegis.envs.gym_env:DrivingEnv",
                kwargs={"scenario": scenario},
            )


register_envs()
