"""aegis.reproduce: the target list, statistics by hand, the grid's skip / resume / failure
handling (here and on a local Ray instance), and every table, figure and the HTML report
from a results tree — the report opened in headless Chromium."""

from __future__ import annotations

import dataclasses
import json
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from aegis.reproduce import stats
from aegis.reproduce.budget import BUDGETS, Context
from aegis.reproduce.grid import EvalSpec, RunSpec, execute
from aegis.reproduce.targets import TARGETS, plan

PAPER_RESULTS = {  # every result the issue names, by target
    "free_action_table",
    "dos_success",
    "train_test_drop",
    "attention_similarity",
    "dos_attention_kl",
    "spatial_entropy",
    "focus_categories",
    "cc_reward",
    "mask_robustness",
    "frame_ablation",
    "training_curves",
    "attention_video",
    "attention_video_dos",
    "generalisation",  # beyond the paper: success vs the number of training towns
    "generalisation_car_following",
}


def test_list_names_every_target(capsys):
    """In-process (the subprocess path is the no-extra test below)."""
    from aegis.reproduce.__main__ import main

    assert main(["--list"]) == 0
    out = capsys.readouterr().out
    listed = {line.split()[0] for line in out.splitlines() if line.strip()}
    assert listed == set(TARGETS) == PAPER_RESULTS
    try:
        rc = main(["--target", "table9"])
    except SystemExit as exit_:
        rc = exit_.code
    assert rc not in (0, None) and "free_action_table" in capsys.readouterr().err


def test_without_the_repro_extra_list_works_and_a_target_names_the_extra():
    """As after the README's ``pip install -e .``: matplotlib and scipy cannot be imported."""
    hide = "import sys; sys.modules.update(matplotlib=None, scipy=None); "
    run = "from aegis.reproduce.__main__ import main; raise SystemExit(main({}))"
    listed = subprocess.run(
        [sys.executable, "-c", hide + run.format(["--list"])], capture_output=True, text=True
    )
    assert listed.returncode == 0 and "training_curves" in listed.stdout, listed.stderr
    r = subprocess.run(
        [sys.executable, "-c", hide + run.format(["--target", "training_curves"])],
        capture_output=True,
        text=True,
    )
    assert r.returncode == 2, r.stderr
    assert "need matplotlib, scipy: install the 'repro' extra: pip install -e '.[repro]'" in (
        r.stderr
    )
    assert "Traceback" not in r.stderr


def test_summary_by_hand():
    one = stats.summary([0.4])
    assert (one["n"], one["mean"], one["std"], one["ci_low"], one["ci_high"]) == (
        1,
        0.4,
        0,
        0.4,
        0.4,
    )
    s = stats.summary([0.0, 0.5, 1.0, 1.0, float("nan")])  # NaN (a missing seed) is dropped
    assert s["n"] == 4 and s["mean"] == pytest.approx(0.625)
    assert s["std"] == pytest.approx(np.std([0, 0.5, 1, 1], ddof=1))
    assert 0.0 <= s["ci_low"] <= s["mean"] <= s["ci_high"] <= 1.0
    assert s["iqm"] == pytest.approx(0.75)  # the middle two of four: 0.5 and 1.0
    agg = stats.aggregate_iqm(np.array([[0.0, 1.0], [1.0, 1.0], [0.5, 1.0]]))
    assert agg["ci_low"] <= agg["iqm"] <= agg["ci_high"]


def test_runs_are_shared_between_targets_and_named_stably():
    ctx = Context(root=Path("/x"), budget=BUDGETS["smoke"], seeds=[0, 1])
    runs, evals = plan(ctx, ["free_action_table", "train_test_drop", "attention_similarity"])
    assert len(runs) == 2 * 3 * 2  # 2 scenarios × 3 methods × 2 seeds, each once
    assert len(evals) == 3 * len(runs)  # test, train, test at fixed action 0.6
    r = runs[0]
    assert r.name == RunSpec(**dataclasses.asdict(r)).name and "__s0__200__" in r.name
    assert EvalSpec(r, fixed_action=0.6, episodes=2).tag == "test-fixed0p6-n2"


@dataclasses.dataclass(frozen=True)
class Touch:
    """A cheap job: writes its file (or fails)."""

    name: str
    fail: bool = False

    def done(self, root: Path) -> bool:
        return (Path(root) / self.name).exists()

    def command(self, root: Path, *, threads: int = 1) -> list[str]:
        code = "raise SystemExit(3)" if self.fail else f"open({str(Path(root) / self.name)!r}, 'w')"
        return [sys.executable, "-c", code]


def test_grid_skips_finished_jobs_resumes_runs_and_reports_failures(tmp_path):
    (tmp_path / "a").write_text("")
    ran = execute([Touch("a"), Touch("b"), Touch("c")], tmp_path, workers=2)
    assert set(ran) == {"b", "c"} and (tmp_path / "c").exists()
    assert execute([Touch("a"), Touch("b")], tmp_path) == {}
    with pytest.raises(RuntimeError, match=r"logs/bad\.log"):
        execute([Touch("bad", fail=True)], tmp_path)
    run = RunSpec("td3", "left_turn", "aegis", 0, 200)
    assert "--resume" not in run.command(tmp_path)
    run.run_dir(tmp_path).mkdir(parents=True)
    (run.run_dir(tmp_path) / "checkpoint.pt").write_bytes(b"")
    assert run.command(tmp_path)[-1] == "--resume"  # a killed run continues


def test_grid_on_a_local_ray_instance(tmp_path):
    pytest.importorskip("ray")
    ran = execute([Touch("r1"), Touch("r2")], tmp_path, ray_address="local")
    assert set(ran) == {"r1", "r2"} and (tmp_path / "r2").exists()


def _fake_results(ctx: Context) -> None:
    """Evaluation JSONs and curve csvs where the grid would write them (values vary by
    method and seed, so every statistic has something to compute)."""
    rng = np.random.default_rng(0)
    names = [n for n in TARGETS if not n.startswith("attention_video")]
    runs, evals = plan(ctx, names)
    for e in evals:
        p = e.path(ctx.root)
        p.parent.mkdir(parents=True, exist_ok=True)
        mean = {
            k: float(rng.random())
            for k in (
                "success",
                "collision",
                "travelled",
                "ttc",
                "cc",
                "kl",
                "sim",
                "nss",
                "entropy",
                "human_entropy",
            )
        }
        mean["return"] = float(rng.normal(0, 50))
        focus = {"road": 0.5, "car": float(rng.random()) * 0.3, "sky": 0.2}
        p.with_name(p.name + ".json").write_text(
            json.dumps({"mean": mean, "focus": focus, "human_focus": focus, "episodes": []})
        )
    for r in runs:
        sc = r.run_dir(ctx.root) / "metrics" / "scalars"
        for group, name, values in (
            ("eval", "return", rng.normal(0, 50, 3)),
            ("eval", "success", rng.random(3)),
            ("train", "episodes", [10, 20, 30]),
            ("train", "return", rng.normal(0, 50, 3)),
            ("train", "travelled", rng.random(3) * 40),
            ("train", "success", rng.random(3)),
        ):
            (sc / group).mkdir(parents=True, exist_ok=True)
            (sc / group / f"{name}.csv").write_text(
                "".join(f"{100 * (i + 1)},{v}\n" for i, v in enumerate(values))
            )


def test_every_table_figure_and_the_report_from_a_results_tree(tmp_path):
    from aegis.reproduce.report import write_report

    ctx = Context(root=tmp_path, budget=BUDGETS["smoke"], seeds=[0, 1, 2])
    _fake_results(ctx)
    for name, t in TARGETS.items():
        if name.startswith("attention_video"):
            continue  # needs trained policies: the slow end-to-end test covers it
        paths = t.analyse(ctx)
        assert paths and all(p.exists() for p in paths), name
        for md in (p for p in paths if p.suffix == ".md"):
            rows = [ln for ln in md.read_text().splitlines() if ln.startswith("|")]
            assert len(rows) >= 3, md  # header, rule, at least one row
    csv = (ctx.out / "free_action_table.csv").read_text()
    assert "ci_low" in csv and "mean" in csv
    assert "ReasonNet (quoted from the paper" in (ctx.out / "dos_success.md").read_text()
    report = write_report(ctx)
    _check_in_chromium(report)


def _check_in_chromium(report: Path) -> None:
    chromium = shutil.which("chromium") or shutil.which("chromium-browser")
    if chromium is None:
        pytest.skip("headless Chromium not installed (CI installs Debian's chromium)")
    from playwright.sync_api import sync_playwright

    flags = [
        "--no-sandbox",
        "--disable-gpu",
        "--disable-background-networking",
        "--disable-component-update",
        "--disable-sync",
        "--no-first-run",
    ]
    with sync_playwright() as p:
        browser = p.chromium.launch(executable_path=chromium, args=flags)
        page = browser.new_page()
        page.goto(report.resolve().as_uri())
        page.wait_for_load_state("load")
        images = page.evaluate(
            "[...document.images].map(i => [i.src, i.complete && i.naturalWidth > 0])"
        )
        tables = page.evaluate("[...document.querySelectorAll('table')].map(t => t.rows.length)")
        browser.close()
    assert images and all(ok for _, ok in images), [src for src, ok in images if not ok]
    assert tables and all(n >= 2 for n in tables)


@pytest.mark.slow
def test_smoke_budget_end_to_end(tmp_path):
    """Every target on the smoke budget from nothing (~10 min on 2 cores)."""
    r = subprocess.run(
        [
            sys.executable,
            "-m",
            "aegis.reproduce",
            "--target",
            "all",
            "--budget",
            "smoke",
            "--root",
            str(tmp_path),
        ],
        capture_output=True,
        text=True,
        timeout=3600,
    )
    assert r.returncode == 0, r.stderr[-3000:]
    out = tmp_path / "results"
    for name in TARGETS:
        assert list(out.glob(f"{name}*")), name
    assert (out / "attention_video_left_turn.mp4").stat().st_size > 0
    _check_in_chromium(out / "report.html")


def _curve_run(root: Path, name: str, returns: list[float]) -> Path:
    """A run whose running training return after 10, 20, … episodes is ``returns``."""
    sc = root / name / "metrics" / "scalars" / "train"
    sc.mkdir(parents=True)
    steps = [50 * (i + 1) for i in range(len(returns))]
    (sc / "episodes.csv").write_text("".join(f"{s},{10 * (i + 1)}\n" for i, s in enumerate(steps)))
    for metric, vals in (("return", returns), ("travelled", returns), ("success", returns)):
        (sc / f"{metric}.csv").write_text(
            "".join(f"{s},{v}\n" for s, v in zip(steps, vals, strict=True))
        )
    return root / name


def test_speedup_is_vanillas_episodes_to_its_best_over_aegis_episodes_to_it(tmp_path):
    from aegis.reproduce.curves import speedup

    ramp = [-100.0 + 20 * i for i in range(11)]  # 100 at 110 episodes
    vanilla = [_curve_run(tmp_path, f"v{s}", [min(r, 60.0 + s) for r in ramp]) for s in range(3)]
    aegis = [_curve_run(tmp_path, f"a{s}", [min(r + 40, 90.0) for r in ramp]) for s in range(3)]
    sp = speedup(aegis, vanilla, boot=200, step=10)
    # Vanilla's seed mean reaches its best, 61, at episode 100; AEGIS (ramp + 40) at 80
    assert sp["best"] == pytest.approx(61.0)
    assert sp["episodes_vanilla"] == 100 and sp["episodes_aegis"] == 80
    assert sp["ratio"] == pytest.approx(100 / 80)
    assert sp["low"] <= sp["ratio"] <= sp["high"]
    slow = [_curve_run(tmp_path, f"s{s}", [r - 300 for r in ramp]) for s in range(3)]
    assert speedup(slow, vanilla, boot=50, step=10)["ratio"] == 0.0  # AEGIS never reaches it


def test_generalisation_runs_resolve_with_the_time_out_term(tmp_path):
    """Every run of the generalisation curve names its towns and, in the left turn, the
    authors' time-out penalty with the printed idle term and γ 0.95, the progress shaping and
    the OU exploration with its noise warm-up; the command the grid runs resolves to a valid
    config."""
    from aegis.config import validate
    from aegis.envs.town_draw import parse_towns
    from aegis.reproduce.budget import town_runs
    from aegis.trainers.common import parse_cli

    def resolved(run) -> dict:
        cmd = run.command(tmp_path)
        assert cmd[1:3] == ["-m", "aegis.trainers.td3"]
        cfg, resume = parse_cli("td3", cmd[3:], "")  # the trainer's own argument parsing
        assert not resume
        validate(cfg)
        return cfg

    ctx = Context(root=tmp_path, budget=BUDGETS["smoke"], seeds=[0, 1])
    for n, towns in ((1, [0]), (16, list(range(16)))):
        runs = town_runs(ctx, "left_turn", "vanilla", n)
        assert [r.seed for r in runs] == [0, 1]
        cfg = resolved(runs[0])
        assert cfg["env"]["scenario_config"] == {"reward": {"timeout": -100.0}}
        assert cfg["loss"]["progress_shaping"] == 0.2
        assert cfg["exploration"]["process"] == "ou"
        assert cfg["exploration"]["space"] == "acceleration"  # the shipped YAML's, kept
        assert cfg["collector"]["warmup"] == "noise"
        assert cfg["loss"]["gamma"] == 0.95  # as measured, not the shipped YAML's 0.99
        assert parse_towns(cfg["env"]["towns"]) == towns
    four, sixteen = (town_runs(ctx, "left_turn", "aegis", n)[0] for n in (4, 16))
    assert four.name != sixteen.name
    # car following: the shipped YAML's reward variant, no time-out term added
    cfg = resolved(town_runs(ctx, "car_following", "aegis", 16)[0])
    assert cfg["env"]["scenario"] == "car_following"
    assert parse_towns(cfg["env"]["towns"]) == list(range(16))
    assert cfg["env"]["scenario_config"]["reward"] == {"collision": -1000.0}
    assert cfg["exploration"]["process"] == "gaussian"
