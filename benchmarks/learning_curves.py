"""Evidence that the trainers learn: success vs decisions in the train town, with wall-clock.

    python benchmarks/learning_curves.py --scenarios left_turn car_following \\
        --methods aegis vanilla --seeds 0 1 2 --frames 8000 [--parallel 2] [--extra --k=v …]
    python benchmarks/learning_curves.py --algo ppo --scenarios dos1 dos2 dos3 dos4 --frames 8192

Each run is a real ``aegis.trainers.td3`` / ``ppo`` process (one torch thread; ``--parallel``
runs at once); the script reads the runs' csv metrics and prints eval success per evaluated
decision count, the final train-town success, the kept actor's unseen-test-town success
(``summary.yaml``) and wall-clock per run, and the mean ± std over seeds. Runs that exist are
reused (``--resume`` continues them).
"""

from __future__ import annotations

import argparse
import csv
import itertools
import os
import statistics
import subprocess
import sys
import time
from pathlib import Path

import yaml


def _csv(run: Path, name: str) -> list[tuple[int, float]]:
    f = run / "metrics" / "scalars" / f"{name}.csv"
    if not f.exists():
        return []
    with f.open() as fh:
        return [(int(float(r[0])), float(r[1])) for r in csv.reader(fh) if r]


def _test_success(run: Path) -> float:
    f = run / "summary.yaml"
    if not f.exists():
        return float("nan")
    test = (yaml.safe_load(f.read_text()) or {}).get("test") or {}
    return float(test.get("success", float("nan")))


def launch(
    algo: str, scenario: str, method: str, seed: int, frames: int, root: Path, extra: list[str]
) -> subprocess.Popen:
    run = root / f"{scenario}__{method}__{seed}"
    args = [
        sys.executable,
        "-m",
        f"aegis.trainers.{algo}",
        "--scenario",
        scenario,
        "--method",
        method,
        "--seed",
        str(seed),
        "--total-frames",
        str(frames),
        "--run-dir",
        str(run),
        "--threads=1",
        *extra,
    ]
    if (run / "checkpoint.pt").exists():
        args.append("--resume")
    log = (root / f"{run.name}.log").open("a")
    env = {**os.environ, "RL_WARNINGS": "False"}
    return subprocess.Popen(args, stdout=log, stderr=subprocess.STDOUT, env=env)


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--algo", choices=["td3", "ppo"], default="td3")
    p.add_argument("--scenarios", nargs="+", default=["left_turn", "car_following"])
    p.add_argument("--methods", nargs="+", default=["aegis", "vanilla"])
    p.add_argument("--seeds", nargs="+", type=int, default=[0, 1, 2])
    p.add_argument("--frames", type=int, default=40_000)
    p.add_argument("--parallel", type=int, default=2)
    p.add_argument("--root", type=Path, default=Path("runs/learning_curves"))
    p.add_argument(
        "--extra",
        nargs=argparse.REMAINDER,
        default=[],
        help="further --key=value overrides for every run",
    )
    args = p.parse_args()
    args.root.mkdir(parents=True, exist_ok=True)
    jobs = list(itertools.product(args.scenarios, args.methods, args.seeds))
    running: list[tuple[subprocess.Popen, tuple, float]] = []
    wall: dict[tuple, float] = {}
    while jobs or running:
        while jobs and len(running) < args.parallel:
            job = jobs.pop(0)
            proc = launch(args.algo, *job, args.frames, args.root, args.extra)
            running.append((proc, job, time.time()))
        for proc, job, t0 in list(running):
            if proc.poll() is not None:
                wall[job] = time.time() - t0
                running.remove((proc, job, t0))
        time.sleep(5)
    print(f"\n{'run':28s} {'frames':>7s} {'wall [min]':>10s} {'test':>5s}  eval success by frames")
    finals: dict[tuple, list[float]] = {}
    for sc, me, se in itertools.product(args.scenarios, args.methods, args.seeds):
        run = args.root / f"{sc}__{me}__{se}"
        ev = _csv(run, "eval/success")
        curve = " ".join(f"{f // 1000}k:{v:.2f}" for f, v in ev)
        last = ev[-1][1] if ev else float("nan")
        finals.setdefault((sc, me), []).append(last)
        print(
            f"{run.name:28s} {ev[-1][0] if ev else 0:7d} "
            f"{wall.get((sc, me, se), float('nan')) / 60:10.1f} {_test_success(run):5.2f}  {curve}"
        )
    print("\nfinal train-town eval success, mean ± std over seeds")
    for (sc, me), v in finals.items():
        sd = statistics.stdev(v) if len(v) > 1 else 0.0
        print(f"  {sc:15s} {me:8s} {statistics.mean(v):.2f} ± {sd:.2f}  (n={len(v)})")


if __name__ == "__main__":
    main()
