"""Figures as PNG and SVG (matplotlib, no display needed)."""

from __future__ import annotations

from pathlib import Path

from aegis.extras import MissingExtra

COLOURS = {
    "aegis": "tab:red",
    "bc": "tab:green",
    "vanilla": "tab:blue",
    "human": "tab:gray",
    "cam": "tab:orange",
    "random": "tab:purple",
}


def _pyplot():
    """``matplotlib.pyplot`` on the Agg backend (no display), imported when a figure is
    drawn: matplotlib comes with the ``repro`` extra, and ``--list`` / ``--help`` work
    without it."""
    try:
        import matplotlib
    except ImportError as err:
        raise MissingExtra("repro", "the figures need matplotlib") from err
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def save(fig, base: Path) -> list[Path]:
    base = Path(base)
    base.parent.mkdir(parents=True, exist_ok=True)
    paths = [base.with_name(base.name + ext) for ext in (".png", ".svg")]
    fig.tight_layout()
    for p in paths:
        fig.savefig(p, dpi=120, bbox_inches="tight")
    _pyplot().close(fig)
    return paths


def focus_bars(
    shares: dict[str, dict[str, dict[str, float]]], classes: list[str], base: Path
) -> list[Path]:
    """Grouped bars: per scenario, the share of each class in each method's focus mask."""
    fig, axes = _pyplot().subplots(1, len(shares), figsize=(6 * len(shares), 3.5), squeeze=False)
    for ax, (sc, by_m) in zip(axes[0], shares.items(), strict=True):
        width = 0.8 / max(len(by_m), 1)
        for i, (m, v) in enumerate(by_m.items()):
            xs = [j + i * width for j in range(len(classes))]
            ax.bar(xs, [100 * v.get(c, 0.0) for c in classes], width, label=m, color=COLOURS.get(m))
        ax.set_xticks([j + 0.4 - width / 2 for j in range(len(classes))], classes, rotation=30)
        ax.set_ylabel("share of the focus mask [%]")
        ax.set_title(sc)
        ax.legend(fontsize=8)
    return save(fig, base)


def cc_reward_scatter(
    points: dict[str, dict[str, list[tuple[float, float]]]], base: Path
) -> list[Path]:
    """One panel per scenario: each model's test return (x) against its CC (y)."""
    fig, axes = _pyplot().subplots(1, len(points), figsize=(5 * len(points), 3.5), squeeze=False)
    for ax, (sc, by_m) in zip(axes[0], points.items(), strict=True):
        for m, ps in by_m.items():
            if ps:
                xs, ys = zip(*ps, strict=True)
                ax.scatter(xs, ys, label=m, color=COLOURS.get(m))
        ax.set_xlabel("return (test town, free action)")
        ax.set_ylabel("CC with learned human attention")
        ax.set_title(sc)
        ax.legend(fontsize=8)
    return save(fig, base)


def training_curves(curves: dict[str, dict[str, dict]], base: Path) -> list[Path]:
    """Training return, survival distance and success (running means over the last 20
    training episodes) vs training episodes, seed mean and 95 % CI band per method."""
    keys = (("return", "return"), ("travelled", "survival distance [m]"), ("success", "success"))
    fig, axes = _pyplot().subplots(
        len(keys), len(curves), figsize=(5 * len(curves), 8), squeeze=False
    )
    for col, (sc, by_m) in enumerate(curves.items()):
        for row, (key, label) in enumerate(keys):
            ax = axes[row][col]
            for m, c in by_m.items():
                if len(c["episodes"]):
                    ax.plot(c["episodes"], c[f"{key}_mean"], label=m, color=COLOURS.get(m))
                    ax.fill_between(
                        c["episodes"],
                        c[f"{key}_low"],
                        c[f"{key}_high"],
                        alpha=0.2,
                        color=COLOURS.get(m),
                    )
            ax.set_xlabel("training episodes")
            ax.set_ylabel(f"training {label}")
            ax.set_title(sc)
            ax.legend(fontsize=8)
    return save(fig, base)


def generalisation_curve(
    curve: dict[str, dict[str, list]], base: Path, *, title: str
) -> list[Path]:
    """Success against the number of training towns (log x), one line per
    ``"{method} {town}"`` with its 95 % CI band: solid on the unseen drawn towns, dashed in
    the paper's test town."""
    fig, ax = _pyplot().subplots(figsize=(5.5, 4))
    for label, c in curve.items():
        method, town = label.split(" ", 1)
        style = "-" if town == "unseen" else "--"
        ax.plot(c["n"], c["mean"], style, marker="o", label=label, color=COLOURS.get(method))
        ax.fill_between(c["n"], c["lo"], c["hi"], alpha=0.15, color=COLOURS.get(method))
    ax.set_xscale("log", base=2)
    ax.set_xlabel("training towns")
    ax.set_ylabel("success")
    ax.set_ylim(-0.02, 1.02)
    ax.set_title(title)
    ax.legend(fontsize=8)
    return save(fig, base)
