"""The runs and evaluations a target needs, and their execution: worker processes on this
machine, or tasks on a Ray cluster (``ray_address``).

Every job is a command line (a trainer run, or ``python -m aegis.eval``) with the file it
leaves when it has finished. A finished job is skipped; a trainer run that was killed has a
checkpoint and is continued with ``--resume``, so a killed grid picks up where it stopped.
Jobs are independent processes because libsumo runs one simulation per process.
"""

from __future__ import annotations

import concurrent.futures
import dataclasses
import hashlib
import logging
import os
import subprocess
import sys
import time
from collections.abc import Sequence
from pathlib import Path

from aegis.eval.run import output_tag
from aegis.extras import MissingExtra

log = logging.getLogger(__name__)


@dataclasses.dataclass(frozen=True)
class RunSpec:
    """One training run: algorithm, scenario, method, seed, budget, config overrides
    (``section.key=value``) and the recipe (``reward``: from the reward alone;
    ``imitation``: from a scripted driver's labels beside RL), which is in its name."""

    algo: str
    scenario: str
    method: str
    seed: int
    total_frames: int
    overrides: tuple[str, ...] = ()
    recipe: str = "reward"

    @property
    def name(self) -> str:
        base = (
            f"{self.scenario}__{self.algo}__{self.method}__{self.recipe}__s{self.seed}__"
            f"{self.total_frames}"
        )
        if not self.overrides:
            return base
        return base + "__" + hashlib.sha1(" ".join(self.overrides).encode()).hexdigest()[:8]

    def run_dir(self, root: Path) -> Path:
        return Path(root) / "runs" / self.name

    def done(self, root: Path) -> bool:
        return (self.run_dir(root) / "summary.yaml").exists()

    def command(self, root: Path, *, threads: int = 1) -> list[str]:
        run = self.run_dir(root)
        cmd = [
            sys.executable,
            "-m",
            f"aegis.trainers.{self.algo}",
            "--scenario",
            self.scenario,
            "--recipe",
            self.recipe,
            "--method",
            self.method,
            "--seed",
            str(self.seed),
            "--total-frames",
            str(self.total_frames),
            "--run-dir",
            str(run),
            f"--threads={threads}",
            *(f"--{o}" for o in self.overrides),
        ]
        if (run / "checkpoint.pt").exists():
            cmd.append("--resume")
        return cmd


@dataclasses.dataclass(frozen=True)
class EvalSpec:
    """One evaluation of a run's kept actor (``python -m aegis.eval``)."""

    run: RunSpec
    town: str = "test"
    fixed_action: float | None = None
    corruption: float = 0.0
    episodes: int = 10

    @property
    def tag(self) -> str:
        return f"{output_tag(self.town, self.fixed_action, self.corruption)}-n{self.episodes}"

    def path(self, root: Path) -> Path:
        """Output path without suffix (``.json`` / ``.md`` are added)."""
        return self.run.run_dir(root) / "eval" / self.tag

    def done(self, root: Path) -> bool:
        return self.path(root).with_name(self.path(root).name + ".json").exists()

    def command(self, root: Path, *, threads: int = 1) -> list[str]:
        cmd = [
            sys.executable,
            "-m",
            "aegis.eval",
            str(self.run.run_dir(root)),
            "--town",
            self.town,
            "--episodes",
            str(self.episodes),
            "--out",
            str(self.path(root)),
        ]
        if self.fixed_action is not None:
            cmd += ["--fixed-action", str(self.fixed_action)]
        if self.corruption:
            cmd += ["--corruption", str(self.corruption)]
        return cmd


Job = RunSpec | EvalSpec


def _env(threads: int) -> dict[str, str]:
    return {
        **os.environ,
        "OMP_NUM_THREADS": str(threads),
        "WANDB_MODE": os.environ.get("WANDB_MODE", "offline"),
        "RL_WARNINGS": "False",
    }


def run_command(cmd: Sequence[str], log_path: str, threads: int) -> tuple[int, float]:
    """Run one job's command, its output to ``log_path``; ``(return code, seconds)``."""
    Path(log_path).parent.mkdir(parents=True, exist_ok=True)
    t0 = time.perf_counter()
    with open(log_path, "w") as f:
        rc = subprocess.run(list(cmd), stdout=f, stderr=subprocess.STDOUT, env=_env(threads))
    return rc.returncode, time.perf_counter() - t0


def execute(
    jobs: Sequence[Job],
    root: Path,
    *,
    workers: int = 2,
    threads: int = 1,
    ray_address: str | None = None,
) -> dict[str, float]:
    """Run the unfinished ``jobs`` (``workers`` at a time here, or as Ray tasks of
    ``threads`` CPUs each); returns ``{job name: seconds}`` of what ran. Raises with the
    log file's path when a job fails."""
    todo = [j for j in dict.fromkeys(jobs) if not j.done(root)]
    log.info(
        "%d of %d jobs to run (%d finished before)", len(todo), len(jobs), len(jobs) - len(todo)
    )
    if not todo:
        return {}
    logs = Path(root) / "logs"
    args = [(j.command(root, threads=threads), str(logs / f"{_job_name(j)}.log")) for j in todo]
    if ray_address is not None:
        results = _execute_ray(args, ray_address, threads)
    else:
        with concurrent.futures.ThreadPoolExecutor(max(1, workers)) as pool:
            futures = [pool.submit(run_command, cmd, lp, threads) for cmd, lp in args]
            results = [f.result() for f in futures]
    seconds = {}
    for job, (_, lp), (rc, sec) in zip(todo, args, results, strict=True):
        if rc != 0:
            raise RuntimeError(f"job {_job_name(job)} failed (exit {rc}); see {lp}")
        seconds[_job_name(job)] = sec
    return seconds


def _job_name(job: Job) -> str:
    return job.run.name + "__eval-" + job.tag if isinstance(job, EvalSpec) else job.name


def _execute_ray(args, address: str, threads: int) -> list[tuple[int, float]]:
    """The jobs as Ray tasks (``address`` ``"local"`` starts a local instance). On a cluster
    ``root`` must be a path every node sees (a shared file system)."""
    try:
        import ray
    except ImportError as err:
        raise MissingExtra("repro", "--ray-address needs Ray") from err
    started = not ray.is_initialized()
    if started:
        if address == "local":
            ray.init(num_cpus=os.cpu_count(), include_dashboard=False, log_to_driver=False)
        else:
            ray.init(address=address, log_to_driver=False)
    try:
        task = ray.remote(num_cpus=threads)(run_command)
        return ray.get([task.remote(cmd, lp, threads) for cmd, lp in args])
    finally:
        if started:
            ray.shutdown()
