"""The six scenarios, one per file, and their registry."""

from __future__ import annotations

from typing import Any

from aegis.envs.scenarios.base import Scenario
from aegis.envs.scenarios.car_following import CarFollowing
from aegis.envs.scenarios.dos1 import DOS1
from aegis.envs.scenarios.dos2 import DOS2
from aegis.envs.scenarios.dos3 import DOS3
from aegis.envs.scenarios.dos4 import DOS4
from aegis.envs.scenarios.left_turn import LeftTurn

SCENARIOS: dict[str, type[Scenario]] = {
    cls.name: cls for cls in (CarFollowing, LeftTurn, DOS1, DOS2, DOS3, DOS4)
}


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
