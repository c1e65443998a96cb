"""The six scenarios, one per file, and their registry."""

from __future__ import annotations

from typing import Any

# each module's class registers itself on import (Scenario.__init_subclass__): a new
# scenario is a new file, imported here (or by the user's own code before use)
from aegis.envs.scenarios import car_following, dos1, dos2, dos3, dos4, left_turn  # noqa: F401
from aegis.envs.scenarios.base import REGISTRY, Scenario

#: name → scenario class: the six shipped ones and any defined since (a live view)
SCENARIOS: dict[str, type[Scenario]] = REGISTRY


def scenario_class(name: str) -> type[Scenario]:
    """The scenario class registered under ``name``."""
    try:
        return SCENARIOS[name]
    except KeyError:
        raise ValueError(
            f"unknown scenario {name!r}; valid scenarios: {sorted(SCENARIOS)}"
        ) from None


def make_scenario(
    name: str,
    *,
    town: str | int = "train",
    case: int | str | None = None,
    config: dict[str, Any] | None = None,
) -> Scenario:
    """Instantiate a scenario by name; DOS scenarios default to drawing a training case."""
    cls = scenario_class(name)
    if isinstance(town, str) and town not in ("train", "test"):
        raise ValueError(f"town must be 'train', 'test' or an int seed >= 0, got {town!r}")
    if cls.n_cases:
        return cls(town=town, case="train" if case is None else case, config=config)
    return cls(town=town, case=case, config=config)


__all__ = ["SCENARIOS", "Scenario", "make_scenario", "scenario_class"]
