"""The writers of the targets' tables and figures, from the evaluations' JSON and the runs'
csv metrics (:mod:`aegis.reproduce.budget` says which runs and evaluations)."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from aegis.eval import attention_video
from aegis.reproduce import figures, stats
from aegis.reproduce.budget import (
    DOS,
    DOS_METHODS,
    FIXED_ACTION,
    FRAMES,
    FREE_METHODS,
    GEN_METHODS,
    TD3_SCENARIOS,
    Context,
    dos_evals,
    frame_evals,
    free_evals,
    free_runs,
    record,
    summarise,
    town_evals,
)
from aegis.reproduce.curves import episode_curves, episode_grid, speedup


def free_action_table(ctx: Context) -> list[Path]:
    header, rows, recs = ["method"], [], []
    metrics = (("success", "success"), ("travelled", "survival distance [m]"), ("ttc", "TTC [s]"))
    for sc in TD3_SCENARIOS:
        header += [f"{sc}: {label}" for _, label in metrics]
    for m in FREE_METHODS:
        row = [m]
        for sc in TD3_SCENARIOS:
            ev = free_evals(ctx, sc, m)
            for key, label in metrics:
                s = summarise(ctx, ev, key)
                row.append(stats.cell(s, 1 if key == "travelled" else 2))
                recs.append(record(m, f"{sc}: {label}", s))
        rows.append(row)
    return stats.write_table(
        ctx.out / "free_action_table", header, rows, records=recs, note=_note(ctx)
    )


def dos_success(ctx: Context) -> list[Path]:
    header, rows, recs = ["method", *DOS, "IQM over DOS1–4"], [], []
    for m in DOS_METHODS:
        row, per_seed = [m], []
        for sc in DOS:
            s = summarise(ctx, dos_evals(ctx, sc, m), "success")
            row.append(stats.cell(s))
            recs.append(record(m, sc, s))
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


def train_test_drop(ctx: Context) -> list[Path]:
    paths = []
    for sc in TD3_SCENARIOS:
        header = ["method", "train success", "test success", "drop (train − test)"]
        rows, recs = [], []
        for m in FREE_METHODS:
            tr = summarise(ctx, free_evals(ctx, sc, m, town="train"), "success")
            te = summarise(ctx, free_evals(ctx, sc, m), "success")
            rows.append([m, stats.cell(tr), stats.cell(te), f"{tr['mean'] - te['mean']:+.2f}"])
            recs += [record(m, "train", tr), record(m, "test", te)]
        paths += stats.write_table(
            ctx.out / f"train_test_drop_{sc}",
            header,
            rows,
            records=recs,
            note=_note(ctx, where="train town and unseen test town"),
        )
    return paths


def similarity(ctx: Context) -> list[Path]:
    paths = []
    for sc in TD3_SCENARIOS:
        header, rows, recs = ["method", "CC ↑", "KL ↓", "SIM ↑", "NSS ↑"], [], []
        for m in FREE_METHODS:
            ev = free_evals(ctx, sc, m, fixed_action=FIXED_ACTION)
            row = [m]
            for key in ("cc", "kl", "sim", "nss"):
                s = summarise(ctx, ev, key)
                row.append(stats.cell(s))
                recs.append(record(m, key, s))
            rows.append(row)
        paths += stats.write_table(
            ctx.out / f"attention_similarity_{sc}",
            header,
            rows,
            records=recs,
            note=_note(ctx, fixed=True),
        )
    return paths


def dos_kl(ctx: Context) -> list[Path]:
    header, rows, recs = ["method", *DOS], [], []
    for m in ("aegis", "cam"):
        row = [m]
        for sc in DOS:
            s = summarise(ctx, dos_evals(ctx, sc, m, fixed_action=FIXED_ACTION), "kl")
            row.append(stats.cell(s))
            recs.append(record(m, sc, s))
        rows.append(row)
    return stats.write_table(
        ctx.out / "dos_attention_kl", header, rows, records=recs, note=_note(ctx, fixed=True)
    )


def entropy(ctx: Context) -> list[Path]:
    header, rows, recs = ["attention", *TD3_SCENARIOS], [], []
    for m in (*FREE_METHODS, "learned human attention"):
        row = [m]
        for sc in TD3_SCENARIOS:
            if m == "learned human attention":  # on the AEGIS runs' frames (fixed action)
                s = summarise(
                    ctx, free_evals(ctx, sc, "aegis", fixed_action=FIXED_ACTION), "human_entropy"
                )
            else:
                s = summarise(ctx, free_evals(ctx, sc, m, fixed_action=FIXED_ACTION), "entropy")
            row.append(stats.cell(s, 3))
            recs.append(record(m, sc, s))
        rows.append(row)
    return stats.write_table(
        ctx.out / "spatial_entropy", header, rows, records=recs, note=_note(ctx, fixed=True)
    )


def focus(ctx: Context) -> list[Path]:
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


def cc_reward(ctx: Context) -> list[Path]:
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


def robustness(ctx: Context) -> list[Path]:
    levels = ctx.budget.corruption
    header, rows, recs = ["scenario", "method", *(f"corruption {lv:g}" for lv in levels)], [], []
    for sc in TD3_SCENARIOS:
        for m in FREE_METHODS:
            row = [sc, m]
            for lv in levels:
                s = summarise(ctx, free_evals(ctx, sc, m, corruption=lv), "success")
                row.append(stats.cell(s))
                recs.append(record(f"{sc}/{m}", f"corruption {lv:g}", s))
            rows.append(row)
    note = _note(ctx) + (
        " Corrupted masks (aegis.envs.corruption, seeded): class boundaries jittered, classes "
        "confused, blocks dropped, each at the given level — standing in for the paper's "
        "Segformer masks, which need RGB frames this simulator does not render."
    )
    return stats.write_table(ctx.out / "mask_robustness", header, rows, records=recs, note=note)


def frames(ctx: Context) -> list[Path]:
    header, rows, recs = ["scenario", *(f"{n} frame{'s' * (n > 1)}" for n in FRAMES)], [], []
    for sc in TD3_SCENARIOS:
        row = [sc]
        for n in FRAMES:
            s = summarise(ctx, frame_evals(ctx, sc, n), "success")
            row.append(stats.cell(s))
            recs.append(record(sc, str(n), s))
        rows.append(row)
    return stats.write_table(
        ctx.out / "frame_ablation", header, rows, records=recs, note=_note(ctx)
    )


def generalisation(ctx: Context, scenario: str, name: str) -> list[Path]:
    """Success of each kept actor on the unseen drawn towns and in the paper's test town,
    against the number of towns it trained on: the table ``name`` and its figure."""
    header = ["scenario", "training towns"]
    for m in GEN_METHODS:
        header += [f"{m}: unseen drawn towns", f"{m}: paper's test town"]
    rows, recs = [], []
    curve: dict[str, dict[str, list]] = {}
    for n in ctx.budget.town_counts:
        row = [scenario, str(n)]
        for m in GEN_METHODS:
            for town in ("unseen", "test"):
                s = summarise(ctx, town_evals(ctx, scenario, m, n, town), "success")
                row.append(stats.cell(s))
                recs.append(record(f"{scenario} {n} towns", f"{m} {town}", s))
                c = curve.setdefault(f"{m} {town}", {"n": [], "mean": [], "lo": [], "hi": []})
                c["n"].append(n)
                c["mean"].append(s["mean"])
                c["lo"].append(s["ci_low"])
                c["hi"].append(s["ci_high"])
        rows.append(row)
    fig = figures.generalisation_curve(
        curve, ctx.out / f"generalisation_{scenario}", title=scenario
    )
    note = _note(ctx, where=f"{ctx.budget.unseen_towns} unseen drawn towns and the test town")
    return [*stats.write_table(ctx.out / name, header, rows, records=recs, note=note), *fig]


CURVE_METHODS = ("aegis", "vanilla")


def curves(ctx: Context) -> list[Path]:
    """The training-phase claim: per TD3 scenario, Vanilla's best seed-mean training return,
    the episodes Vanilla and AEGIS need to reach it, their ratio with a 95 % bootstrap CI
    over seeds, and the curves (return, survival distance, success vs training episodes)."""
    header = [
        "scenario",
        "Vanilla's best mean training return",
        "Vanilla: episodes to it",
        "AEGIS: episodes to it",
        "ratio Vanilla / AEGIS [95 % CI]",
        "AEGIS faster by",
    ]
    rows, recs, figs = [], [], {}
    for sc in TD3_SCENARIOS:
        runs = {m: [r.run_dir(ctx.root) for r in free_runs(ctx, sc, m)] for m in CURVE_METHODS}
        sp = speedup(runs["aegis"], runs["vanilla"])
        grid = episode_grid([*runs["aegis"], *runs["vanilla"]])
        figs[sc] = {m: episode_curves(r, grid) for m, r in runs.items()}
        faster = f"{100 * (sp['ratio'] - 1):+.0f} %" if np.isfinite(sp["ratio"]) else "—"
        rows.append(
            [
                sc,
                f"{sp['best']:.1f}",
                _episodes(sp["episodes_vanilla"]),
                _episodes(sp["episodes_aegis"]),
                f"{sp['ratio']:.2f} [{sp['low']:.2f}, {sp['high']:.2f}]",
                faster,
            ]
        )
        recs.append({"row": sc, **sp})
    note = (
        _note(ctx, where="train town (training episodes: running mean of the last 20)", cells=False)
        + " Ratio: episodes Vanilla needs to reach its best seed-mean training return over the"
        " episodes AEGIS needs to first reach it (the paper: 270 % faster in car following,"
        " 150 % in the left turn); CI: seeds resampled (2,000 times); a resample in which AEGIS"
        " never reaches it counts 0."
    )
    paths = stats.write_table(ctx.out / "training_curves", header, rows, records=recs, note=note)
    paths += figures.training_curves(figs, ctx.out / "training_curves")
    return paths


def _episodes(x: float) -> str:
    return f"{x:.0f}" if np.isfinite(x) else "not reached"


def videos(ctx: Context, scenarios, methods, spec) -> list[Path]:
    paths = []
    for sc in scenarios:
        runs = {m: spec(ctx, sc, m, ctx.seeds[0]).run_dir(ctx.root) for m in methods}
        rec = attention_video.record(runs, fixed_action=FIXED_ACTION, seed=10_000 + ctx.seeds[0])
        paths += attention_video.write(rec, ctx.out / f"{ctx_video_name(sc)}")
    return paths


def ctx_video_name(scenario: str) -> str:
    return f"attention_video{'_dos' if scenario in DOS else ''}_{scenario}"


def _note(
    ctx: Context, *, fixed: bool = False, where: str = "unseen test town", cells: bool = True
) -> str:
    setting = f"fixed action {FIXED_ACTION}" if fixed else "free action"
    note = f"Recipe {ctx.recipe}, budget {ctx.budget.name}, seeds {ctx.seeds}; {where}, {setting}."
    if cells:
        note += " Cells: mean ± std over seeds [95 % bootstrap CI of the mean]."
    return note
