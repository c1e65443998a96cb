"""What a grid spends and where it lives: budgets, the context of a grid, and the run and
evaluation sets the targets share (the same AEGIS / BC / Vanilla TD3 runs feed most of them)."""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path
from typing import Any

from aegis.config import load_config
from aegis.reproduce import stats
from aegis.reproduce.grid import EvalSpec, RunSpec

TD3_SCENARIOS = ("car_following", "left_turn")
DOS = ("dos1", "dos2", "dos3", "dos4")
FREE_METHODS = ("aegis", "bc", "vanilla")
DOS_METHODS = ("aegis", "cam", "random", "vanilla")
FIXED_ACTION = 0.6  # the paper's fixed-action setting (throttle 0.6)


@dataclasses.dataclass(frozen=True)
class Budget:
    """How much each run and evaluation gets. ``td3_frames`` / ``ppo_frames``: decisions per
    run (per scenario for TD3); None = the recipe's shipped YAML's ``total_frames``.
    ``imitation_overrides`` are added to a run of the imitation recipe (its warm-up and
    demonstration settings, shrunk for a smoke run)."""

    name: str
    td3_frames: dict[str, int] | None
    ppo_frames: int | None
    episodes: int
    seeds: int
    corruption: tuple[float, ...]
    td3_overrides: tuple[str, ...] = ()
    ppo_overrides: tuple[str, ...] = ()
    imitation_overrides: dict[str, tuple[str, ...]] = dataclasses.field(default_factory=dict)
    #: generalisation: numbers of training towns, and unseen drawn towns per evaluation
    town_counts: tuple[int, ...] = (1, 4, 16, 64)
    unseen_towns: int = 50


BUDGETS = {
    # minutes on 2 cores: every code path, numbers that mean nothing
    "smoke": Budget(
        "smoke",
        td3_frames={"car_following": 200, "left_turn": 200},
        ppo_frames=128,
        episodes=2,
        seeds=1,
        corruption=(0.0, 0.2),
        town_counts=(1, 4),
        unseen_towns=2,
        td3_overrides=(
            "collector.init_random_frames=100",
            "bc.updates=20",
            "bc.critic_updates=20",
            "optim.utd_ratio=0.25",
            "eval.every_frames=100",
            "eval.episodes=1",
            "eval.test_episodes=2",
            "logger.backend=none",
        ),
        ppo_overrides=(
            "collector.frames_per_batch=64",
            "optim.epochs=1",
            "optim.minibatch=32",
            "eval.every_frames=64",
            "eval.episodes=1",
            "logger.backend=none",
        ),
        imitation_overrides={
            "ppo": (
                "collector.init_random_frames=64",  # the YAMLs' warm-up batch, shrunk with it
                "bc.updates=3",
                "loss.demo_replay=128",
            )
        },
    ),
    # every run at its recipe's shipped budget (the YAML's total_frames)
    "full": Budget(
        "full",
        td3_frames=None,
        ppo_frames=None,
        episodes=10,
        seeds=5,
        corruption=(0.0, 0.1, 0.2, 0.3),
    ),
}


def shipped_frames(algo: str, scenario: str, recipe: str) -> int:
    """``total_frames`` of the recipe's shipped YAML for ``algo`` × ``scenario``."""
    return int(load_config(algo, scenario=scenario, recipe=recipe)["total_frames"])


@dataclasses.dataclass
class Context:
    """A grid: where it lives, its budget, seeds and recipe (``reward`` or ``imitation``)."""

    root: Path
    budget: Budget
    seeds: list[int]
    recipe: str = "reward"

    @property
    def out(self) -> Path:
        return self.root / "results"

    def td3(self, scenario: str, method: str, seed: int, *extra: str) -> RunSpec:
        b = self.budget
        frames = (b.td3_frames or {}).get(scenario) or shipped_frames("td3", scenario, self.recipe)
        over = (*b.td3_overrides, *(b.imitation_overrides.get("td3", ()) if self._imit else ()))
        return RunSpec("td3", scenario, method, seed, frames, (*over, *extra), self.recipe)

    def ppo(self, scenario: str, method: str, seed: int) -> RunSpec:
        b = self.budget
        frames = b.ppo_frames or shipped_frames("ppo", scenario, self.recipe)
        over = (*b.ppo_overrides, *(b.imitation_overrides.get("ppo", ()) if self._imit else ()))
        return RunSpec("ppo", scenario, method, seed, frames, over, self.recipe)

    @property
    def _imit(self) -> bool:
        return self.recipe == "imitation"

    def evaluation(self, run: RunSpec, **kw) -> EvalSpec:
        return EvalSpec(run, episodes=self.budget.episodes, **kw)

    def result(self, spec: EvalSpec) -> dict[str, Any]:
        path = spec.path(self.root)
        path = path.with_name(path.name + ".json")
        try:
            return json.loads(path.read_text())
        except (OSError, json.JSONDecodeError) as err:
            raise RuntimeError(f"evaluation {str(path)!r} is missing or corrupt: {err}") from err

    def values(self, specs: list[EvalSpec], key: str) -> list[float]:
        return [float(self.result(s)["mean"][key]) for s in specs]


def free_runs(ctx: Context, scenario: str, method: str) -> list[RunSpec]:
    return [ctx.td3(scenario, method, s) for s in ctx.seeds]


def free_evals(ctx: Context, scenario: str, method: str, **kw) -> list[EvalSpec]:
    return [ctx.evaluation(r, **kw) for r in free_runs(ctx, scenario, method)]


def dos_evals(ctx: Context, scenario: str, method: str, **kw) -> list[EvalSpec]:
    return [ctx.evaluation(ctx.ppo(scenario, method, s), **kw) for s in ctx.seeds]


def all_evals(ctx, scenarios, methods, make, **kw) -> list[EvalSpec]:
    return [e for sc in scenarios for m in methods for e in make(ctx, sc, m, **kw)]


def summarise(ctx: Context, specs: list[EvalSpec], key: str) -> dict[str, float]:
    return stats.summary(ctx.values(specs, key))


def record(row: str, col: str, s: dict[str, float]) -> dict[str, Any]:
    return {"row": row, "column": col, **s}


FRAMES = (1, 3, 5)

#: the generalisation curve's methods; its scenarios are targets of their own
#: (``generalisation``: the left turn; ``generalisation_car_following``); DOS2 is not planned
GEN_METHODS = ("aegis", "vanilla")


def towns_override(n: int) -> str:
    """The run override that trains on drawn towns 0 … n − 1."""
    return "env.towns=[0]" if n == 1 else f"env.towns=0..{n - 1}"


#: per scenario, what the generalisation runs add to the shipped recipe. Left turn: the
#: authors' −100 on a time-out with the printed idle term and γ 0.95,
#: potential-based progress shaping of 0.2 per metre (``loss.progress_shaping``; the printed
#: return is unchanged) and Ornstein–Uhlenbeck exploration on the commanded acceleration
#: with a warm-up of that noise (``exploration.process: ou``, ``collector.warmup: noise``).
#: Without the time-out term no run learned a drawn town in 16,000 decisions (1 and 4
#: towns: 0.0 everywhere); with it and the shaping, whether a run left the start line was a
#: matter of seed (3 of 3 AEGIS, 2 of 3 Vanilla seeds on 16 towns; seed 0 of AEGIS on 64
#: towns waited); with the OU exploration 14 of the 15 runs tried learned their towns, and
#: AEGIS on 64 towns drove 0.76–0.98 of 50 unseen ones on 3 of 3 seeds (docs/training.md,
#: "Drawn towns").
GEN_OVERRIDES: dict[str, tuple[str, ...]] = {
    "left_turn": (
        "env.scenario_config={reward: {timeout: -100.0}}",
        "loss.progress_shaping=0.2",
        "exploration.process=ou",
        "collector.warmup=noise",
        # the shipped YAML's γ 0.99 comes with its idle weight 0, which the scenario_config
        # above replaces: the curve keeps the γ and idle term it was measured with
        "loss.gamma=0.95",
    ),
}


def town_runs(ctx: Context, scenario: str, method: str, n: int) -> list[RunSpec]:
    extra = (*GEN_OVERRIDES.get(scenario, ()), towns_override(n))
    return [ctx.td3(scenario, method, s, *extra) for s in ctx.seeds]


def gen_evals(ctx: Context, scenario: str) -> list[EvalSpec]:
    """The generalisation curve of one scenario: every method × number of towns × seed, each
    kept actor on the unseen drawn towns and in the paper's test town."""
    return [
        e
        for m in GEN_METHODS
        for n in ctx.budget.town_counts
        for town in ("unseen", "test")
        for e in town_evals(ctx, scenario, m, n, town)
    ]


def town_evals(ctx: Context, scenario: str, method: str, n: int, town: str) -> list[EvalSpec]:
    """Each kept actor of :func:`town_runs` on ``unseen`` drawn towns (one episode each) or
    the paper's ``test`` town."""
    episodes = ctx.budget.unseen_towns if town == "unseen" else ctx.budget.episodes
    return [EvalSpec(r, town=town, episodes=episodes) for r in town_runs(ctx, scenario, method, n)]


def frame_evals(ctx: Context, scenario: str, frames: int) -> list[EvalSpec]:
    if frames == 3:  # the default runs
        return free_evals(ctx, scenario, "aegis")
    return [
        ctx.evaluation(ctx.td3(scenario, "aegis", s, f"env.frames={frames}")) for s in ctx.seeds
    ]
