"""The run directory: one trainer at a time holds it, and a fresh run never overwrites a
checkpoint it was not asked to resume."""

from __future__ import annotations

import fcntl
import subprocess
import sys

import pytest

from aegis.trainers.common import make_run_dir
from aegis.trainers.config import load_config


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
