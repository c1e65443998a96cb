"""Statistics over seeds: mean ± std, IQM and 95 % stratified-bootstrap confidence intervals
(rliable, Agarwal et al. 2021), and markdown / CSV tables of them."""

from __future__ import annotations

import csv
import logging
import math
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from aegis.extras import MissingExtra

BOOTSTRAP_REPS = 2000


def _rliable():
    try:
        from rliable import library as rly
        from rliable import metrics
    except ImportError as err:  # pragma: no cover - the repro extra installs it
        raise MissingExtra("repro", "aegis.reproduce's statistics need rliable") from err
    logging.getLogger("absl").setLevel(logging.WARNING)  # one INFO line per estimate
    return rly, metrics


def summary(values: Sequence[float], *, seed: int = 0) -> dict[str, float]:
    """``n``, ``mean``, ``std`` (ddof 1; 0 for one value), ``iqm`` and the bootstrap 95 %
    CI of the mean (``ci_low``, ``ci_high``) of one cell's per-seed values."""
    x = np.asarray([v for v in values if v is not None and not math.isnan(v)], dtype=float)
    if x.size == 0:
        nan = float("nan")
        return {"n": 0, "mean": nan, "std": nan, "iqm": nan, "ci_low": nan, "ci_high": nan}
    rly, metrics = _rliable()
    np.random.seed(seed)  # rliable's bootstrap draws from numpy's global generator
    _, ci = rly.get_interval_estimates(
        {"x": x[:, None]}, lambda s: np.array([np.mean(s)]), reps=BOOTSTRAP_REPS
    )
    return {
        "n": int(x.size),
        "mean": float(x.mean()),
        "std": float(x.std(ddof=1)) if x.size > 1 else 0.0,
        "iqm": float(metrics.aggregate_iqm(x[:, None])),
        "ci_low": float(ci["x"][0, 0]),
        "ci_high": float(ci["x"][1, 0]),
    }


def aggregate_iqm(scores: np.ndarray, *, seed: int = 0) -> dict[str, float]:
    """IQM over runs × tasks ``scores`` ``(n_seeds, n_tasks)`` with its 95 % CI from the
    bootstrap stratified by task (rliable's recommended aggregate)."""
    rly, metrics = _rliable()
    np.random.seed(seed)
    point, ci = rly.get_interval_estimates(
        {"x": np.asarray(scores, dtype=float)},
        lambda s: np.array([metrics.aggregate_iqm(s)]),
        reps=BOOTSTRAP_REPS,
    )
    return {
        "iqm": float(point["x"][0]),
        "ci_low": float(ci["x"][0, 0]),
        "ci_high": float(ci["x"][1, 0]),
    }


def cell(s: dict[str, float], digits: int = 2) -> str:
    """``mean ± std [ci_low, ci_high]`` (n seeds) for a table."""
    if s["n"] == 0:
        return "—"
    f = f"{{:.{digits}f}}"
    return (
        f"{f.format(s['mean'])} ± {f.format(s['std'])} "
        f"[{f.format(s['ci_low'])}, {f.format(s['ci_high'])}]"
    )


def write_table(
    path: Path,
    header: Sequence[str],
    rows: Sequence[Sequence[str]],
    *,
    records: Sequence[dict] = (),
    note: str = "",
) -> list[Path]:
    """``path.md`` (a markdown table, ``note`` under it) and ``path.csv``: the numbers in
    long form (``records``: one row per cell with n, mean, std, IQM and the CI), or the
    table's own cells when there are no records."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    md = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    md += ["| " + " | ".join(r) + " |" for r in rows]
    if note:
        md += ["", note]
    out_md, out_csv = path.with_name(path.name + ".md"), path.with_name(path.name + ".csv")
    out_md.write_text("\n".join(md) + "\n")
    with open(out_csv, "w", newline="") as f:
        if records:
            keys = list(dict.fromkeys(k for r in records for k in r))
            w = csv.DictWriter(f, fieldnames=keys)
            w.writeheader()
            w.writerows(records)
        else:
            w = csv.writer(f)
            w.writerow(header)
            w.writerows(rows)
    return [out_md, out_csv]
