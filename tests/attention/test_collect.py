"""The attention recorder in a real browser: headless Chromium plays a session while the
mouse follows a known path; the rows must match the path and the frames, invalid samples
must be marked, the CSV must import and train a network; a killed server resumes."""

from __future__ import annotations

import contextlib
import csv
import json
import re
import shutil
import signal
import subprocess
import sys
from collections.abc import Iterator
from pathlib import Path

import pytest

from aegis.attention.collect import Session, Settings
from aegis.attention.dataset import import_gaze_csv
from aegis.attention.train import train

SETTINGS = ["--scenario", "left_turn", "--town", "train", "--participant", "P01"]
SMALL = ["--episodes", "5", "--max-steps", "20", "--fps", "20", "--port", "0"]
FLAGS = ["--no-sandbox", "--disable-gpu", "--no-first-run", "--disable-background-networking"]


def _chromium() -> str:
    path = shutil.which("chromium") or shutil.which("chromium-browser")
    if path is None:
        pytest.skip("headless Chromium not installed (CI installs Debian's chromium)")
    return path


@contextlib.contextmanager
def _serving(out: Path) -> Iterator[tuple[subprocess.Popen, str]]:
    """The recorder running in a subprocess (port 0: any free one), and its URL."""
    cmd = [sys.executable, "-m", "aegis.attention.collect", *SETTINGS, "--out", str(out), *SMALL]
    proc = subprocess.Popen(cmd, stderr=subprocess.PIPE, text=True)
    try:
        for line in proc.stderr:
            m = re.search(r"serving (http://\S+)", line)
            if m:
                yield proc, m[1]
                return
        raise RuntimeError(f"the recorder did not start (exit {proc.wait()})")
    finally:
        proc.terminate()
        proc.wait()


@contextlib.contextmanager
def _page(url: str):
    """The recorder's page in headless Chromium."""
    from playwright.sync_api import sync_playwright

    with sync_playwright() as p:
        browser = p.chromium.launch(executable_path=_chromium(), args=FLAGS)
        page = browser.new_page(viewport={"width": 1000, "height": 700})
        page.goto(url)
        yield page
        browser.close()


def _start(page) -> dict:
    """Press Start; the canvas's box."""
    page.click("#start")
    return page.locator("#stage").bounding_box()


def _rows(out: Path) -> list[dict]:
    with open(out / "P01" / "left_turn-train" / "gaze.csv", newline="") as fh:
        return list(csv.DictReader(fh))


def _recorded(out: Path) -> tuple[list[dict], list[tuple[int, int]], dict]:
    """The CSV's rows, their (episode, frame) keys and the session sidecar."""
    rows = _rows(out)
    session = json.loads((out / "P01" / "left_turn-train" / "session.json").read_text())
    return rows, [(int(r["episode"]), int(r["frame"])) for r in rows], session


def _point(box: dict, fx: float, fy: float) -> tuple[float, float]:
    return box["x"] + fx * box["width"], box["y"] + fy * box["height"]


def _expected(fx: float, fy: float) -> tuple[float, float]:
    """The normalised gaze the page should write for a pointer at (fx, fy) of the canvas."""
    return (fx * 128 - 0.5) / 127, (fy * 72 - 0.5) / 71


def test_a_session_in_chromium_records_the_mouse_path_and_trains(tmp_path):
    _chromium()
    a, b = (0.25, 0.4), (0.7, 0.6)
    with _serving(tmp_path) as (_, url), _page(url) as page:
        box = _start(page)
        page.mouse.move(*_point(box, *a))
        page.wait_for_function("window.aegis.episode >= 2")
        page.mouse.move(box["x"] + box["width"] / 2, box["y"] + box["height"] + 100)
        page.wait_for_function("window.aegis.episode >= 3")
        page.mouse.move(*_point(box, *b))
        page.wait_for_function("window.aegis.done", timeout=60_000)
    rows, keys, session = _recorded(tmp_path)
    frames = session["episode_frames"]
    assert sorted(keys) == [(e, t) for e, n in enumerate(frames) for t in range(n)]
    assert len(set(keys)) == len(keys), "no frame twice"
    labels = []
    for r in sorted(rows, key=lambda r: (int(r["episode"]), int(r["frame"]))):
        xy = (float(r["gaze_x"]), float(r["gaze_y"]))
        if r["valid"] == "0":
            labels.append("out")
            continue
        near = [
            name
            for name, pt in (("a", a), ("b", b))
            if abs(xy[0] - _expected(*pt)[0]) < 0.01 and abs(xy[1] - _expected(*pt)[1]) < 0.01
        ]
        assert near, f"a valid row off the path: {r}"
        labels.append(near[0])
    phases = [lb for i, lb in enumerate(labels) if i == 0 or lb != labels[i - 1]]
    assert phases in (["a", "out", "b"], ["out", "a", "out", "b"]), phases
    assert labels.count("a") >= 25 and labels.count("b") >= 15 and labels.count("out") >= 5
    assert all(float(r["timestamp"]) > 0 for r in rows) and {r["participant"] for r in rows} == {
        "P01"
    }
    # the page's finish built the dataset and imported the CSV; the importer takes it as is
    dataset = tmp_path / "P01" / "left_turn-train" / "dataset"
    res = import_gaze_csv(dataset, dataset.parent / "gaze.csv")
    assert res["rows"] == len(rows) and res["matched"] == labels.count("a") + labels.count("b")
    out = train(
        dataset,
        tmp_path / "net.pt",
        width=8,
        epochs=1,
        frames_per_epoch=64,
        batch_size=16,
        lr=1e-3,
        patience=1,
        seed=0,
        val_frames=40,
    )
    card = Path(out["model_card"]).read_text()
    assert "mouse-contingent attention" in card and "1 person" in card


def test_a_killed_server_resumes_without_losing_or_repeating_rows(tmp_path):
    _chromium()
    with _serving(tmp_path) as (proc, url), _page(url) as page:
        page.mouse.move(*_point(_start(page), 0.5, 0.5))
        page.wait_for_function("window.aegis.episode >= 1 && window.aegis.posted >= 20")
        proc.send_signal(signal.SIGKILL)
        proc.wait()
    before = _rows(tmp_path)
    path = tmp_path / "P01" / "left_turn-train" / "gaze.csv"
    with open(path, "a") as fh:
        fh.write("1,7,0.5")  # a row cut by the kill
    with _serving(tmp_path) as (_, url), _page(url) as page:
        assert "resuming" in page.inner_text("#plan")
        page.mouse.move(*_point(_start(page), 0.5, 0.5))
        page.wait_for_function("window.aegis.done", timeout=60_000)
    rows, keys, session = _recorded(tmp_path)
    frames = session["episode_frames"]
    assert len(keys) == len(set(keys)) == sum(frames), "every frame once"
    assert rows[: len(before)] == before, "the rows before the kill are kept as they were"
    assert len(session["starts"]) == 2 and session["starts"][1]["rows"] == len(before)


def test_session_refuses_bad_input_and_skips_repeats(tmp_path):
    with pytest.raises(ValueError, match="participant must be"):
        Session(tmp_path, Settings("left_turn", "train", "P 01"))
    with pytest.raises(ValueError, match="valid scenarios"):
        Session(tmp_path, Settings("roundabout", "train", "P01"))
    s = Session(tmp_path, Settings("left_turn", "train", "P01", episodes=1, max_steps=5))
    try:
        row = {"episode": 0, "frame": 0, "x": 0.2, "y": 1.7, "valid": True, "camera": 0}
        assert s.add([{**row, "timestamp": 0.1}]) == {"written": 1, "skipped": 0}
        assert s.add([{**row, "timestamp": 0.2}]) == {"written": 0, "skipped": 1}
        with pytest.raises(ValueError, match="no frame 9"):
            s.add([{**row, "frame": 9, "timestamp": 0.3}])
        assert s.next_frame() == (0, 1)
    finally:
        s.close()
    with pytest.raises(ValueError, match="other settings"):
        Session(tmp_path, Settings("left_turn", "train", "P01", episodes=2, max_steps=5))


def test_a_policys_evaluation_replays_frame_for_frame(tmp_path):
    """``--replay EVAL.json``: the policy's episodes from their seeds and actions, at every
    0.1 s step — at each decision the frame the evaluation rendered."""
    import numpy as np
    import torch
    import yaml

    from aegis.attention.replays import load_replay, policy_replays
    from aegis.build import make_td3_actor
    from aegis.config import load_config
    from aegis.eval.rollouts import evaluate_policy, rollouts

    torch.manual_seed(0)
    cfg = load_config("td3", scenario="left_turn", overrides=[("method", "vanilla")])
    actor = make_td3_actor(cfg)
    frames = []
    for _, r in rollouts(cfg, actor, town="train", episodes=1, attention=True):
        frames.append(r["attention_pixels"].numpy())
    res = evaluate_policy(cfg, actor, town="train", episodes=1, attention=False)
    (tmp_path / "run").mkdir()
    (tmp_path / "run" / "config.yaml").write_text(yaml.safe_dump(cfg))
    ev = tmp_path / "train.json"
    ev.write_text(json.dumps({**res, "run_dir": str(tmp_path / "run"), "scenario": "left_turn"}))
    paths, meta = policy_replays(tmp_path, ev, max_steps=400)
    assert meta["town"] == "train" and len(paths) == 1
    rep = load_replay(paths[0])
    repeat = cfg["env"]["action_repeat"]
    decisions = len(res["episodes"][0]["actions"])
    assert len(frames[0]) == decisions
    for k in range(decisions):
        assert np.array_equal(rep["attention"][k * repeat], frames[0][k]), k
    assert rep["attention"].shape[0] > (decisions - 1) * repeat


def test_recorded_rows_mixed_with_synthetic_observers_train_and_the_card_names_both(tmp_path):
    """Without a browser: rows posted to a session, finished into a dataset, trained mixed
    with a synthetic-observer dataset at a documented weight."""
    from aegis.attention.dataset import write_card
    from aegis.attention.record import record
    from aegis.attention.train import load_sources

    s = Session(
        tmp_path / "people", Settings("left_turn", "train", "P02", episodes=5, max_steps=12)
    )
    try:
        rows = [
            {"episode": e, "frame": t, "x": 0.3 + 0.02 * t, "y": 0.5, "valid": t != 3,
             "camera": 0, "timestamp": 0.1 * t}
            for e, n in enumerate(s.lengths) for t in range(n)
        ]  # fmt: skip
        assert s.add(rows)["written"] == sum(s.lengths)
        dataset = Path(s.finish()["dataset"])
    finally:
        s.close()
    synthetic = tmp_path / "synthetic"
    record(synthetic, scenarios=["left_turn"], towns=["train"], participant_ids=[0, 14],
           episodes=1, max_steps=30)  # fmt: skip
    write_card(synthetic, synthetic=True, command="test")
    data, splits, sources = load_sources([dataset], synthetic)
    assert set(data["episode"][splits["recorded_val"]].tolist()) == {4}, "every 5th clip validates"
    assert [src["gaze_kind"] for src in sources] == ["mouse", "synthetic"]
    out = train(
        [dataset], tmp_path / "mixed.pt", width=4, epochs=1, frames_per_epoch=40, batch_size=8,
        lr=1e-3, patience=1, seed=0, val_frames=20, synthetic=synthetic, synthetic_weight=0.25,
    )  # fmt: skip
    assert out["mixed"] and out["synthetic_weight"] == 0.25
    card = Path(out["model_card"]).read_text()
    assert (
        "mouse-contingent" in card and "SYNTHETIC" in card and "25% of each epoch synthetic" in card
    )
    with pytest.raises(ValueError, match="is a recorded dataset"):
        load_sources([synthetic], dataset)
