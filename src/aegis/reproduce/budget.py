"""What a grid spends and where it lives: budgets, the context of a grid, and the run and
evaluation sets the targets share (the same AEGIS / BC / Vanilla TD3 runs feed most of them)."""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path
from typing import Any

from aegis.reproduce import stats
from aegis.reproduce.grid import EvalSpec, RunSpec

TD3_SCENARIOS = ("car_following", "left_turn")
DOS = ("dos1", "dos2", "dos3", "dos4")
FREE_METHODS = ("aegis", "bc", "vanilla")
DOS_METHODS = ("aegis", "cam", "random", "vanilla")
FIXED_ACTION = 0.6  # the paper's fixed-action setting (throttle 0.6)


@dataclasses.dataclass(frozen=True)
class Budget:
    """How much each run and evaluation gets."""

    name: str
    td3_frames: dict[str, int]  # per scenario
    ppo_frames: int
    episodes: int
    seeds: int
    corruption: tuple[float, ...]
    td3_overrides: tuple[str, ...] = ()
    ppo_overrides: tuple[str, ...] = ()


BUDGETS = {
    # minutes on 2 cores: every code path, numbers that mean nothing
    "smoke": Budget(
        "smoke",
        td3_frames={"car_following": 200, "left_turn": 200},
        ppo_frames=128,
        episodes=2,
        seeds=1,
        corruption=(0.0, 0.2),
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
            "collector.init_random_frames=64",  # the YAMLs' warm-up batch, shrunk with it
            "bc.updates=3",
            "loss.demo_replay=128",
            "optim.epochs=1",
            "optim.minibatch=32",
            "eval.every_frames=64",
            "eval.episodes=1",
            "logger.backend=none",
        ),
    ),
    # TD3: the README main job's 8,000 decisions for the left turn; car following its YAML's
    # 16,000 (8,000 of scripted warm-up and the clone, then 8,000 of TD3); PPO at its YAML's
    # 8,192 decisions (a cloned warm-up batch, then three PPO batches: ~32 min a run here,
    # two at a time)
    "full": Budget(
        "full",
        td3_frames={"car_following": 16_000, "left_turn": 8_000},
        ppo_frames=8_192,
        episodes=10,
        seeds=5,
        corruption=(0.0, 0.1, 0.2, 0.3),
    ),
}


@dataclasses.dataclass
class Context:
    root: Path
    budget: Budget
    seeds: list[int]

    @property
    def out(self) -> Path:
        return self.root / "results"

    def td3(self, scenario: str, method: str, seed: int, *extra: str) -> RunSpec:
        b = self.budget
        frames = b.td3_frames[scenario]
        return RunSpec("td3", scenario, method, seed, frames, (*b.td3_overrides, *extra))

    def ppo(self, scenario: str, method: str, seed: int) -> RunSpec:
        b = self.budget
        return RunSpec("ppo", scenario, method, seed, b.ppo_frames, b.ppo_overrides)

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


def frame_evals(ctx: Context, scenario: str, frames: int) -> list[EvalSpec]:
    if frames == 3:  # the default runs
        return free_evals(ctx, scenario, "aegis")
    return [
        ctx.evaluation(ctx.td3(scenario, "aegis", s, f"env.frames={frames}")) for s in ctx.seeds
    ]
