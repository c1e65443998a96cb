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


# ---------------------------------------------------------------- training-episode curves
#: what a training curve shows per episode: the trainer's running means over the last 20
#: finished training episodes (``train/return``, ``train/travelled``, ``train/success``)
EPISODE_METRICS = ("return", "travelled", "success")


def episode_series(run: Path, name: str) -> tuple[np.ndarray, np.ndarray]:
    """``(episodes, value)`` of a ``train/`` metric: the value logged after each batch
    against the number of training episodes finished by then (the last value per episode
    count)."""
    eps, val = read_scalar(run, "train", "episodes"), read_scalar(run, "train", name)
    by_episode: dict[float, float] = {}
    for step in sorted(set(eps) & set(val)):
        by_episode[eps[step]] = val[step]
    x = np.asarray(sorted(by_episode), dtype=float)
    return x, np.asarray([by_episode[e] for e in x], dtype=float)


def on_grid(runs: Sequence[Path], name: str, grid: np.ndarray) -> np.ndarray:
    """``(runs, len(grid))``: each run's ``train/`` metric interpolated at the episode
    counts ``grid`` (NaN outside the episodes it logged)."""
    out = np.full((len(runs), len(grid)), np.nan)
    for i, r in enumerate(runs):
        x, y = episode_series(r, name)
        if len(x):
            out[i] = np.interp(grid, x, y, left=np.nan, right=np.nan)
    return out


def episode_grid(runs: Sequence[Path], *, step: float | None = None) -> np.ndarray:
    """Episode counts every ``step`` (default: ~50 points, at least 1 episode apart) from
    the first episode count every run logged to the fewest any of ``runs`` finished."""
    ends = [episode_series(r, "return")[0] for r in runs]
    last = min((float(x[-1]) for x in ends if len(x)), default=0.0)
    first = max((float(x[0]) for x in ends if len(x)), default=0.0)
    step = step or max(1.0, float(round(last / 50)))
    return np.arange(np.ceil(first / step) * step, last + 1e-9, step)


def episode_curves(runs: Sequence[Path], grid: np.ndarray) -> dict[str, np.ndarray]:
    """``episodes`` and per :data:`EPISODE_METRICS` the seed mean and 95 % bootstrap CI."""
    out: dict[str, np.ndarray] = {"episodes": grid}
    for name in EPISODE_METRICS:
        vals = on_grid(runs, name, grid)
        rows = [stats.summary(list(vals[:, j])) for j in range(len(grid))]
        for part, key in (("mean", "mean"), ("low", "ci_low"), ("high", "ci_high")):
            out[f"{name}_{part}"] = np.asarray([r[key] for r in rows], dtype=float)
    return out


def first_reach(mean: np.ndarray, grid: np.ndarray, level: float) -> float:
    """The first episode count at which the curve ``mean`` reaches ``level`` (NaN: never)."""
    hit = np.nonzero(mean >= level - 1e-9)[0]
    return float(grid[hit[0]]) if hit.size else float("nan")


def speedup(
    aegis: Sequence[Path],
    vanilla: Sequence[Path],
    *,
    boot: int = 2000,
    seed: int = 0,
    step: float | None = None,
) -> dict[str, float]:
    """The paper's training-phase measure: Vanilla's best seed-mean training return (the
    maximum of its curve), the episodes Vanilla needs to reach it and the episodes AEGIS
    needs to first reach it, and their ratio ``episodes_vanilla / episodes_aegis`` (> 1:
    AEGIS reaches it sooner; "x % faster" reads (ratio − 1) · 100 %). The 95 % CI
    resamples the seeds of each method with replacement (``boot`` times) and recomputes
    all of it; a resample in which AEGIS never reaches the level counts as ratio 0."""
    grid = episode_grid([*aegis, *vanilla], step=step)
    if len(grid) == 0:
        nan = float("nan")
        return dict(
            best=nan, episodes_vanilla=nan, episodes_aegis=nan, ratio=nan, low=nan, high=nan
        )
    a_all, v_all = on_grid(aegis, "return", grid), on_grid(vanilla, "return", grid)

    def measure(a: np.ndarray, v: np.ndarray) -> tuple[float, float, float, float]:
        va, aa = np.nanmean(v, axis=0), np.nanmean(a, axis=0)
        best = float(np.nanmax(va))
        ev, ea = first_reach(va, grid, best), first_reach(aa, grid, best)
        ratio = ev / ea if np.isfinite(ea) and ea > 0 else 0.0
        return best, ev, ea, ratio

    best, ev, ea, ratio = measure(a_all, v_all)
    rng = np.random.default_rng(seed)
    ratios = []
    for _ in range(boot):
        ia = rng.integers(0, len(aegis), len(aegis))
        iv = rng.integers(0, len(vanilla), len(vanilla))
        ratios.append(measure(a_all[ia], v_all[iv])[3])
    low, high = np.percentile(ratios, [2.5, 97.5])
    return dict(
        best=best,
        episodes_vanilla=ev,
        episodes_aegis=ea,
        ratio=ratio,
        low=float(low),
        high=float(high),
    )
