"""A run killed at any moment resumes and finishes as if it had not been killed: the right
frame, update and episode counters, one csv row per metric step, a loadable kept actor
(slow: a few minutes; ``pytest -m slow``)."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import threading
from pathlib import Path

import pytest
import torch
import yaml

from tests.trainers.test_smoke import ENV, FAST, assert_one_row_per_step

pytestmark = pytest.mark.slow


def _watched(args: list[str], on_line, timeout: float = 600) -> tuple[int, list[str]]:
    """Run a trainer, calling ``on_line(process, line)`` on each line of its log as it
    comes; returns its exit status and its log lines (SIGKILLed after ``timeout`` s)."""
    p = subprocess.Popen(
        [sys.executable, "-m", *args],
        env=ENV,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.PIPE,
        text=True,
        start_new_session=True,
    )
    lines: list[str] = []

    def watch() -> None:
        for line in p.stderr:
            lines.append(line)
            on_line(p, line)

    t = threading.Thread(target=watch)
    t.start()
    try:
        p.wait(timeout=timeout)
    finally:
        if p.poll() is None:
            os.killpg(p.pid, signal.SIGKILL)
        t.join()
    return p.returncode, lines


def _run_until(args: list[str], marker: str | None, nth: int = 1, timeout: float = 600) -> str:
    """Run a trainer; SIGKILL it when ``marker`` appears in its log for the ``nth`` time
    (None: let it finish). Returns its log."""
    seen: list[str] = []

    def kill_at_marker(p, line: str) -> None:
        if marker is not None and marker in line:
            seen.append(line)
            if len(seen) == nth:
                os.killpg(p.pid, signal.SIGKILL)

    rc, lines = _watched(args, kill_at_marker, timeout)
    log = "".join(lines)
    if marker is not None:
        assert len(seen) >= nth, f"{marker!r} never appeared ×{nth}:\n{log[-3000:]}"
    else:
        assert rc == 0, log[-3000:]
    return log


def _check_finished(run: Path, frames: int, updates: int) -> None:
    ck = torch.load(run / "checkpoint.pt", weights_only=True)
    assert ck["frames"] == frames and ck["updates"] == updates
    rows = (run / "metrics" / "scalars" / "train" / "episodes.csv").read_text().split()
    assert int(float(rows[-1].split(",")[1])) == ck["episodes"]
    assert_one_row_per_step(run)
    kept = torch.load(run / "best_actor.pt", weights_only=True)
    assert kept["actor"] and kept["frames"] is not None
    summary = yaml.safe_load((run / "summary.yaml").read_text())
    assert summary["frames"] == frames and "test" in summary


def _kill_and_resume(args: list[str], moments: list[tuple[str, int]]) -> list[str]:
    logs = [_run_until(args, *moments[0])]
    for marker, nth in moments[1:]:
        logs.append(_run_until([*args, "--resume"], marker, nth))
    logs.append(_run_until([*args, "--resume"], None))
    return logs


def test_td3_killed_in_every_phase_finishes_right(tmp_path):
    run = tmp_path / "td3"
    args = [
        *("aegis.trainers.td3", "--scenario", "left_turn", "--method", "aegis"),
        *("--total-frames", "400", "--run-dir", str(run), *FAST),
        *("--replay_buffer.batch_size=8", "--collector.init_random_frames=100"),
        *("--optim.utd_ratio=0.2", "--checkpoint.every_frames=100", "--eval.every_frames=150"),
    ]
    moments = [
        ("warm-up:", 1),  # before the first checkpoint: the resume starts at frame 0
        ("phase done: checkpoint", 1),  # the warm-up's checkpoint, then the first updates
        ("phase: evaluation", 1),  # a periodic evaluation
        ("phase: checkpoint", 2),  # a checkpoint being written
        ("phase: final evaluation", 1),
        ("phase: test town", 1),
    ]
    logs = _kill_and_resume(args, moments)
    assert "holds no checkpoint yet; starting the run from frame 0" in logs[1]
    assert "running the final evaluation again" in logs[-1]
    # updates: one batch of 50 frames after the warm-up gives int(50 · 0.2) = 10, from the
    # batch that ends it (100 frames) to the last (400): 7 batches
    _check_finished(run, frames=400, updates=70)


def test_ppo_killed_in_every_phase_finishes_right(tmp_path):
    run = tmp_path / "ppo"
    args = [
        *("aegis.trainers.ppo", "--scenario", "dos2", "--method", "aegis"),
        *("--total-frames", "256", "--run-dir", str(run), *FAST),
        *("--collector.frames_per_batch=64", "--optim.epochs=1", "--optim.minibatch=32"),
        "--eval.every_frames=128",
    ]
    moments = [
        ("phase: update", 1),  # the first batch's updates, before any checkpoint
        ("phase: checkpoint", 1),  # the first checkpoint being written
        ("phase: update", 2),  # a later batch's updates
        ("phase: evaluation", 1),
        ("phase: final evaluation", 1),
        ("phase: test town", 1),
    ]
    _kill_and_resume(args, moments)
    _check_finished(run, frames=256, updates=8)  # 4 batches × 2 minibatches


def _spawned_workers(pid: int) -> list[int]:
    """The ParallelEnv worker processes among ``pid``'s children (spawned: their command
    line runs ``multiprocessing.spawn``; the resource tracker is another child)."""
    out = subprocess.run(["pgrep", "-P", str(pid)], capture_output=True, text=True).stdout
    kids = []
    for k in map(int, out.split()):
        try:
            cmd = Path(f"/proc/{k}/cmdline").read_bytes()
        except OSError:
            continue
        if b"multiprocessing.spawn" in cmd:
            kids.append(k)
    return kids


def test_ppo_stops_cleanly_when_a_collector_worker_dies_and_resumes(tmp_path):
    """Two env worker processes (``collector.workers=2``); one is SIGKILLed while the second
    batch is collected: the trainer stops within a minute with one line naming the worker and
    the last checkpoint (exit 3) — no hang — and ``--resume`` finishes the run."""
    run = tmp_path / "ppo_workers"
    args = [
        *("aegis.trainers.ppo", "--scenario", "dos2", "--method", "aegis"),
        *("--total-frames", "192", "--run-dir", str(run), *FAST),
        *("--collector.frames_per_batch=64", "--optim.epochs=1", "--optim.minibatch=32"),
        *("--eval.every_frames=1000", "--eval.test_town=false", "--collector.workers=2"),
    ]
    killed: list[int] = []

    def kill_a_worker(p, line: str) -> None:
        if "phase done: checkpoint" in line and not killed:
            workers = _spawned_workers(p.pid)
            assert len(workers) == 2, workers
            os.kill(workers[-1], signal.SIGKILL)  # during the second batch's collection
            killed.append(workers[-1])

    # the first batch's collection and update take ~30 s here
    rc, lines = _watched(args, kill_a_worker, timeout=300)
    log = "".join(lines)
    assert killed, log[-3000:]
    assert rc == 3, log[-3000:]
    errors = [ln for ln in lines if ln.startswith("ERROR")]
    assert len(errors) == 1, errors
    assert "collector worker" in errors[0] and "died" in errors[0], errors[0]
    assert f"frame 64 in {str(run / 'checkpoint.pt')!r}" in errors[0], errors[0]
    assert "Traceback" not in log, log[-3000:]
    _run_until([*args, "--resume"], None)
    ck = torch.load(run / "checkpoint.pt", weights_only=True)
    assert ck["frames"] == 192 and ck["updates"] == 6
    assert_one_row_per_step(run)
