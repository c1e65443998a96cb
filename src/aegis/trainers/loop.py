"""Episode bookkeeping, evaluation and the attention-target transform shared by trainers."""

from __future__ import annotations

import collections
import contextlib
import logging
import os
import re
import time
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import torch
from tensordict import TensorDictBase
from torchrl.envs import EnvBase
from torchrl.envs.utils import ExplorationType, set_exploration_type

from aegis.envs.transforms import AttentionMapTransform
from aegis.eval.rollouts import episode_metrics, episode_steps
from aegis.trainers.common import RunDirError, WorkerDied

log = logging.getLogger(__name__)


class EpisodeStats:
    """Running episode outcomes from collected batches (``next`` done/goal/collision)."""

    def __init__(self, window: int = 20) -> None:
        self.episodes = 0
        self.recent: collections.deque[dict[str, float]] = collections.deque(maxlen=window)
        self._ret: list[float] = []  # the return so far of each env's episode in flight

    def update(self, batch: TensorDictBase) -> int:
        """Consume a ``(T,)`` batch, or an ``(N, T)`` one from ``N`` envs side by side (each
        env's episodes are its row's); returns the number of episodes that ended in it."""
        nxt, steps = batch["next"], batch.shape[-1]
        keys = ("done", "reward", "goal", "collision", "travelled", "ttc")
        rows = {k: nxt[k].reshape(-1, steps).tolist() for k in keys}
        if len(self._ret) != len(rows["done"]):
            self._ret = [0.0] * len(rows["done"])
        ended = 0
        for env, done in enumerate(rows["done"]):
            for i, d in enumerate(done):
                self._ret[env] += rows["reward"][env][i]
                if not d:
                    continue
                self.recent.append(
                    {
                        "return": self._ret[env],
                        "success": float(rows["goal"][env][i]),
                        "collision": float(rows["collision"][env][i]),
                        "travelled": rows["travelled"][env][i],
                        "ttc": rows["ttc"][env][i],
                    }
                )
                self.episodes += 1
                ended += 1
                self._ret[env] = 0.0
        return ended

    def cut(self) -> None:
        """Forget the episodes in flight: the collector was reset (for an evaluation) and
        starts new ones, whose returns must not include the cut ones'."""
        self._ret = []

    def summary(self) -> dict[str, float]:
        if not self.recent:
            return {}
        keys = self.recent[0].keys()
        return {k: sum(e[k] for e in self.recent) / len(self.recent) for k in keys}


# what TorchRL raises: the ParallelEnv's step finds the worker gone, or the collector's
# shutdown after it finds a worker's exit code
_DEAD_WORKER = re.compile(r"worker (\d+) dead|worker (\d+) \(exit code (-?\d+)\)")


def watch_workers(collector, *, run: Path, progress) -> Iterator:
    """Iterate ``collector``; a worker process of its ``ParallelEnv`` that dies (killed,
    out of memory, a segfault in the simulator) — which TorchRL detects and answers by
    shutting the other workers down — becomes a :class:`WorkerDied` naming the worker and
    the run's last checkpoint (``progress.saved_at``: its frame, None before the first)."""
    try:
        yield from collector
    except RuntimeError as err:
        m = _DEAD_WORKER.search(str(err))
        if m is None:
            raise
        at = progress.saved_at
        last = "none yet" if at is None else f"frame {at} in {str(run / 'checkpoint.pt')!r}"
        how = "" if m[3] is None else f", exit code {m[3]}"
        raise WorkerDied(
            f"collector worker {m[1] or m[2]} died (killed, out of memory or crashed{how}): "
            f"the run stopped; its last checkpoint: {last}; continue it with --resume"
        ) from err


def shut_down(collector) -> None:
    """``collector.shutdown()``; after a worker died its env is closed already, and what
    shutting it down again raises is logged, not raised over the error that stopped the run."""
    try:
        collector.shutdown()
    except Exception as err:
        log.warning("collector shutdown: %s", err)


@contextlib.contextmanager
def phase(bar, name: str) -> Iterator[Callable[[int, int], None]]:
    """A phase of a run (an evaluation, the clone, a checkpoint): its name on the progress
    bar and in the log while it runs; yields ``tick(done, total)``, which shows how far it
    is (the bar's frame count does not move meanwhile)."""
    log.info("phase: %s", name)
    t0 = time.perf_counter()

    def tick(done: int, total: int) -> None:
        if bar is not None:
            bar.set_description_str(f"{name} {done}/{total}")

    if bar is not None:
        bar.set_description_str(name)
    try:
        yield tick
    finally:
        if bar is not None:
            bar.set_description_str("")
        log.info("phase done: %s (%.1f s)", name, time.perf_counter() - t0)


def evaluate(
    env: EnvBase,
    policy,
    episodes: int,
    max_steps: int,
    att: AttentionMapTransform | None = None,
    *,
    tick: Callable[[int, int], None] | None = None,
) -> dict[str, float]:
    """Deterministic rollouts; how they end (success, collision, timeout), return, survival
    distance, TTC, time. ``tick(done, episodes)`` is called after each episode.

    Driving evaluation needs no attention targets: ``att`` is switched off meanwhile.
    """
    out = collections.defaultdict(float)
    t0 = time.perf_counter()
    was_on = att is not None and att.enabled
    if was_on:
        att.enabled = False
    with set_exploration_type(ExplorationType.DETERMINISTIC), torch.no_grad():
        for i in range(episodes):
            r = env.rollout(max_steps, policy, break_when_any_done=True)
            for k, v in episode_metrics(r).items():
                out[k] += v
            if tick is not None:
                tick(i + 1, episodes)
    if was_on:
        att.enabled = True
    res = {k: v / episodes for k, v in out.items()}
    res["seconds"] = time.perf_counter() - t0
    res["steps"] = int(out["steps"])  # the total, as before (episode_metrics counts them)
    return res


def switch_off_targets(att: AttentionMapTransform | None, loss, *, switch_off: bool) -> None:
    """Turn the target-map transform off once the guidance window is over (``switch_off``:
    the config's ``attention.switch_off``)."""
    if att is None or not switch_off or not att.enabled:
        return
    if loss.guidance is None or not loss.guidance.active:
        att.enabled = False
        log.info(
            "attention targets switched off after %d updates",
            int(loss.guidance.updates) if loss.guidance is not None else 0,
        )


def final_summary(
    env,
    actor,
    loggers,
    progress,
    *,
    episodes: int,
    att: AttentionMapTransform | None,
    test: Callable[..., dict] | None,
    bar=None,
) -> dict[str, Any]:
    """Closing train-town evaluation of ``episodes`` episodes (logged at the last frame,
    offered to the kept actor), then ``env`` is closed and the kept actor drives the unseen
    test town (``test(actor, best, loggers, frames=...)``; None = no test town); returns the
    run summary. ``progress`` is the trainer's :class:`~aegis.trainers.progress.Progress`;
    ``bar`` its progress bar."""
    p = progress
    with phase(bar, "final evaluation") as tick:
        r = evaluate(env, actor, episodes, episode_steps(env), att, tick=tick)
    loggers.log({f"eval/{k}": v for k, v in r.items()}, step=p.frames)
    p.best.offer(actor, r["success"], p.frames)
    env.close()  # one simulation per process: the test town needs its own
    out = {
        "eval": r,
        "frames": p.frames,
        "updates": p.updates,
        "episodes": p.stats.episodes,
        "timers": p.timers,
        "train": p.stats.summary(),
        "attention_seconds": getattr(att, "seconds", 0.0),
    }
    if test is not None:
        with phase(bar, "test town"):
            out["test"] = test(actor, p.best, loggers, frames=p.frames)
    return out


class BestActor:
    """The actor weights of the best periodic train-town evaluation (by success rate; the
    later of equal ones), kept in ``best_actor.pt`` in the run directory (atomic write). The
    unseen test town never selects anything: it only evaluates what this kept."""

    def __init__(self, run: Path) -> None:
        self.path = Path(run) / "best_actor.pt"
        self.success: float | None = None
        self.frames: int | None = None

    def offer(self, actor: torch.nn.Module, success: float, frames: int) -> None:
        if self.success is not None and success < self.success:
            return
        self.success, self.frames = float(success), int(frames)
        tmp = self.path.with_name(f".{self.path.name}.tmp")
        torch.save({"actor": actor.state_dict(), **self.state_dict()}, tmp)
        os.replace(tmp, self.path)

    def state_dict(self) -> dict[str, Any]:
        return {"success": self.success, "frames": self.frames}

    def load_state_dict(self, state: dict[str, Any]) -> None:
        """Restore what was kept; the kept weights must still load (a damaged
        ``best_actor.pt`` is a :class:`RunDirError` naming it, not a silent overwrite)."""
        self.success, self.frames = state["success"], state["frames"]
        if self.frames is not None:
            self._load()

    def _load(self) -> dict[str, Any]:
        if not self.path.exists():
            raise RunDirError(f"{str(self.path)!r} is missing: the checkpoint kept an actor there")
        try:
            return torch.load(self.path, weights_only=True, map_location="cpu")
        except Exception as err:
            raise RunDirError(f"{str(self.path)!r} is damaged or incompatible: {err}") from err

    def restore(self, actor: torch.nn.Module) -> bool:
        """Load the kept weights into ``actor``; False if none were kept."""
        if not self.path.exists():
            return False
        state = self._load()
        try:
            actor.load_state_dict(state["actor"])
        except (KeyError, RuntimeError) as err:
            raise RunDirError(f"{str(self.path)!r} does not fit this actor: {err}") from err
        return True


def action_metrics(batch: TensorDictBase) -> dict[str, float]:
    """How the collected actions are distributed (a histogram a csv can hold): mean, std,
    10/50/90 % quantiles and the shares at full brake and full throttle."""
    a = batch["action"].detach().reshape(-1).float()
    q = torch.quantile(a, torch.tensor([0.1, 0.5, 0.9]))
    return {
        "train/action_mean": float(a.mean()),
        "train/action_std": float(a.std()) if a.numel() > 1 else 0.0,
        "train/action_p10": float(q[0]),
        "train/action_p50": float(q[1]),
        "train/action_p90": float(q[2]),
        "train/action_full_brake": float((a <= -0.95).float().mean()),
        "train/action_full_throttle": float((a >= 0.95).float().mean()),
    }


def value_metrics(batch: TensorDictBase) -> dict[str, float]:
    """How well PPO's value function tracks the targets GAE fits it to (``state_value`` and
    ``value_target`` of a batch after GAE): explained variance 1 − Var(target − V) / Var(target)
    (1 = exact, ≤ 0 = no better than a constant) and both means [reward units].

    ``ClipPPOLoss`` writes an ``explained_variance`` too, but of its last minibatch after the
    epochs have fitted it; this one is the value *before* the batch's updates, over the whole
    batch: how well it predicts returns it has not been fitted to."""
    v = batch["state_value"].detach().reshape(-1).float()
    t = batch["value_target"].detach().reshape(-1).float()
    var = float(t.var()) if t.numel() > 1 else 0.0
    ev = 1.0 - float((t - v).var()) / var if var > 0 else float("nan")
    return {
        "train/value_explained_variance": ev,
        "train/value_mean": float(v.mean()),
        "train/value_target_mean": float(t.mean()),
    }


def batch_metrics(
    stats: EpisodeStats,
    *,
    updates: int,
    timers: dict[str, float],
    att: AttentionMapTransform | None,
) -> dict[str, float]:
    """``train/`` episode summary, counters and ``time/`` totals after a batch."""
    m = {f"train/{k}": v for k, v in stats.summary().items()}
    m.update(
        {
            "train/episodes": stats.episodes,
            "train/updates": updates,
            **{f"time/{k}": v for k, v in timers.items()},
        }
    )
    if att is not None:
        m["time/attention"] = getattr(att, "seconds", 0.0)
    return m


def show_progress(bar, n: int, stats: EpisodeStats, updates: int) -> None:
    bar.update(n)
    bar.set_postfix(
        episodes=stats.episodes,
        success=f"{stats.summary().get('success', 0.0):.2f}",
        updates=updates,
    )
