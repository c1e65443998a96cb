"""The run directory: one trainer at a time holds it, a fresh run never overwrites a
checkpoint it was not asked to resume, a resumed run keeps its identity, and its files
survive a kill or a full disk."""

from __future__ import annotations

import errno
import fcntl
import json
import subprocess
import sys
from pathlib import Path

import pytest
import torch
import yaml

from aegis.config import DEFAULTS, PRE_KEY_VALUES, flat_defaults, load_config
from aegis.trainers.common import (
    CheckpointClock,
    RunDirError,
    load_checkpoint,
    make_run_dir,
    purge_csv,
    resumed_config,
    save_checkpoint,
)

KEYS_AT_RECIPES = Path(__file__).resolve().parents[1] / "data" / "config_keys_at_recipes.json"


def _cfg(run) -> dict:
    cfg = load_config("td3", scenario="left_turn")
    cfg["run_dir"] = str(run)
    return cfg


def test_a_second_process_is_refused_while_the_first_holds_the_run_dir(tmp_path):
    run = tmp_path / "run"
    run.mkdir()
    # another process takes the lock the way a trainer does and keeps it until told to stop
    holder = subprocess.Popen(
        [
            sys.executable,
            "-c",
            "import fcntl, os, sys; f = open(sys.argv[1], 'a+'); "
            "fcntl.flock(f, fcntl.LOCK_EX); f.write(f'{os.getpid()}\\n'); f.flush(); "
            "print('held', flush=True); sys.stdin.read()",
            str(run / ".lock"),
        ],
        stdin=subprocess.PIPE,
        stdout=subprocess.PIPE,
        text=True,
    )
    try:
        assert holder.stdout.readline().strip() == "held"
        with pytest.raises(RuntimeError, match=rf"in use by another trainer \(pid {holder.pid}\)"):
            make_run_dir(_cfg(run))
        assert not (run / "config.yaml").exists()  # refused before it wrote anything
    finally:
        holder.communicate("")
    # the holder has exited: the kernel dropped its lock, so no stale lock is left behind
    assert make_run_dir(_cfg(run)) == run
    with open(run / ".lock") as f:  # this process now holds it
        with pytest.raises(BlockingIOError):
            fcntl.flock(f, fcntl.LOCK_EX | fcntl.LOCK_NB)
    assert make_run_dir(_cfg(run), resume=True) == run  # re-entrant within one process


def test_a_fresh_run_refuses_a_directory_with_a_checkpoint(tmp_path):
    run = tmp_path / "old"
    run.mkdir()
    (run / "checkpoint.pt").write_bytes(b"earlier run")
    with pytest.raises(ValueError, match="already holds a checkpoint: pass --resume"):
        make_run_dir(_cfg(run))
    assert (run / "checkpoint.pt").read_bytes() == b"earlier run"
    assert make_run_dir(_cfg(run), resume=True) == run


def _stored(run, **changes) -> None:
    cfg = _cfg(run)
    cfg.update(changes)
    run.mkdir(parents=True, exist_ok=True)
    (run / "config.yaml").write_text(yaml.safe_dump(cfg, sort_keys=False))


def test_resume_takes_a_new_budget_and_refuses_another_run(tmp_path):
    run = tmp_path / "r"
    _stored(run, total_frames=400)
    cfg = resumed_config("td3", run, [("total_frames", "800"), ("eval.every_frames", "100")])
    assert cfg["total_frames"] == 800 and cfg["eval"]["every_frames"] == 100
    assert cfg["method"] == "aegis"
    with pytest.raises(
        RunDirError, match="with method='vanilla': its checkpoint has method='aegis'"
    ):
        resumed_config("td3", run, [("method", "vanilla")])
    with pytest.raises(RunDirError, match="as scenario 'dos1': its checkpoint is 'left_turn'"):
        resumed_config("td3", run, [], scenario="dos1")
    with pytest.raises(RunDirError, match="network="):
        resumed_config("td3", run, [("network.hidden", "32")])
    # a config.yaml cut short by a kill is not a resolved config: refused, not defaulted
    text = (run / "config.yaml").read_text()
    (run / "config.yaml").write_text(text[: text.index("optim:")])
    with pytest.raises(RunDirError, match=r"config.yaml' is incomplete \(no optim"):
        resumed_config("td3", run, [])


def test_every_key_added_since_the_recipes_says_what_a_run_before_it_did():
    """Today's config keys are those of the recipes' first commit (frozen in
    tests/data/config_keys_at_recipes.json) plus PRE_KEY_VALUES: a new key must say what a
    run made before it did, or its runs would be refused as truncated when resumed."""
    frozen = json.loads(KEYS_AT_RECIPES.read_text())
    for algo in DEFAULTS:
        added = sorted(set(flat_defaults(algo)) - set(frozen[algo]))
        assert added == sorted(PRE_KEY_VALUES[algo]), algo


@pytest.mark.parametrize("algo, key", [(a, k) for a, keys in PRE_KEY_VALUES.items() for k in keys])
def test_a_run_from_before_a_key_resumes_and_evaluates_as_it_ran(tmp_path, algo, key):
    from aegis.eval.run import load_config as load_run_config

    run = tmp_path / "old"
    run.mkdir()
    cfg = load_config(algo, overrides=[("run_dir", str(run))])
    *sections, last = key.split(".")
    node = cfg
    for part in sections:
        node = node[part]
    del node[last]
    (run / "config.yaml").write_text(yaml.safe_dump(cfg, sort_keys=False))
    for got in (resumed_config(algo, run, []), load_run_config(run)):
        node = got
        for part in sections:
            node = node[part]
        assert node[last] == PRE_KEY_VALUES[algo][key]


def test_a_run_from_before_the_recipes_is_refused_with_its_reason(tmp_path):
    run = tmp_path / "older"
    _stored(run)
    old = yaml.safe_load((run / "config.yaml").read_text())
    del old["recipe"], old["network"]["critic"]
    (run / "config.yaml").write_text(yaml.safe_dump(old, sort_keys=False))
    with pytest.raises(RunDirError, match="predates the two recipes"):
        resumed_config("td3", run, [])


def test_purge_csv_keeps_one_row_per_step_up_to_the_checkpoint(tmp_path):
    f = tmp_path / "train" / "success.csv"
    f.parent.mkdir()
    f.write_text("50,0.0\n100,0.5\n150,0.25\n200,1.0\n25")  # the last row cut by a kill
    (tmp_path / "loss.csv").write_text("50,1.0\n")
    assert purge_csv(tmp_path, after=100) == 3
    assert f.read_text() == "50,0.0\n100,0.5\n"
    assert (tmp_path / "loss.csv").read_text() == "50,1.0\n"


class _Dump:
    def __init__(self, fail: bool) -> None:
        self.fail = fail

    def dumps(self, path) -> None:
        path.mkdir()
        (path / "part").write_bytes(b"x" * 10)
        if self.fail:
            raise OSError(errno.ENOSPC, "No space left on device")


def test_a_failed_checkpoint_write_leaves_the_previous_one(tmp_path, caplog):
    assert save_checkpoint(tmp_path, {"frames": 100, "w": torch.ones(2)}, _Dump(False))
    assert save_checkpoint(tmp_path, {"frames": 200, "w": torch.zeros(2)}, _Dump(True)) is None
    assert "not written (" in caplog.text and "previous checkpoint is intact" in caplog.text
    ck = load_checkpoint(tmp_path)
    assert ck["frames"] == 100 and ck["replay_dir"] == "replay-100"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["checkpoint.pt", "replay-100"]
    # the same frame count twice (a phase's checkpoint and the cadence's): the folder the
    # checkpoint on disk refers to is never removed before the new one is in place
    assert save_checkpoint(tmp_path, {"frames": 100, "w": torch.ones(2)}, _Dump(False))
    ck = load_checkpoint(tmp_path)
    assert (tmp_path / ck["replay_dir"]).is_dir() and len(list(tmp_path.glob("replay-*"))) == 1
    (tmp_path / "checkpoint.pt").write_bytes(b"\x80\x02cut short")
    with pytest.raises(RunDirError, match=r"checkpoint '.*checkpoint.pt' is damaged"):
        load_checkpoint(tmp_path)


def test_checkpoint_clock_frames_or_minutes(monkeypatch):
    now = [0.0]
    monkeypatch.setattr("aegis.trainers.common.time.monotonic", lambda: now[0])
    c = CheckpointClock(every_frames=500, every_minutes=2.0, frames=700)
    assert not c.due(999) and c.due(1000)
    now[0] = 119.0
    assert not c.due(800)
    now[0] = 121.0
    assert c.due(800)  # two minutes since the last one, whatever the frames
    c.saved(800)
    assert not c.due(999) and c.due(1000)
    with pytest.raises(ValueError, match="every_minutes must be > 0"):
        CheckpointClock(every_frames=10, every_minutes=0)


def test_a_dead_collector_worker_is_one_line_naming_it_and_the_last_checkpoint(tmp_path):
    from types import SimpleNamespace

    from aegis.trainers.common import WorkerDied
    from aegis.trainers.loop import watch_workers

    def collector(err):
        yield "batch"
        raise err

    progress = SimpleNamespace(saved_at=64)
    it = watch_workers(
        collector(RuntimeError("Cannot proceed, worker 1 dead.")), run=tmp_path, progress=progress
    )
    assert next(it) == "batch"
    with pytest.raises(WorkerDied, match=r"worker 1 died.*frame 64 in .*checkpoint\.pt"):
        next(it)
    progress.saved_at = None
    it = watch_workers(
        collector(RuntimeError("Cannot proceed, worker 0 dead.")), run=tmp_path, progress=progress
    )
    next(it)
    with pytest.raises(WorkerDied, match=r"worker 0 died.*last checkpoint: none yet"):
        next(it)
    it = watch_workers(
        collector(RuntimeError("At least one process failed: worker 1 (exit code -9). Check")),
        run=tmp_path,
        progress=progress,
    )
    next(it)
    with pytest.raises(WorkerDied, match=r"worker 1 died.*exit code -9"):
        next(it)
    other = watch_workers(
        collector(RuntimeError("shape mismatch")), run=tmp_path, progress=progress
    )
    next(other)
    with pytest.raises(RuntimeError, match="shape mismatch"):
        next(other)
