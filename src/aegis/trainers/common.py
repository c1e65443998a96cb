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

from aegis.config import PRE_KEY_VALUES, load_config

log = logging.getLogger(__name__)

#: config keys a resumed run must keep: changing one would make another run of the checkpoint
#: (``network`` and ``env.frames``: another architecture, whose weights do not load)
RESUME_FIXED = ("algo", "recipe", "method", "seed", "env.scenario", "env.frames", "network")


class RunDirError(RuntimeError):
    """A run directory's file is missing, damaged, or refuses the requested run; the message
    is one line naming the file (the CLI prints it and exits with status 2)."""


class WorkerDied(RuntimeError):
    """A collector's env worker process died; the message is one line naming the worker and
    the run's last checkpoint (the CLI prints it and exits with status 3)."""


def _get(cfg: dict, dotted: str) -> Any:
    for part in dotted.split("."):
        cfg = cfg[part]
    return cfg


def parse_cli(algo: str, argv: list[str] | None, description: str) -> tuple[dict, bool]:
    """``--scenario --method --seed --total-frames --run-dir --resume --config`` and
    ``--section.key=value`` overrides. Returns (resolved config, resume flag)."""
    p = argparse.ArgumentParser(
        description=description,
        epilog="Any config key: --section.key=value (e.g. --loss.alpha=0.1)",
    )
    p.add_argument("--scenario", default=None)
    p.add_argument(
        "--recipe",
        default=None,
        help="reward (default: from the reward alone) | imitation (a scripted driver's labels)",
    )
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
    scenario = _selector(p, overrides, "env.scenario", "--scenario", args.scenario)
    recipe = _selector(p, overrides, "recipe", "--recipe", args.recipe)
    if args.resume and args.run_dir is None:
        p.error("--resume needs --run-dir")
    try:
        if args.resume and (Path(args.run_dir) / "config.yaml").exists():
            cfg = resumed_config(algo, Path(args.run_dir), overrides, scenario=scenario)
        else:
            cfg = load_config(
                algo, scenario=scenario, path=args.config, overrides=overrides, recipe=recipe
            )
    except (ValueError, RunDirError) as err:
        p.error(str(err))
    return cfg, args.resume


def _selector(p, overrides: list[tuple[str, str]], key: str, flag: str, given: str | None):
    """A value that selects the YAML (scenario, recipe): a sweep agent names it as a config
    key (``--key=value``), which selects the YAML just as the flag does."""
    swept = [v for k, v in overrides if k == key]
    if swept:
        if given is not None and swept[-1] != given:
            p.error(f"{flag} {given!r} and --{key}={swept[-1]!r} disagree")
        return swept[-1]
    return given


def resumed_config(
    algo: str, run: Path, overrides: list[tuple[str, str]], *, scenario: str | None = None
) -> dict[str, Any]:
    """The run's stored ``config.yaml`` with ``overrides`` applied (a longer or shorter
    ``total_frames``, a new evaluation cadence …). Refused, with both values named: an
    override of a :data:`RESUME_FIXED` key, a ``scenario`` other than the stored one, and a
    stored config that is not a whole resolved config (a truncated file)."""
    path = run / "config.yaml"
    stored = load_config(algo, path=path, stored=True)
    raw = stored_raw(path)
    missing = _missing_keys(raw, stored)
    older = [k for k in missing if k in PRE_KEY_VALUES[algo]]
    if older:
        log.info("%s predates %s: resuming as the run did before them", path, ", ".join(older))
    missing = [k for k in missing if k not in PRE_KEY_VALUES[algo]]
    sections = [k for k in stored if k != "recipe"]
    if "recipe" in missing and all(k in raw for k in sections):
        raise RunDirError(
            f"{str(path)!r} predates the two recipes (no recipe; aegis before 2026-12-18): "
            "resume it with the aegis version that made it"
        )
    if missing:
        raise RunDirError(
            f"{str(path)!r} is incomplete (no {', '.join(missing[:5])}): truncated? "
            "it cannot be resumed"
        )
    cfg = load_config(algo, path=path, overrides=overrides, stored=True)
    if scenario is not None and scenario != stored["env"]["scenario"]:
        raise RunDirError(
            f"cannot resume {str(run)!r} as scenario {scenario!r}: its checkpoint is "
            f"{stored['env']['scenario']!r}"
        )
    for key in RESUME_FIXED:
        if _get(cfg, key) != _get(stored, key):
            raise RunDirError(
                f"cannot resume {str(run)!r} with {key}={_get(cfg, key)!r}: its checkpoint "
                f"has {key}={_get(stored, key)!r}"
            )
    return cfg


def stored_raw(path: Path) -> dict[str, Any]:
    return yaml.safe_load(path.read_text()) or {}


def _missing_keys(raw: dict, full: dict, prefix: str = "") -> list[str]:
    """Keys of the resolved config ``full`` that the file's mapping ``raw`` lacks."""
    out = []
    for k, v in full.items():
        if k not in raw:
            out.append(prefix + k)
        elif isinstance(v, dict) and isinstance(raw[k], dict) and k != "scenario_config":
            out.extend(_missing_keys(raw[k], v, f"{prefix}{k}."))
    return out


def _git(*args: str) -> str:
    """``git args`` in this file's checkout; its stdout."""
    out = subprocess.run(
        ["git", *args],
        capture_output=True,
        text=True,
        cwd=Path(__file__).resolve().parent,
        check=False,
        timeout=5,
    )
    return out.stdout.strip()


def git_hash() -> str:
    """The checkout's commit, ``-dirty`` if it has uncommitted changes; ``unknown`` outside
    a git checkout (an installed wheel)."""
    try:
        h = _git("rev-parse", "HEAD") or "unknown"
        return h + ("-dirty" if _git("status", "--porcelain") else "")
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


#: metric groups the final phase logs at the run's last frame (``eval/`` there only: the
#: periodic evaluation skips the last batch, whose evaluation is the final one)
FINAL_GROUPS = ("eval", "test")


class CheckpointClock:
    """When the next checkpoint is due: every ``every_frames`` collected frames and every
    ``every_minutes`` of wall-clock time, whichever comes first.

    Args:
        every_frames: frame cadence.
        every_minutes: wall-clock cadence [min]; None = frames only.
        frames: frames done when the clock starts (a resumed run's).
    """

    def __init__(
        self,
        *,
        every_frames: int,
        every_minutes: float | None = 10.0,
        frames: int = 0,
    ) -> None:
        if every_frames <= 0:
            raise ValueError(f"checkpoint.every_frames must be > 0, got {every_frames!r}")
        if every_minutes is not None and every_minutes <= 0:
            raise ValueError(f"checkpoint.every_minutes must be > 0, got {every_minutes!r}")
        self.every_frames, self.every_s = int(every_frames), every_minutes
        self.saved(frames)

    def saved(self, frames: int) -> None:
        """A checkpoint at ``frames`` was just written (or the run starts there)."""
        self.next_frames = (frames // self.every_frames + 1) * self.every_frames
        self.t_last = time.monotonic()

    def due(self, frames: int) -> bool:
        late = self.every_s is not None and time.monotonic() - self.t_last >= 60 * self.every_s
        return frames >= self.next_frames or late


class Loggers:
    """TorchRL loggers (wandb — offline unless the user is logged in — and csv) together.

    Args:
        run: the run directory (csv under ``metrics/``, wandb files, ``wandb_id.txt``).
        backend: ``wandb`` or ``none`` (csv only, if ``csv``).
        project: the wandb project.
        mode: ``auto`` ($WANDB_MODE, else online if logged in, else offline), ``online``,
            ``offline`` or ``disabled``.
        csv: also write every scalar as csv.
        record: the resolved config, recorded with the wandb run.
        resumed_at: the frame count of the checkpoint a run resumes from. The csv rows a
            killed run wrote after it are dropped first (they are logged again, with the
            values the resumed run computes: TensorBoard's ``purge_step``), so every step
            has one row. wandb keeps its history: its rows after the checkpoint are the
            killed run's.
        final_again: the run redoes its final phase: its ``eval/`` and ``test/`` rows at
            the last frame go too.
    """

    def __init__(
        self,
        run: Path,
        *,
        backend: str,
        project: str,
        mode: str,
        csv: bool,
        record: dict[str, Any],
        resumed_at: int | None = None,
        final_again: bool = False,
    ) -> None:
        self.loggers = []
        name = run.name
        scalars = run / "metrics" / "scalars"
        if resumed_at is not None:
            purge_csv(scalars, after=resumed_at)
            if final_again:  # the final evaluation is logged at the last frame: drop its rows
                for group in FINAL_GROUPS:
                    purge_csv(scalars / group, after=resumed_at - 1)
        if csv:
            self.loggers.append(CSVLogger(exp_name="metrics", log_dir=str(run)))
        if backend == "wandb":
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
                        project=project,
                        id=wid,
                        config=record,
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


def purge_csv(folder: Path, *, after: int) -> int:
    """Drop the rows of every ``step,value`` csv under ``folder`` whose step is > ``after``,
    and rows a kill cut short (each file rewritten atomically); returns the rows dropped."""

    def kept(row: str) -> bool:
        try:
            step, value = row.split(",")
            float(value)
            return int(float(step)) <= after
        except ValueError:
            return False

    dropped = 0
    for f in sorted(Path(folder).rglob("*.csv")):
        rows = f.read_text().splitlines()
        keep = [r for r in rows if kept(r)]
        if len(keep) != len(rows):
            dropped += len(rows) - len(keep)
            atomic_write_text(f, "".join(r + "\n" for r in keep))
    if dropped:
        log.info("resume: dropped %d csv rows logged after frame %d", dropped, after)
    return dropped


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


def save_checkpoint(run: Path, state: dict[str, Any], replay=None) -> Path | None:
    """Atomically write ``checkpoint.pt`` (and the replay buffer) into ``run``.

    The replay buffer is dumped to a fresh folder that is renamed into place before the
    checkpoint that refers to it, so a kill at any moment leaves a consistent pair. A write
    that fails (no space left, no permission) removes its partial files, leaves the previous
    pair as it was, logs so and returns None; training goes on and the next checkpoint
    tries again.
    """
    ckpt = run / "checkpoint.pt"
    tag = f"replay-{int(state['frames'])}" if replay is not None else None
    tmp_ckpt = run / ".checkpoint.pt.tmp"
    try:
        if replay is not None:
            tmp = run / f".{tag}.tmp"
            shutil.rmtree(tmp, ignore_errors=True)
            replay.dumps(tmp)
            if (run / tag).exists():  # the previous checkpoint's (same frames): keep it whole
                tag = f"{tag}-{time.time_ns()}"
            state = {**state, "replay_dir": tag}
            os.replace(tmp, run / tag)
        torch.save(state, tmp_ckpt)
        os.replace(tmp_ckpt, ckpt)
    except OSError as err:
        for junk in (tmp_ckpt, *run.glob(".replay-*.tmp")):
            shutil.rmtree(junk, ignore_errors=True) if junk.is_dir() else junk.unlink(True)
        if tag is not None and state.get("replay_dir") == tag:  # ours, not yet referred to
            shutil.rmtree(run / tag, ignore_errors=True)
        log.error(
            "checkpoint at %d frames not written (%s); the previous checkpoint is intact",
            int(state["frames"]),
            err,
        )
        return None
    for old in run.glob("replay-*"):
        if replay is not None and old.name != state["replay_dir"]:
            shutil.rmtree(old, ignore_errors=True)
    return ckpt


def load_checkpoint(run: Path) -> dict[str, Any]:
    """Load ``run/checkpoint.pt`` with ``weights_only=True``; a missing or damaged file is a
    :class:`RunDirError` naming it."""
    path = Path(run) / "checkpoint.pt"
    if not path.exists():
        raise RunDirError(f"no checkpoint to resume from: {str(path)!r} does not exist")
    try:
        return torch.load(path, weights_only=True, map_location="cpu")
    except Exception as err:
        raise RunDirError(f"checkpoint {str(path)!r} is damaged or incompatible: {err}") from err


def resume_checkpoint(run: Path, resume: bool) -> dict[str, Any] | None:
    """The checkpoint ``--resume`` continues from; None for a fresh run — also when
    ``run`` holds no checkpoint yet (killed before its first one), which is logged."""
    if not resume:
        return None
    if not (Path(run) / "checkpoint.pt").exists():
        log.warning("--resume: %s holds no checkpoint yet; starting the run from frame 0", run)
        return None
    return load_checkpoint(run)


def restored(what: str, load, *args) -> None:
    """Call ``load(*args)`` (a module's ``load_state_dict``, a buffer's ``loads``) and turn a
    failure into a :class:`RunDirError` naming ``what``."""
    try:
        load(*args)
    except Exception as err:
        raise RunDirError(f"cannot restore {what} from the checkpoint: {err}") from err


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
    try:
        summary = train(cfg, resume=resume)
    except RunDirError as err:
        log.error("%s", err)
        return 2
    except WorkerDied as err:
        log.error("%s", err)
        return 3
    log.info("done: %s", {k: v for k, v in summary.items() if k != "timers"})
    atomic_write_text(
        Path(summary["run_dir"]) / "summary.yaml", yaml.safe_dump(_plain(summary), sort_keys=False)
    )
    return 0
