"""Training curves from run directories' csv metrics (``metrics/scalars/<group>/<name>.csv``,
rows ``step,value`` with the step in decisions)."""

from __future__ import annotations

import csv
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from aegis.reproduce import stats


def read_scalar(run: Path, group: str, name: str) -> dict[int, float]:
    """``{step: value}`` of one metric (a later row at the same step wins: the closing
    evaluation is logged at the last periodic one's step)."""
    path = Path(run) / "metrics" / "scalars" / group / f"{name}.csv"
    if not path.exists():
        return {}
    with open(path) as f:
        return {int(float(r[0])): float(r[1]) for r in csv.reader(f) if len(r) == 2}


def load_curves(runs: Sequence[Path]) -> dict[str, np.ndarray]:
    """Periodic train-town evaluations of ``runs`` (the seeds of one method) on the steps all
    of them reached: ``frames``, ``episodes`` (mean over seeds of the training episodes by
    then) and per metric (``return``, ``success``) the mean and 95 % bootstrap CI."""
    per_run = [
        (
            read_scalar(r, "eval", "return"),
            read_scalar(r, "eval", "success"),
            read_scalar(r, "train", "episodes"),
        )
        for r in runs
    ]
    steps = sorted(set.intersection(*(set(ret) for ret, _, _ in per_run))) if per_run else []
    out: dict[str, list[float]] = {k: [] for k in ("frames", "episodes")}
    for key in ("return", "success"):
        for part in ("mean", "low", "high"):
            out[f"{key}_{part}"] = []
    for step in steps:
        out["frames"].append(step)
        out["episodes"].append(float(np.mean([_at(ep, step) for _, _, ep in per_run])))
        for key, idx in (("return", 0), ("success", 1)):
            s = stats.summary([r[idx].get(step, float("nan")) for r in per_run])
            out[f"{key}_mean"].append(s["mean"])
            out[f"{key}_low"].append(s["ci_low"])
            out[f"{key}_high"].append(s["ci_high"])
    return {k: np.asarray(v, dtype=float) for k, v in out.items()}


def _at(series: dict[int, float], step: int) -> float:
    """The value at the last step ≤ ``step`` (NaN before the first)."""
    earlier = [s for s in series if s <= step]
    return series[max(earlier)] if earlier else float("nan")


def episodes_to_reach(curve: dict[str, np.ndarray], level: float) -> str:
    """Training episodes until the mean eval return first reaches ``level``, or ``not
    reached`` (``—`` without a level)."""
    if not np.isfinite(level):
        return "—"
    hit = np.nonzero(curve["return_mean"] >= level)[0]
    return f"{curve['episodes'][hit[0]]:.0f}" if hit.size else "not reached"
