"""What a training run has done so far, shared by the trainers: counters, episode outcomes,
timers, the kept actor, the random state — saved in and restored from its checkpoint."""

from __future__ import annotations

import logging
import math
import time
from pathlib import Path
from typing import Any

from aegis.eval.rollouts import episode_steps
from aegis.trainers.common import rng_state, set_rng_state
from aegis.trainers.loop import BestActor, EpisodeStats, evaluate, phase

log = logging.getLogger(__name__)


class Progress:
    """A run's counters: ``frames`` (decisions collected), ``updates`` (gradient steps),
    ``stats`` (episode outcomes), ``timers`` (collect / update / eval [s]), ``best`` (the
    actor of the best train-town evaluation) and the next evaluation's frame count.

    Args:
        run: the run directory (``best_actor.pt`` lives there).
        env: the training env; its scenario random generator is checkpointed too.
        eval_every: frames between periodic train-town evaluations.
        episodes: episodes per evaluation.
    """

    def __init__(self, run: Path, env, *, eval_every: int, episodes: int) -> None:
        if eval_every <= 0:
            raise ValueError(f"eval_every must be > 0 frames, got {eval_every!r}")
        if episodes <= 0:
            raise ValueError(f"an evaluation needs episodes > 0, got {episodes!r}")
        self.env = env
        self.eval_every = int(eval_every)
        self.episodes = int(episodes)
        self.frames = 0
        self.updates = 0
        self.stats = EpisodeStats()
        self.best = BestActor(run)
        self.next_eval = self.eval_every
        self.saved_at: int | None = None  # the frame of the last checkpoint written
        self.timers = {"collect": 0.0, "update": 0.0, "eval": 0.0}
        self._t_last = time.perf_counter()

    def remaining(self, total_frames: int, frames_per_batch: int) -> int:
        """Frames still to collect, rounded up to whole batches."""
        left = max(total_frames - self.frames, 0)
        return int(math.ceil(left / frames_per_batch) * frames_per_batch)

    def collected(self, n: int) -> None:
        """A batch of ``n`` frames arrived: the time since the last one is collection."""
        self.timers["collect"] += time.perf_counter() - self._t_last
        self.frames += n

    def batch_done(self) -> None:
        """The batch's work is done; the collector's time starts now."""
        self._t_last = time.perf_counter()

    def eval_due(self) -> bool:
        return self.frames >= self.next_eval

    def evaluate(self, env, actor, att, collector, *, bar=None) -> dict[str, float]:
        """A periodic train-town evaluation (its own episodes: the collector is reset after
        it and the cut training episode forgotten); the actor is offered to ``best``.
        ``bar``: the progress bar that shows it."""
        t0 = time.perf_counter()
        with phase(bar, "evaluation") as tick:
            r = evaluate(env, actor, self.episodes, episode_steps(env), att, tick=tick)
        self.timers["eval"] += time.perf_counter() - t0
        self.best.offer(actor, r["success"], self.frames)
        collector.reset()
        self.stats.cut()
        self.next_eval += self.eval_every
        return {f"eval/{k}": v for k, v in r.items()}

    def state_dict(self) -> dict[str, Any]:
        return {
            "frames": self.frames,
            "updates": self.updates,
            "episodes": self.stats.episodes,
            "best": self.best.state_dict(),
            "rng": rng_state(),
            "env_rng": self.env.base_env._rng.bit_generator.state,
        }

    def load_state_dict(self, ck: dict[str, Any]) -> None:
        self.frames, self.updates = int(ck["frames"]), int(ck["updates"])
        self.stats.episodes = int(ck["episodes"])
        self.next_eval = (self.frames // self.eval_every + 1) * self.eval_every
        self.saved_at = self.frames
        self.best.load_state_dict(ck.get("best", self.best.state_dict()))
        set_rng_state(ck["rng"])
        self.env.base_env._rng.bit_generator.state = ck["env_rng"]
        log.info("resumed at %d frames, %d updates", self.frames, self.updates)
