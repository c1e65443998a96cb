"""Hours of training: does a run's memory, file count or disk use grow?

    python benchmarks/soak.py [--minutes 60] [--every 5] [--scenario left_turn] [--algo td3]
        [-- TRAINER OVERRIDES, e.g. --threads=1]

Starts a training run (the shipped recipe, a budget it will not reach) in a fresh run
directory and, every ``--every`` minutes, prints the trainer's resident memory (RSS, with its
worker processes), its open file descriptors and the run directory's size on disk; after
``--minutes`` it stops the run and prints the RSS growth after the first 10 minutes (the
least-squares slope [MB/h] and the change from the 10-minute sample to the last one).
"""

from __future__ import annotations

import argparse
import logging
import os
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

log = logging.getLogger("soak")


def _children(pid: int) -> list[int]:
    try:
        out = subprocess.run(["pgrep", "-P", str(pid)], capture_output=True, text=True).stdout
    except OSError:
        return []
    kids = [int(x) for x in out.split()]
    return kids + [g for k in kids for g in _children(k)]


def rss_mb(pid: int) -> float:
    """Resident memory of ``pid`` and its descendants [MB]."""
    total = 0
    for p in (pid, *_children(pid)):
        try:
            for line in Path(f"/proc/{p}/status").read_text().splitlines():
                if line.startswith("VmRSS:"):
                    total += int(line.split()[1])
        except OSError:
            pass
    return total / 1024


def open_files(pid: int) -> int:
    try:
        return len(os.listdir(f"/proc/{pid}/fd"))
    except OSError:
        return -1


def disk_mb(path: Path) -> float:
    return sum(f.stat().st_size for f in path.rglob("*") if f.is_file()) / 2**20


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--minutes", type=float, default=60.0)
    p.add_argument("--every", type=float, default=5.0, help="minutes between samples")
    p.add_argument("--algo", default="td3", choices=("td3", "ppo"))
    p.add_argument("--scenario", default="left_turn")
    p.add_argument("--run-dir", type=Path, default=None)
    p.add_argument("overrides", nargs="*", help="passed to the trainer (after --)")
    args = p.parse_args(argv)
    logging.basicConfig(level=logging.INFO, format="%(message)s")
    run = args.run_dir or Path(tempfile.mkdtemp(prefix="soak-")) / "run"
    cmd = [
        sys.executable,
        "-m",
        f"aegis.trainers.{args.algo}",
        *("--scenario", args.scenario, "--total-frames", "100000000", "--run-dir", str(run)),
        "--logger.backend=none",
        *args.overrides,
    ]
    env = {**os.environ, "WANDB_MODE": "disabled", "RL_WARNINGS": "False"}
    proc = subprocess.Popen(
        cmd, env=env, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, start_new_session=True
    )
    t0, rows = time.monotonic(), []
    log.info("| minutes | RSS [MB] | open files | run dir [MB] |\n|---|---|---|---|")
    try:
        while True:
            time.sleep(min(60 * args.every, max(0.0, 60 * args.minutes - (time.monotonic() - t0))))
            if proc.poll() is not None:
                raise SystemExit(f"the run stopped early (exit {proc.returncode}); see {run}")
            m = (time.monotonic() - t0) / 60
            rows.append((m, rss_mb(proc.pid), open_files(proc.pid), disk_mb(run)))
            log.info("| %.1f | %.0f | %d | %.0f |", *rows[-1])
            if m >= args.minutes - 1e-6:
                break
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
    late = [r for r in rows if r[0] >= 10.0]
    if len(late) >= 2:
        t, rss = np.array([r[0] for r in late]), np.array([r[1] for r in late])
        slope = float(np.polyfit(t / 60, rss, 1)[0])
        growth = 100 * (rss[-1] - rss[0]) / rss[0]
        log.info(
            "RSS after the first 10 min: %.0f → %.0f MB (%+.1f %%), slope %+.1f MB/h",
            rss[0],
            rss[-1],
            growth,
            slope,
        )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
