"""Driving environments: towns → libsumo → world snapshot → semantic cameras → env APIs."""

from __future__ import annotations

from aegis.envs.registration import ENV_IDS, register_envs
from aegis.envs.scenarios import SCENARIOS, make_scenario

__all__ = ["ENV_IDS", "SCENARIOS", "make_scenario", "register_envs"]
