"""The paper's results as targets: which runs and evaluations each needs, and the table or
figure it writes from them.

Runs are shared between targets (the free-action table, the train → test drop, the attention
tables and the training curves all read the same AEGIS / BC / Vanilla runs), so a grid that
asks for several targets trains each run once. Every number of the paper a target compares
with sits in its ``paper`` text, labelled as the paper's.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable
from pathlib import Path

from aegis.reproduce import analyses as A
from aegis.reproduce.budget import (
    DOS,
    DOS_METHODS,
    FIXED_ACTION,
    FRAMES,
    FREE_METHODS,
    TD3_SCENARIOS,
    Context,
    all_evals,
    dos_evals,
    frame_evals,
    free_evals,
    gen_evals,
)
from aegis.reproduce.grid import EvalSpec, RunSpec


@dataclasses.dataclass(frozen=True)
class Target:
    name: str
    description: str
    plan: Callable[[Context], list[EvalSpec]]  # the evaluations (and through them the runs)
    analyse: Callable[[Context], list[Path]]  # writes the table / figure, returns the paths
    paper: str = ""


def _plan_free(**kw):
    return lambda ctx: all_evals(ctx, TD3_SCENARIOS, FREE_METHODS, free_evals, **kw)


def _generalisation(name: str, scenario: str, description: str, paper: str) -> Target:
    """The generalisation curve of one scenario: its runs, evaluations and table ``name``."""
    return Target(
        name,
        description,
        lambda ctx: gen_evals(ctx, scenario),
        lambda ctx: A.generalisation(ctx, scenario, name),
        paper,
    )


TARGETS: dict[str, Target] = {
    t.name: t
    for t in [
        Target(
            "free_action_table",
            "success, survival distance, TTC of AEGIS / BC / Vanilla, car following and left "
            "turn, unseen town, free action",
            _plan_free(),
            A.free_action_table,
            "Paper Tab. 1 (car following / left turn): AEGIS 0.62 ± 0.48 / 0.65 ± 0.27, 134 ± 72 "
            "/ 18 ± 11 m, 2.4 ± 0.2 / 2.0 ± 0.1 s; "
            "BC 0.46 ± 0.40 / 0.23 ± 0.22, 97 ± 76 / 13 ± 5 m, 2.3 ± 0.1 / 1.9 ± 0.1 s; "
            "Vanilla 0.18 ± 0.36 / 0.33 ± 0.36, 35 ± 41 / 15 ± 6 m, 2.1 ± 0.17 / 1.8 ± 0.1 s.",
        ),
        Target(
            "dos_success",
            "DOS1–4 success of AEGIS / CAM-guided / random-guided / Vanilla (PPO), the 20 "
            "evaluation cases; ReasonNet quoted",
            lambda ctx: all_evals(ctx, DOS, DOS_METHODS, dos_evals),
            A.dos_success,
            "Paper Tab. 3 (DOS1 / 2 / 3 / 4): AEGIS 0.66 / 0.72 / 0.84 / 0.79; CAM 0.63 / 0.63 / "
            "0.83 / 0.77; "
            "random 0.23 / 0.43 / 0.72 / 0.65; Vanilla 0.21 / 0.59 / 0.75 / 0.70; ReasonNet 0.63 "
            "/ 0.73 / 0.80 / 0.70.",
        ),
        Target(
            "train_test_drop",
            "train-town vs unseen-town success and the drop, AEGIS / BC / Vanilla",
            lambda ctx: _plan_free()(ctx) + _plan_free(town="train")(ctx),
            A.train_test_drop,
            "Paper (train → test, drop): car following AEGIS 0.64 → 0.62 (0.02), BC 0.69 → 0.46 "
            "(0.23), Vanilla 0.35 → 0.18 (0.17); "
            "left turn AEGIS 0.71 → 0.65 (0.06), BC 0.73 → 0.23 (0.50), Vanilla 0.71 → 0.33 "
            "(0.38).",
        ),
        Target(
            "attention_similarity",
            "CC, KL, SIM, NSS of machine vs learned human attention, unseen town, fixed action",
            _plan_free(fixed_action=FIXED_ACTION),
            A.similarity,
            "Paper (CC / KL / SIM / NSS): car following AEGIS 0.43 / 2.15 / 0.62 / 0.13, BC 0.32 "
            "/ 2.34 / 0.59 / −0.23, Vanilla 0.24 / 2.47 / 0.52 / −1.17; "
            "left turn AEGIS 0.25 / 4.26 / 0.34 / 0.20, BC 0.21 / 4.42 / 0.34 / 0.20, Vanilla "
            "0.18 / 4.50 / 0.29 / −0.38.",
        ),
        Target(
            "dos_attention_kl",
            "KL(learned human ‖ machine attention) of AEGIS and CAM-guided in DOS1–4, fixed action",
            lambda ctx: all_evals(ctx, DOS, ("aegis", "cam"), dos_evals, fixed_action=FIXED_ACTION),
            A.dos_kl,
            "Paper: AEGIS 1.86 / 1.13 / 3.24 / 3.67, CAM-guided 2.11 / 1.46 / 3.74 / 4.92.",
        ),
        Target(
            "spatial_entropy",
            "spatial entropy (4×4 partition, normalised) of the machine attention and of the "
            "learned human attention",
            _plan_free(fixed_action=FIXED_ACTION),
            A.entropy,
            "Paper (left turn / car following): AEGIS 0.896 / 0.869, BC 0.945 / 0.928, Vanilla "
            "0.965 / 0.954, learned human 0.872 / 0.923.",
        ),
        Target(
            "focus_categories",
            "ratio of focus categories (attention ≥ 0.1 of its range ∩ segmentation) per method "
            "and for the learned human attention",
            _plan_free(fixed_action=FIXED_ACTION),
            A.focus,
            "Paper: AEGIS puts 33.5 % (left turn) and 24.6 % (car following) on cars; BC 14.6 % "
            "and learned human 22.0 % on cars in the left turn.",
        ),
        Target(
            "cc_reward",
            "linear regression of the CC with the learned human attention on the reward, one "
            "point per model",
            lambda ctx: _plan_free()(ctx) + _plan_free(fixed_action=FIXED_ACTION)(ctx),
            A.cc_reward,
            "Paper: left turn R² 0.377 (p = 0.0148); car following R² 0.128 (p = 0.19).",
        ),
        Target(
            "mask_robustness",
            "success on noisier segmentation masks (seeded corruption levels), AEGIS / BC / "
            "Vanilla",
            lambda ctx: [e for lv in ctx.budget.corruption for e in _plan_free(corruption=lv)(ctx)],
            A.robustness,
            "Paper (Segformer masks; left turn / car following): AEGIS 0.55 ± 0.14 / 0.57 ± 0.31,"
            " BC 0.26 ± 0.14 / 0.17 ± 0.20, Vanilla 0.14 ± 0.26 / 0.17 ± 0.34.",
        ),
        Target(
            "frame_ablation",
            "AEGIS trained with 1, 3 and 5 stacked frames, unseen-town success",
            lambda ctx: [
                e for sc in TD3_SCENARIOS for n in FRAMES for e in frame_evals(ctx, sc, n)
            ],
            A.frames,
            "Paper (1 / 3 / 5 frames): left turn 0.32 / 0.65 / 0.27, car following 0.14 / 0.62 / "
            "0.43.",
        ),
        Target(
            "training_curves",
            "training return, survival distance and success against episodes, AEGIS and "
            "Vanilla, and the episodes each needs to reach Vanilla's best mean return (ratio, "
            "bootstrap CI)",
            lambda ctx: all_evals(ctx, TD3_SCENARIOS, A.CURVE_METHODS, free_evals),
            A.curves,
            "Paper Fig. 4 and §Evaluation of Training Phase: AEGIS reaches the highest reward "
            "achieved by Vanilla in fewer episodes, 270 % faster in car following and 150 % "
            "faster in the left turn.",
        ),
        _generalisation(
            "generalisation",
            "left_turn",
            "unseen-town success against the number of training towns (1, 4, 16, 64 drawn "
            "towns), AEGIS and Vanilla TD3, left turn: 50 unseen drawn towns and the paper's "
            "test town",
            "Not in the paper (one CARLA training town); the paper's unseen-town success with "
            "one training town: left turn AEGIS 0.65, Vanilla 0.33 (Tab. 1).",
        ),
        _generalisation(
            "generalisation_car_following",
            "car_following",
            "the generalisation curve of car following: unseen-town success against the "
            "number of training towns (1, 4, 16, 64 drawn towns), AEGIS and Vanilla TD3",
            "Not in the paper (one CARLA training town); the paper's unseen-town success with "
            "one training town: car following AEGIS 0.62, Vanilla 0.18 (Tab. 1).",
        ),
        Target(
            "attention_video",
            "mask | learned human | machine attention of AEGIS / BC / Vanilla with their "
            "action traces, car following and left turn, unseen town, fixed action (mp4 + "
            "key frames)",
            _plan_free(fixed_action=FIXED_ACTION),
            lambda ctx: A.videos(ctx, TD3_SCENARIOS, FREE_METHODS, Context.td3),
            "Paper Fig. 5 / 6 and the video figure: AEGIS looks at the lead car and the "
            "oncoming cars; Vanilla's attention is scattered, often on the ground.",
        ),
        Target(
            "attention_video_dos",
            "the same for DOS1 and DOS2 (the pedestrian scenarios), AEGIS / CAM / random / Vanilla",
            lambda ctx: all_evals(
                ctx, ("dos1", "dos2"), DOS_METHODS, dos_evals, fixed_action=FIXED_ACTION
            ),
            lambda ctx: A.videos(ctx, ("dos1", "dos2"), DOS_METHODS, Context.ppo),
            "Paper Fig. 7: AEGIS finds the pedestrian next to the red car; the baselines do not.",
        ),
    ]
}


def plan(ctx: Context, names: list[str]) -> tuple[list[RunSpec], list[EvalSpec]]:
    """The runs and evaluations the targets ``names`` need, each once, in order."""
    evals = list(dict.fromkeys(e for n in names for e in TARGETS[n].plan(ctx)))
    runs = list(dict.fromkeys(e.run for e in evals))
    return runs, evals
