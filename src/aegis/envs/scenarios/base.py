"""Scenario template: one subclass per file owns actors, goal and the scripted expert.

Template method in the spirit of HighwayEnv: the core env (``aegis.envs.core``) owns the
step; scenarios fill hooks. Reward terms are named and weighted by config keys of the same
name (paper Eq. 1)::

    r = Σ_k  weight[k] · term[k]
    term = {goal: [goal], collision: [collision], idle: [ego stopped], gap: r_gap,
            speed: v_ego, timeout: [time limit], ttc: TTC − 5 s}

*Idle-term sign convention.* The paper writes ``ω · r_idle`` with ``r_idle = −1`` and
``ω = −1`` (TD3) or ``−0.2`` (PPO), which would *reward* stopping. We read ``r_idle`` as an
indicator (1 while the ego is stopped) and ``ω`` as its signed weight, so stopping costs
``|ω|`` per step — the paper's evident intent.
"""

from __future__ import annotations

import copy
from abc import ABC, abstractmethod
from typing import Any, ClassVar

import numpy as np
import sumolib

from aegis.envs.geometry import Path
from aegis.envs.sumo_session import SumoSession
from aegis.envs.towns import TownFiles, build_town, town_spec
from aegis.envs.world import Actors, WorldSnapshot


def deep_update(base: dict, override: dict, *, path: str = "") -> dict:
    """Recursively update ``base`` with ``override``; unknown keys raise ``ValueError``."""
    out = copy.deepcopy(base)
    for k, v in override.items():
        if k not in out:
            raise ValueError(f"unknown config key {path + k!r}; valid: {sorted(out)}")
        if isinstance(out[k], dict) and isinstance(v, dict):
            out[k] = deep_update(out[k], v, path=f"{path}{k}.")
        else:
            out[k] = v
    return out


def route_path(net: sumolib.net.Net, edges: list[str], lane: int) -> tuple[Path, list[int]]:
    """Centre line of a route starting in lane ``lane`` of ``edges[0]``, through junctions.

    Returns the path and the lane index used on each edge.
    """
    pts: list[tuple[float, float]] = []
    lanes = []
    cur = net.getEdge(edges[0]).getLanes()[lane]
    for i, eid in enumerate(edges):
        if cur.getEdge().getID() != eid:
            raise ValueError(f"route {edges!r} is not connected at edge {eid!r}")
        lanes.append(cur.getIndex())
        pts.extend(cur.getShape())
        if i + 1 == len(edges):
            break
        nxt = net.getEdge(edges[i + 1])
        conns = [c for c in cur.getOutgoing() if c.getTo() == nxt]
        if not conns:
            raise ValueError(f"lane {cur.getID()!r} has no connection to edge {nxt.getID()!r}")
        via = conns[0].getViaLaneID()
        while via:
            vl = net.getLane(via)
            pts.extend(vl.getShape())
            outs = vl.getOutgoing()
            via = outs[0].getViaLaneID() if outs and outs[0].getViaLaneID() else ""
        cur = conns[0].getToLane()
    return Path(np.asarray(pts)), lanes


#: every scenario class by name, in definition order: filled by ``Scenario.__init_subclass__``
REGISTRY: dict[str, type[Scenario]] = {}


class Scenario(ABC):
    """Base class of the six driving scenarios.

    Args:
        town: ``"train"`` or ``"test"`` town of this scenario's family, or an int seed of a
            drawn town (:mod:`aegis.envs.town_draw`); a drawn town's traffic keys are applied
            under ``config``.
        case: case index for case-table scenarios (DOS), else ``None``.
        config: overrides of :meth:`default_config` (unknown keys raise).
    """

    name: ClassVar[str]
    env_id: ClassVar[str]
    family: ClassVar[str]
    rig: ClassVar[str]
    n_cases: ClassVar[int] = 0
    #: the scenario puts pedestrians on the road (SUMO then also checks collisions inside
    #: junctions, where it sees pedestrians hit on crossings)
    pedestrians: ClassVar[bool] = False

    def __init_subclass__(cls, **kwargs: Any) -> None:
        """A class that names itself (``name = ...``) is a scenario: it registers here, so a
        new scenario is one file (its class declares its name, gymnasium id, town family and
        camera rig); a family base without a name (``DOSScenario``) does not."""
        super().__init_subclass__(**kwargs)
        if "name" not in cls.__dict__:
            return
        missing = [a for a in ("env_id", "family", "rig") if not hasattr(cls, a)]
        if missing:
            raise TypeError(f"scenario {cls.name!r} ({cls.__qualname__}) declares no {missing}")
        old = REGISTRY.get(cls.name)
        if old is not None and (old.__module__, old.__qualname__) != (
            cls.__module__,
            cls.__qualname__,
        ):
            raise ValueError(
                f"scenario name {cls.name!r} is taken by {old.__module__}.{old.__qualname__}"
            )
        REGISTRY[cls.name] = cls

    def __init__(
        self,
        *,
        town: str | int = "train",
        case: int | None = None,
        config: dict[str, Any] | None = None,
    ) -> None:
        spec = town_spec(self.family, town)
        traffic = spec.meta.get("traffic", {})
        self.config = deep_update(deep_update(self.default_config(), traffic), config or {})
        self.town = town
        self.files: TownFiles = build_town(spec)
        self.net = sumolib.net.readNet(str(self.files.net), withInternal=True)
        if self.n_cases:
            if case is None:
                raise ValueError(f"{self.name} needs case= in [0, {self.n_cases}), got None")
            if not 0 <= int(case) < self.n_cases:
                raise ValueError(f"{self.name} case must be in [0, {self.n_cases}), got {case!r}")
        elif case is not None:
            raise ValueError(f"{self.name} has no cases, got case={case!r}")
        self.case = None if case is None else int(case)
        try:
            self.path, self.path_lanes = route_path(self.net, self.ego_route(), self.ego_lane())
            self.setup()
        except (ValueError, RuntimeError) as e:
            if isinstance(town, str):
                raise
            raise ValueError(
                f"town seed {town!r} of the {self.family} family gives no drivable {self.name} "
                f"scenario ({e}); use another seed"
            ) from e

    @classmethod
    def default_config(cls) -> dict[str, Any]:
        """Configuration with units in the key comments."""
        return {
            "time_limit": 300,  # [steps]
            "step_length": 0.1,  # [s]
            # the printed Eq. 1's terms; speed (the ego's speed [m/s] each step), timeout
            # (the episode ran out of time) and ttc (TTC − 5 s each step, ≤ 0), which the
            # authors' code also rewarded in some form, are 0 there: named variants,
            # docs/scenarios.md
            "reward": {
                "goal": 100.0,
                "collision": -100.0,
                "idle": -1.0,
                "gap": 0.0,
                "speed": 0.0,
                "timeout": 0.0,
                "ttc": 0.0,
            },
            "ego": {"max_accel": 3.0, "max_brake": 8.0, "max_speed": 15.0},  # [m/s², m/s]
            "stop_speed": 0.1,  # below this the ego counts as stopped [m/s]
            "standstill_gap": 2.0,  # [m] the time gap of the gap term counts beyond it
            # the gap term of a stopped ego behind a moving lead: zero (our default reading)
            # or lagging (Eq. 2 with T_gap → ∞: −10; so too with no lead within 100 m)
            "gap_stopped": "zero",
            "goal_distance": None,  # [m] of ego travel; None → scenario goal point
        }

    # ---------------------------------------------------------------- hooks
    def setup(self) -> None:
        """Precompute geometry once (called at the end of ``__init__``)."""

    @abstractmethod
    def ego_route(self) -> list[str]:
        """Edge ids of the ego's route."""

    @abstractmethod
    def ego_lane(self) -> int:
        """Lane index of the ego on its first edge."""

    @abstractmethod
    def populate(self, sim: SumoSession, rng: np.random.Generator) -> None:
        """Insert the ego (``"ego"``) and the initial actors at reset."""

    def control(self, sim: SumoSession, world: WorldSnapshot, step: int) -> None:
        """Script the actors before each simulation step."""

    def static_actors(self) -> Actors:
        """Scenario-owned boxes that SUMO does not simulate (parked cars)."""
        return Actors()

    @abstractmethod
    def goal_s(self) -> float:
        """Arc length on :attr:`path` of the goal, for the ego's box centre [m]."""

    @abstractmethod
    def expert_action(self, world: WorldSnapshot, s_ego: float) -> float:
        """A scripted driver with privileged state (IDM / gap acceptance), in [-1, 1]."""

    # ---------------------------------------------------------------- helpers
    @staticmethod
    def accel_to_action(a: float, *, max_accel: float = 3.0, max_brake: float = 8.0) -> float:
        """Acceleration [m/s²] → action in [-1, 1] (throttle/brake scaling of the env)."""
        return float(np.clip(a / max_accel if a >= 0 else a / max_brake, -1.0, 1.0))

    def speed_to_action(self, v: float, v_target: float, *, gain: float = 1.5) -> float:
        """Proportional speed tracking to ``v_target`` [m/s]."""
        e = self.config["ego"]
        return self.accel_to_action(
            gain * (v_target - v), max_accel=e["max_accel"], max_brake=e["max_brake"]
        )
