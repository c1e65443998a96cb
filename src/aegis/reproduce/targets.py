"""The paper's results as targets: which runs and evaluations each needs, and the table or
figure it writes from them.

Runs are shared between targets (the free-action table, the train → test drop, the attention
tables and the training curves all read the same AEGIS / BC / Vanilla runs), so a grid that
asks for several targets trains each run once. Every number of the paper a target compares
with sits in its ``paper`` text, labelled as the paper's.
"""

from __future__ import annotations

import dataclasses
import json
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

from aegis.reproduce import figures, stats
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
            "optim.epochs=1",
            "optim.minibatch=32",
            "eval.every_frames=64",
            "eval.episodes=1",
            "logger.backend=none",
        ),
    ),
    # TD3: the README main job's 8,000 decisions for the left turn; car following its YAML's
    # 16,000 (8,000 of scripted warm-up and the clone, then 8,000 of TD3); PPO at its YAML's
    # 200,000 decisions (~1.5 h a run here)
    "full": Budget(
        "full",
        td3_frames={"car_following": 16_000, "left_turn": 8_000},
        ppo_frames=200_000,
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


@dataclasses.dataclass(frozen=True)
class Target:
    name: str
    description: str
    plan: Callable[[Context], list[EvalSpec]]  # the evaluations (and through them the runs)
    analyse: Callable[[Context], list[Path]]  # writes the table / figure, returns the paths
    paper: str = ""


# ------------------------------------------------------------------ run and eval sets


def free_runs(ctx: Context, scenario: str, method: str) -> list[RunSpec]:
    return [ctx.td3(scenario, method, s) for s in ctx.seeds]


def free_evals(ctx: Context, scenario: str, method: str, **kw) -> list[EvalSpec]:
    return [ctx.evaluation(r, **kw) for r in free_runs(ctx, scenario, method)]


def dos_evals(ctx: Context, scenario: str, method: str, **kw) -> list[EvalSpec]:
    return [ctx.evaluation(ctx.ppo(scenario, method, s), **kw) for s in ctx.seeds]


def _all(ctx, scenarios, methods, make, **kw) -> list[EvalSpec]:
    return [e for sc in scenarios for m in methods for e in make(ctx, sc, m, **kw)]


def _summ(ctx: Context, specs: list[EvalSpec], key: str) -> dict[str, float]:
    return stats.summary(ctx.values(specs, key))


def _record(row: str, col: str, s: dict[str, float]) -> dict[str, Any]:
    return {"row": row, "column": col, **s}


# ------------------------------------------------------------------ targets


def _free_action_table(ctx: Context) -> list[Path]:
    header, rows, recs = ["method"], [], []
    metrics = (("success", "success"), ("travelled", "survival distance [m]"), ("ttc", "TTC [s]"))
    for sc in TD3_SCENARIOS:
        header += [f"{sc}: {label}" for _, label in metrics]
    for m in FREE_METHODS:
        row = [m]
        for sc in TD3_SCENARIOS:
            ev = free_evals(ctx, sc, m)
            for key, label in metrics:
                s = _summ(ctx, ev, key)
                row.append(stats.cell(s, 1 if key == "travelled" else 2))
                recs.append(_record(m, f"{sc}: {label}", s))
        rows.append(row)
    return stats.write_table(
        ctx.out / "free_action_table", header, rows, records=recs, note=_note(ctx)
    )


def _dos_success(ctx: Context) -> list[Path]:
    header, rows, recs = ["method", *DOS, "IQM over DOS1–4"], [], []
    for m in DOS_METHODS:
        row, per_seed = [m], []
        for sc in DOS:
            s = _summ(ctx, dos_evals(ctx, sc, m), "success")
            row.append(stats.cell(s))
            recs.append(_record(m, sc, s))
            per_seed.append(ctx.values(dos_evals(ctx, sc, m), "success"))
        agg = stats.aggregate_iqm(np.array(per_seed).T)
        row.append(f"{agg['iqm']:.2f} [{agg['ci_low']:.2f}, {agg['ci_high']:.2f}]")
        recs.append({"row": m, "column": "iqm", **agg})
        rows.append(row)
    rows.append(
        [
            "ReasonNet (quoted from the paper, CARLA)",
            "0.63 ± 0.04",
            "0.73 ± 0.03",
            "0.80 ± 0.04",
            "0.70 ± 0.06",
            "—",
        ]
    )
    return stats.write_table(ctx.out / "dos_success", header, rows, records=recs, note=_note(ctx))


def _train_test_drop(ctx: Context) -> list[Path]:
    paths = []
    for sc in TD3_SCENARIOS:
        header = ["method", "train success", "test success", "drop (train − test)"]
        rows, recs = [], []
        for m in FREE_METHODS:
            tr = _summ(ctx, free_evals(ctx, sc, m, town="train"), "success")
            te = _summ(ctx, free_evals(ctx, sc, m), "success")
            rows.append([m, stats.cell(tr), stats.cell(te), f"{tr['mean'] - te['mean']:+.2f}"])
            recs += [_record(m, "train", tr), _record(m, "test", te)]
        paths += stats.write_table(
            ctx.out / f"train_test_drop_{sc}",
            header,
            rows,
            records=recs,
            note=_note(ctx, where="train town and unseen test town"),
        )
    return paths


def _similarity(ctx: Context) -> list[Path]:
    paths = []
    for sc in TD3_SCENARIOS:
        header, rows, recs = ["method", "CC ↑", "KL ↓", "SIM ↑", "NSS ↑"], [], []
        for m in FREE_METHODS:
            ev = free_evals(ctx, sc, m, fixed_action=FIXED_ACTION)
            row = [m]
            for key in ("cc", "kl", "sim", "nss"):
                s = _summ(ctx, ev, key)
                row.append(stats.cell(s))
                recs.append(_record(m, key, s))
            rows.append(row)
        paths += stats.write_table(
            ctx.out / f"attention_similarity_{sc}",
            header,
            rows,
            records=recs,
            note=_note(ctx, fixed=True),
        )
    return paths


def _dos_kl(ctx: Context) -> list[Path]:
    header, rows, recs = ["method", *DOS], [], []
    for m in ("aegis", "cam"):
        row = [m]
        for sc in DOS:
            s = _summ(ctx, dos_evals(ctx, sc, m, fixed_action=FIXED_ACTION), "kl")
            row.append(stats.cell(s))
            recs.append(_record(m, sc, s))
        rows.append(row)
    return stats.write_table(
        ctx.out / "dos_attention_kl", header, rows, records=recs, note=_note(ctx, fixed=True)
    )


def _entropy(ctx: Context) -> list[Path]:
    header, rows, recs = ["attention", *TD3_SCENARIOS], [], []
    for m in (*FREE_METHODS, "learned human attention"):
        row = [m]
        for sc in TD3_SCENARIOS:
            if m == "learned human attention":  # on the AEGIS runs' frames (fixed action)
                s = _summ(
                    ctx, free_evals(ctx, sc, "aegis", fixed_action=FIXED_ACTION), "human_entropy"
                )
            else:
                s = _summ(ctx, free_evals(ctx, sc, m, fixed_action=FIXED_ACTION), "entropy")
            row.append(stats.cell(s, 3))
            recs.append(_record(m, sc, s))
        rows.append(row)
    return stats.write_table(
        ctx.out / "spatial_entropy", header, rows, records=recs, note=_note(ctx, fixed=True)
    )


def _focus(ctx: Context) -> list[Path]:
    shares: dict[str, dict[str, dict[str, float]]] = {}
    for sc in TD3_SCENARIOS:
        shares[sc] = {}
        for m in (*FREE_METHODS, "human"):
            ev = free_evals(ctx, sc, "aegis" if m == "human" else m, fixed_action=FIXED_ACTION)
            key = "human_focus" if m == "human" else "focus"
            acc: dict[str, float] = {}
            for e in ev:
                for cls, v in ctx.result(e)[key].items():
                    acc[cls] = acc.get(cls, 0.0) + v / len(ev)
            shares[sc][m] = acc
    classes = sorted(
        {c for sc in shares.values() for m in sc.values() for c in m},
        key=lambda c: -max(m.get(c, 0) for sc in shares.values() for m in sc.values()),
    )[:8]
    header = ["scenario", "attention", *classes]
    rows = [
        [sc, m, *(f"{v.get(c, 0.0):.1%}" for c in classes)]
        for sc, ms in shares.items()
        for m, v in ms.items()
    ]
    paths = stats.write_table(
        ctx.out / "focus_categories", header, rows, note=_note(ctx, fixed=True)
    )
    paths += figures.focus_bars(shares, classes, ctx.out / "focus_categories")
    return paths


def _cc_reward(ctx: Context) -> list[Path]:
    from scipy import stats as sps

    points: dict[str, dict[str, list[tuple[float, float]]]] = {}
    header, rows = ["scenario", "models", "slope [CC / reward]", "R²", "p"], []
    for sc in TD3_SCENARIOS:
        points[sc] = {}
        for m in FREE_METHODS:
            ret = ctx.values(free_evals(ctx, sc, m), "return")
            cc = ctx.values(free_evals(ctx, sc, m, fixed_action=FIXED_ACTION), "cc")
            points[sc][m] = list(zip(ret, cc, strict=True))
        xy = np.array([p for ps in points[sc].values() for p in ps])
        if len(xy) >= 3 and np.ptp(xy[:, 0]) > 0:
            fit = sps.linregress(xy[:, 0], xy[:, 1])
            rows.append(
                [sc, str(len(xy)), f"{fit.slope:.2e}", f"{fit.rvalue**2:.3f}", f"{fit.pvalue:.3g}"]
            )
        else:
            rows.append(
                [sc, str(len(xy)), "—", "—", "— (fewer than 3 models or no spread in reward)"]
            )
    paths = stats.write_table(
        ctx.out / "cc_reward",
        header,
        rows,
        note=_note(ctx, cells=False)
        + " Reward: free action; CC: fixed action; one point per model.",
    )
    paths += figures.cc_reward_scatter(points, ctx.out / "cc_reward")
    return paths


def _robustness(ctx: Context) -> list[Path]:
    levels = ctx.budget.corruption
    header, rows, recs = ["scenario", "method", *(f"corruption {lv:g}" for lv in levels)], [], []
    for sc in TD3_SCENARIOS:
        for m in FREE_METHODS:
            row = [sc, m]
            for lv in levels:
                s = _summ(ctx, free_evals(ctx, sc, m, corruption=lv), "success")
                row.append(stats.cell(s))
                recs.append(_record(f"{sc}/{m}", f"corruption {lv:g}", s))
            rows.append(row)
    note = _note(ctx) + (
        " Corrupted masks (aegis.envs.corruption, seeded): class boundaries jittered, classes "
        "confused, blocks dropped, each at the given level — standing in for the paper's "
        "Segformer masks, which need RGB frames this simulator does not render."
    )
    return stats.write_table(ctx.out / "mask_robustness", header, rows, records=recs, note=note)


FRAMES = (1, 3, 5)


def frame_evals(ctx: Context, scenario: str, frames: int) -> list[EvalSpec]:
    if frames == 3:  # the default runs
        return free_evals(ctx, scenario, "aegis")
    return [
        ctx.evaluation(ctx.td3(scenario, "aegis", s, f"env.frames={frames}")) for s in ctx.seeds
    ]


def _frames(ctx: Context) -> list[Path]:
    header, rows, recs = ["scenario", *(f"{n} frame{'s' * (n > 1)}" for n in FRAMES)], [], []
    for sc in TD3_SCENARIOS:
        row = [sc]
        for n in FRAMES:
            s = _summ(ctx, frame_evals(ctx, sc, n), "success")
            row.append(stats.cell(s))
            recs.append(_record(sc, str(n), s))
        rows.append(row)
    return stats.write_table(
        ctx.out / "frame_ablation", header, rows, records=recs, note=_note(ctx)
    )


def _curves(ctx: Context) -> list[Path]:
    from aegis.reproduce.curves import episodes_to_reach, load_curves

    curves = {
        sc: {
            m: load_curves([r.run_dir(ctx.root) for r in free_runs(ctx, sc, m)])
            for m in FREE_METHODS
        }
        for sc in TD3_SCENARIOS
    }
    header, rows = (
        [
            "scenario",
            "Vanilla's best mean eval return",
            *(f"{m}: episodes to reach it" for m in FREE_METHODS),
        ],
        [],
    )
    for sc, by_m in curves.items():
        best = (
            float(np.nanmax(by_m["vanilla"]["return_mean"]))
            if len(by_m["vanilla"]["episodes"])
            else float("nan")
        )
        rows.append([sc, f"{best:.1f}", *(episodes_to_reach(by_m[m], best) for m in FREE_METHODS)])
    paths = stats.write_table(
        ctx.out / "training_curves",
        header,
        rows,
        note=_note(ctx, where="train town (periodic evaluations)", cells=False)
        + " Curves: mean ± 95 % bootstrap CI over seeds.",
    )
    paths += figures.training_curves(curves, ctx.out / "training_curves")
    return paths


def _videos(ctx: Context, scenarios, methods, spec) -> list[Path]:
    from aegis.viz.attention_video import record, write

    paths = []
    for sc in scenarios:
        runs = {m: spec(ctx, sc, m, ctx.seeds[0]).run_dir(ctx.root) for m in methods}
        rec = record(runs, fixed_action=FIXED_ACTION, seed=10_000 + ctx.seeds[0])
        paths += write(rec, ctx.out / f"{ctx_video_name(sc)}")
    return paths


def ctx_video_name(scenario: str) -> str:
    return f"attention_video{'_dos' if scenario in DOS else ''}_{scenario}"


def _note(
    ctx: Context, *, fixed: bool = False, where: str = "unseen test town", cells: bool = True
) -> str:
    setting = f"fixed action {FIXED_ACTION}" if fixed else "free action"
    note = f"Budget {ctx.budget.name}, seeds {ctx.seeds}; {where}, {setting}."
    if cells:
        note += " Cells: mean ± std over seeds [95 % bootstrap CI of the mean]."
    return note


def _plan_free(**kw):
    return lambda ctx: _all(ctx, TD3_SCENARIOS, FREE_METHODS, free_evals, **kw)


TARGETS: dict[str, Target] = {
    t.name: t
    for t in [
        Target(
            "free_action_table",
            "success, survival distance, TTC of AEGIS / BC / Vanilla, car following and left "
            "turn, unseen town, free action",
            _plan_free(),
            _free_action_table,
            "Paper Tab. 1 (car following / left turn): AEGIS 0.62 ± 0.48 / 0.65 ± 0.27, 134 ± 72 "
            "/ 18 ± 11 m, 2.4 ± 0.2 / 2.0 ± 0.1 s; "
            "BC 0.46 ± 0.40 / 0.23 ± 0.22, 97 ± 76 / 13 ± 5 m, 2.3 ± 0.1 / 1.9 ± 0.1 s; "
            "Vanilla 0.18 ± 0.36 / 0.33 ± 0.36, 35 ± 41 / 15 ± 6 m, 2.1 ± 0.17 / 1.8 ± 0.1 s.",
        ),
        Target(
            "dos_success",
            "DOS1–4 success of AEGIS / CAM-guided / random-guided / Vanilla (PPO), the 20 "
            "evaluation cases; ReasonNet quoted",
            lambda ctx: _all(ctx, DOS, DOS_METHODS, dos_evals),
            _dos_success,
            "Paper Tab. 3 (DOS1 / 2 / 3 / 4): AEGIS 0.66 / 0.72 / 0.84 / 0.79; CAM 0.63 / 0.63 / "
            "0.83 / 0.77; "
            "random 0.23 / 0.43 / 0.72 / 0.65; Vanilla 0.21 / 0.59 / 0.75 / 0.70; ReasonNet 0.63 "
            "/ 0.73 / 0.80 / 0.70.",
        ),
        Target(
            "train_test_drop",
            "train-town vs unseen-town success and the drop, AEGIS / BC / Vanilla",
            lambda ctx: _plan_free()(ctx) + _plan_free(town="train")(ctx),
            _train_test_drop,
            "Paper (train → test, drop): car following AEGIS 0.64 → 0.62 (0.02), BC 0.69 → 0.46 "
            "(0.23), Vanilla 0.35 → 0.18 (0.17); "
            "left turn AEGIS 0.71 → 0.65 (0.06), BC 0.73 → 0.23 (0.50), Vanilla 0.71 → 0.33 "
            "(0.38).",
        ),
        Target(
            "attention_similarity",
            "CC, KL, SIM, NSS of machine vs learned human attention, unseen town, fixed action",
            _plan_free(fixed_action=FIXED_ACTION),
            _similarity,
            "Paper (CC / KL / SIM / NSS): car following AEGIS 0.43 / 2.15 / 0.62 / 0.13, BC 0.32 "
            "/ 2.34 / 0.59 / −0.23, Vanilla 0.24 / 2.47 / 0.52 / −1.17; "
            "left turn AEGIS 0.25 / 4.26 / 0.34 / 0.20, BC 0.21 / 4.42 / 0.34 / 0.20, Vanilla "
            "0.18 / 4.50 / 0.29 / −0.38.",
        ),
        Target(
            "dos_attention_kl",
            "KL(learned human ‖ machine attention) of AEGIS and CAM-guided in DOS1–4, fixed action",
            lambda ctx: _all(ctx, DOS, ("aegis", "cam"), dos_evals, fixed_action=FIXED_ACTION),
            _dos_kl,
            "Paper: AEGIS 1.86 / 1.13 / 3.24 / 3.67, CAM-guided 2.11 / 1.46 / 3.74 / 4.92.",
        ),
        Target(
            "spatial_entropy",
            "spatial entropy (4×4 partition, normalised) of the machine attention and of the "
            "learned human attention",
            _plan_free(fixed_action=FIXED_ACTION),
            _entropy,
            "Paper (left turn / car following): AEGIS 0.896 / 0.869, BC 0.945 / 0.928, Vanilla "
            "0.965 / 0.954, learned human 0.872 / 0.923.",
        ),
        Target(
            "focus_categories",
            "ratio of focus categories (attention ≥ 0.1 of its range ∩ segmentation) per method "
            "and for the learned human attention",
            _plan_free(fixed_action=FIXED_ACTION),
            _focus,
            "Paper: AEGIS puts 33.5 % (left turn) and 24.6 % (car following) on cars; BC 14.6 % "
            "and learned human 22.0 % on cars in the left turn.",
        ),
        Target(
            "cc_reward",
            "linear regression of the CC with the learned human attention on the reward, one "
            "point per model",
            lambda ctx: _plan_free()(ctx) + _plan_free(fixed_action=FIXED_ACTION)(ctx),
            _cc_reward,
            "Paper: left turn R² 0.377 (p = 0.0148); car following R² 0.128 (p = 0.19).",
        ),
        Target(
            "mask_robustness",
            "success on noisier segmentation masks (seeded corruption levels), AEGIS / BC / "
            "Vanilla",
            lambda ctx: [e for lv in ctx.budget.corruption for e in _plan_free(corruption=lv)(ctx)],
            _robustness,
            "Paper (Segformer masks; left turn / car following): AEGIS 0.55 ± 0.14 / 0.57 ± 0.31,"
            " BC 0.26 ± 0.14 / 0.17 ± 0.20, Vanilla 0.14 ± 0.26 / 0.17 ± 0.34.",
        ),
        Target(
            "frame_ablation",
            "AEGIS trained with 1, 3 and 5 stacked frames, unseen-town success",
            lambda ctx: [
                e for sc in TD3_SCENARIOS for n in FRAMES for e in frame_evals(ctx, sc, n)
            ],
            _frames,
            "Paper (1 / 3 / 5 frames): left turn 0.32 / 0.65 / 0.27, car following 0.14 / 0.62 / "
            "0.43.",
        ),
        Target(
            "training_curves",
            "eval return and success against episodes, and the episodes each method needs to "
            "reach Vanilla's best reward",
            _plan_free(),
            _curves,
            "Paper Fig. 4: AEGIS reaches Vanilla's highest performance with fewer episodes (no "
            "number printed).",
        ),
        Target(
            "attention_video",
            "mask | learned human | machine attention of AEGIS / BC / Vanilla with their "
            "action traces, car following and left turn, unseen town, fixed action (mp4 + "
            "key frames)",
            _plan_free(fixed_action=FIXED_ACTION),
            lambda ctx: _videos(ctx, TD3_SCENARIOS, FREE_METHODS, Context.td3),
            "Paper Fig. 5 / 6 and the video figure: AEGIS looks at the lead car and the "
            "oncoming cars; Vanilla's attention is scattered, often on the ground.",
        ),
        Target(
            "attention_video_dos",
            "the same for DOS1 and DOS2 (the pedestrian scenarios), AEGIS / CAM / random / Vanilla",
            lambda ctx: _all(
                ctx, ("dos1", "dos2"), DOS_METHODS, dos_evals, fixed_action=FIXED_ACTION
            ),
            lambda ctx: _videos(ctx, ("dos1", "dos2"), DOS_METHODS, Context.ppo),
            "Paper Fig. 7: AEGIS finds the pedestrian next to the red car; the baselines do not.",
        ),
    ]
}


def plan(ctx: Context, names: list[str]) -> tuple[list[RunSpec], list[EvalSpec]]:
    """The runs and evaluations the targets ``names`` need, each once, in order."""
    evals = list(dict.fromkeys(e for n in names for e in TARGETS[n].plan(ctx)))
    runs = list(dict.fromkeys(e.run for e in evals))
    return runs, evals
