"""Pieces shared by the trainers: CLI, run directory, loggers, atomic checkpoints, RNG state."""

from __future__ import annotations

import argparse
import fcntl
import logging
import os
import random
import shutil
import subprocess
import time
from pathlib import Path
from typing import Any

import numpy as np
import torch
import yaml
from torchrl.record.loggers import CSVLogger

from aegis.trainers.config import load_config

log = logging.getLogger(__name__)


def parse_cli(algo: str, argv: list[str] | None, description: str) -> tuple[dict, bool]:
    """``--scenario --method --seed --total-frames --run-dir --resume --config`` and
    ``--section.key=value`` overrides. Returns (resolved config, resume flag)."""
    p = argparse.ArgumentParser(
        description=description,
        epilog="Any config key: --section.key=value (e.g. --loss.alpha=0.1)",
    )
    p.add_argument("--scenario", default=None)
    p.add_argument("--method", default=None, help="aegis | vanilla | random | cam | bc")
    p.add_argument("--seed", type=int, default=None)
    p.add_argument("--total-frames", type=int, default=None)
    p.add_argument("--run-dir", default=None)
    p.add_argument(
        "--config", default=None, help="YAML file (default aegis/configs/{algo}_{scenario})"
    )
    p.add_argument("--resume", action="store_true", help="continue from run-dir's checkpoint")
    args, rest = p.parse_known_args(argv)
    overrides = []
    for item in rest:
        if not item.startswith("--") or "=" not in item:
            p.error(f"unrecognised argument {item!r}; config overrides look like --key=value")
        k, v = item[2:].split("=", 1)
        overrides.append((k.replace("-", "_") if "." not in k else k, v))
    for name, key in (
        ("method", "method"),
        ("seed", "seed"),
        ("total_frames", "total_frames"),
        ("run_dir", "run_dir"),
    ):
        val = getattr(args, name)
        if val is not None:
            overrides.append((key, str(val)))
    # a sweep agent names the scenario as a config key: it selects the scenario's YAML just
    # as --scenario does
    swept = [v for k, v in overrides if k == "env.scenario"]
    scenario = args.scenario
    if swept:
        if scenario is not None and swept[-1] != scenario:
            p.error(f"--scenario {scenario!r} and --env.scenario={swept[-1]!r} disagree")
        scenario = swept[-1]
    if args.resume and args.run_dir is None:
        p.error("--resume needs --run-dir")
    if args.resume and (Path(args.run_dir) / "config.yaml").exists():
        cfg = load_config(algo, path=Path(args.run_dir) / "config.yaml", overrides=overrides)
    else:
        try:
            cfg = load_config(algo, scenario=scenario, path=args.config, overrides=overrides)
        except ValueError as err:
            p.error(str(err))
    return cfg, args.resume


def git_hash() -> str:
    try:
        out = subprocess.run(
            ["git", "rev-parse", "HEAD"],
            capture_output=True,
            text=True,
            cwd=Path(__file__).resolve().parent,
            check=False,
            timeout=5,
        )
        dirty = subprocess.run(
            ["git", "status", "--porcelain"],
            capture_output=True,
            text=True,
            cwd=Path(__file__).resolve().parent,
            check=False,
            timeout=5,
        )
        h = out.stdout.strip() or "unknown"
        return h + ("-dirty" if dirty.stdout.strip() else "")
    except (OSError, subprocess.SubprocessError):
        return "unknown"


def make_run_dir(cfg: dict[str, Any], *, resume: bool = False) -> Path:
    """Create (or reopen, ``resume``) the run directory, lock it for this process and write
    the resolved config and git hash into it. A fresh run refuses a directory that already
    holds a checkpoint; a second trainer refuses a directory another process holds."""
    if cfg["run_dir"] is None:
        e = cfg["env"]
        stamp = time.strftime("%Y%m%d-%H%M%S")
        cfg["run_dir"] = str(
            Path("runs") / f"{e['scenario']}__{cfg['algo']}__{cfg['method']}__"
            f"{cfg['seed']}__{stamp}"
        )
    run = Path(cfg["run_dir"])
    run.mkdir(parents=True, exist_ok=True)
    lock_run_dir(run)
    if not resume and (run / "checkpoint.pt").exists():
        raise ValueError(
            f"run directory {str(run)!r} already holds a checkpoint: pass --resume to continue "
            "it, or choose another --run-dir"
        )
    atomic_write_text(run / "config.yaml", yaml.safe_dump(cfg, sort_keys=False))
    atomic_write_text(run / "git.txt", git_hash() + "\n")
    return run


_LOCKS: dict[Path, Any] = {}


def lock_run_dir(run: Path) -> None:
    """Hold an exclusive ``flock`` on ``run/.lock`` until this process exits (the kernel
    drops it when the process dies, so a killed run leaves no stale lock). Re-entrant within
    one process: a run resumed in the same process keeps its lock."""
    key = run.resolve()
    if key in _LOCKS:
        return
    fh = open(run / ".lock", "a+")  # held open for the life of the process
    try:
        fcntl.flock(fh, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except BlockingIOError:
        fh.seek(0)
        holder = fh.read().strip() or "unknown"
        fh.close()
        raise RuntimeError(
            f"run directory {str(run)!r} is in use by another trainer (pid {holder}); "
            "two trainers in one run directory would interleave their checkpoints and metrics"
        ) from None
    fh.seek(0)
    fh.truncate()
    fh.write(f"{os.getpid()}\n")
    fh.flush()
    _LOCKS[key] = fh


def atomic_write_text(path: Path, text: str) -> None:
    tmp = path.with_name(f".{path.name}.tmp")
    tmp.write_text(text)
    os.replace(tmp, path)


class Loggers:
    """TorchRL loggers (wandb — offline unless the user is logged in — and csv) together."""

    def __init__(self, cfg: dict[str, Any], run: Path) -> None:
        self.loggers = []
        lc = cfg["logger"]
        name = run.name
        if lc["csv"]:
            self.loggers.append(CSVLogger(exp_name="metrics", log_dir=str(run)))
        if lc["backend"] == "wandb":
            mode = lc["mode"]
            if mode == "auto":
                mode = os.environ.get("WANDB_MODE") or (
                    "online" if _wandb_logged_in() else "offline"
                )
            if mode != "disabled":
                from torchrl.record.loggers import WandbLogger

                wid_file = run / "wandb_id.txt"
                wid = wid_file.read_text().strip() if wid_file.exists() else None
                try:
                    wl = WandbLogger(
                        exp_name=name,
                        offline=mode == "offline",
                        save_dir=str(run),
                        project=lc["project"],
                        id=wid,
                        config=cfg,
                        resume="allow" if wid else None,
                    )
                    atomic_write_text(wid_file, wl.experiment.id + "\n")
                    self.loggers.append(wl)
                except Exception as err:  # a logger must never kill a run
                    log.warning("wandb logger unavailable (%s); logging to csv only", err)

    def log(self, metrics: dict[str, float], step: int) -> None:
        for lg in self.loggers:
            for k, v in metrics.items():
                lg.log_scalar(k, float(v), step=step)

    def close(self) -> None:
        for lg in self.loggers:
            exp = getattr(lg, "experiment", None)
            if exp is not None and hasattr(exp, "finish"):
                try:
                    exp.finish()
                except Exception:
                    pass


def _wandb_logged_in() -> bool:
    if os.environ.get("WANDB_API_KEY"):
        return True
    netrc = Path.home() / ".netrc"
    return netrc.exists() and "api.wandb.ai" in netrc.read_text(errors="ignore")


# --------------------------------------------------------------------------- checkpoints
def rng_state() -> dict[str, Any]:
    py = random.getstate()
    np_state = np.random.get_state()
    return {
        "torch": torch.get_rng_state(),
        "numpy": (np_state[0], torch.from_numpy(np_state[1].astype(np.int64)), *np_state[2:]),
        "python": (py[0], list(py[1]), py[2]),
    }


def set_rng_state(state: dict[str, Any]) -> None:
    torch.set_rng_state(state["torch"])
    n = state["numpy"]
    np.random.set_state((n[0], n[1].numpy().astype(np.uint32), *n[2:]))
    p = state["python"]
    random.setstate((p[0], tuple(p[1]), p[2]))


def trainable(module_params) -> list[torch.nn.Parameter]:
    """The parameters of a loss's functional ``*_network_params`` that an optimiser steps."""
    return [p for p in module_params.values(True, True) if p.requires_grad]


def seed_everything(seed: int) -> None:
    random.seed(seed)
    np.random.seed(seed % (2**32))
    torch.manual_seed(seed)


def save_checkpoint(run: Path, state: dict[str, Any], replay=None) -> Path:
    """Atomically write ``checkpoint.pt`` (and the replay buffer) into ``run``.

    The replay buffer is dumped to a fresh folder that is renamed into place before the
    checkpoint that refers to it, so a kill at any moment leaves a consistent pair.
    """
    ckpt = run / "checkpoint.pt"
    if replay is not None:
        tag = f"replay-{int(state['frames'])}"
        tmp = run / f".{tag}.tmp"
        shutil.rmtree(tmp, ignore_errors=True)
        replay.dumps(tmp)
        final = run / tag
        shutil.rmtree(final, ignore_errors=True)
        os.replace(tmp, final)
        state = {**state, "replay_dir": tag}
    tmp_ckpt = run / ".checkpoint.pt.tmp"
    torch.save(state, tmp_ckpt)
    os.replace(tmp_ckpt, ckpt)
    for old in run.glob("replay-*"):
        if replay is not None and old.name != state["replay_dir"]:
            shutil.rmtree(old, ignore_errors=True)
    return ckpt


def load_checkpoint(run: Path) -> dict[str, Any]:
    """Load ``run/checkpoint.pt`` with ``weights_only=True``; say which file and why on failure."""
    path = Path(run) / "checkpoint.pt"
    if not path.exists():
        raise FileNotFoundError(f"no checkpoint to resume from: {str(path)!r} does not exist")
    try:
        return torch.load(path, weights_only=True, map_location="cpu")
    except Exception as err:
        raise RuntimeError(f"checkpoint {str(path)!r} is corrupt or incompatible: {err}") from err


def _plain(x: Any) -> Any:
    if isinstance(x, dict):
        return {k: _plain(v) for k, v in x.items()}
    if isinstance(x, float | int | str | bool) or x is None:
        return x
    return float(x)


def run_main(algo: str, train, argv: list[str] | None, description: str) -> int:
    """Shared ``main``: CLI → ``train(cfg, resume=…)`` → ``summary.yaml`` in the run dir."""
    logging.basicConfig(level=logging.INFO, format="%(levelname)s %(name)s: %(message)s")
    cfg, resume = parse_cli(algo, argv, description)
    summary = train(cfg, resume=resume)
    log.info("done: %s", {k: v for k, v in summary.items() if k != "timers"})
    atomic_write_text(
        Path(summary["run_dir"]) / "summary.yaml", yaml.safe_dump(_plain(summary), sort_keys=False)
    )
    return 0
