"""One skeleton for both trainers: setup → collect → update → evaluate → checkpoint, then the
closing evaluations. A trainer (``td3.py``, ``ppo.py``) supplies an :class:`Algorithm` —
what it builds, how it learns from a batch, what its checkpoint holds; everything else is
here, once. This module and the trainers' ``Algorithm`` constructors are the only training
code that reads the config: the loop, :class:`~aegis.trainers.progress.Progress`, the
evaluations and the checkpoints take plain arguments.
"""

from __future__ import annotations

import contextlib
import logging
from abc import ABC, abstractmethod
from collections.abc import Callable
from pathlib import Path
from typing import Any, ClassVar

import torch
from tensordict import TensorDictBase
from torchrl.envs import TransformedEnv
from tqdm import tqdm

from aegis.build import set_torch_threads
from aegis.envs.transforms import AttentionMapTransform
from aegis.eval.rollouts import evaluate_policy
from aegis.eval.run import report, write
from aegis.trainers.common import (
    CheckpointClock,
    Loggers,
    make_run_dir,
    restored,
    resume_checkpoint,
    save_checkpoint,
    seed_everything,
)
from aegis.trainers.loop import (
    action_metrics,
    batch_metrics,
    final_summary,
    phase,
    show_progress,
    shut_down,
    switch_off_targets,
    watch_workers,
)
from aegis.trainers.progress import Progress

log = logging.getLogger(__name__)

#: ``save(owed)``: write a checkpoint now; ``owed`` = updates of the batch just collected that
#: are still to do (a checkpoint between collecting a batch and learning from it)
Save = Callable[[int], None]


class Algorithm(ABC):
    """What differs between trainers. The constructor builds the env, the networks, the loss
    and the optimisers from the config (in a fixed order: it consumes the seeded random
    state) and sets the attributes below.

    Attributes:
        env: the in-process env (evaluations; collection too with one worker).
        actor: the deterministic policy that is evaluated and kept.
        loss: the loss (its ``guidance`` window switches the attention targets off).
        att: the attention-target transform on the collecting env, or None.
        replay: a buffer checkpointed beside the state (its own files), or None.
    """

    #: checkpoint after every batch (PPO: a batch is minutes) instead of on the clock
    checkpoint_every_batch: ClassVar[bool] = False
    env: TransformedEnv
    actor: torch.nn.Module
    loss: Any
    att: AttentionMapTransform | None = None
    replay: Any = None

    @abstractmethod
    def state_dict(self) -> dict[str, Any]:
        """What the checkpoint holds of the algorithm (besides the run's progress)."""

    @abstractmethod
    def restore(self, ck: dict[str, Any], run: Path) -> None:
        """Load the algorithm's part of checkpoint ``ck`` (each part named if it fails)."""

    def start(self, frames: int, ck: dict[str, Any] | None, run: Path) -> None:
        """Called once before collecting, fresh (``ck`` None) or resumed at ``frames``."""

    @abstractmethod
    def make_collector(self, remaining: int, frames: int):
        """The TorchRL collector for the ``remaining`` frames of a run at ``frames``."""

    def learn_owed(self, owed: int, p: Progress, *, bar, save: Save) -> dict[str, float]:
        """The updates a checkpoint owed (see :data:`Save`); their metrics."""
        return {}

    @abstractmethod
    def learn(self, batch: TensorDictBase, p: Progress, *, bar, save: Save) -> dict[str, float]:
        """Store the collected ``batch``, count its episodes (``p.stats``) and update; the
        metrics to log."""

    def batch_metrics(self, batch: TensorDictBase) -> dict[str, float]:
        """Algorithm-specific metrics after a batch's update."""
        return {}

    def evaluation(self) -> contextlib.AbstractContextManager[None]:
        """Around every evaluation on :attr:`env` (what a training-only setting of the env
        must undo while it runs); nothing by default."""
        return contextlib.nullcontext()

    def after_batch(self, frames: int) -> None:
        """The batch is done (logged, checkpointed); the next one starts at ``frames``."""

    def before_final(self, collector) -> None:
        """Collection is over; the closing evaluations come next."""


def final_test(cfg: dict[str, Any], actor, best, loggers, *, frames: int) -> dict:
    """The kept actor (:class:`~aegis.trainers.loop.BestActor`) in the unseen test town
    (:func:`aegis.eval.evaluate_policy`: a DOS scenario's 20 evaluation cases, else
    ``eval.test_episodes`` seeded episodes), logged as ``test/`` and written to
    ``eval/test.json`` / ``.md`` in the run directory; returns the mean metrics with the
    frame count and train-town success it was kept at. Opens (and closes) its own env: call
    it after the training env is closed (libsumo is one simulation per process)."""
    best.restore(actor)
    res = evaluate_policy(cfg, actor, town="test", episodes=cfg["eval"]["test_episodes"])
    kept = {"kept_at_frames": best.frames, "kept_train_success": best.success}
    run = best.path.parent
    write(
        report(cfg, res, run=run, town="test", fixed_action=None, kept=kept), run / "eval" / "test"
    )
    loggers.log({f"test/{k}": v for k, v in res["mean"].items()}, step=frames)
    return {**res["mean"], **kept}


def train(
    cfg: dict[str, Any], build: Callable[[dict[str, Any]], Algorithm], *, resume: bool = False
) -> dict[str, Any]:
    """Run (or continue, ``resume``) one training run of the algorithm ``build(cfg)``
    returns; a summary of its final evaluation."""
    set_torch_threads(cfg["threads"])
    seed_everything(cfg["seed"])
    run = make_run_dir(cfg, resume=resume)
    algo = build(cfg)
    ev, ckc, lc = cfg["eval"], cfg["checkpoint"], cfg["logger"]
    p = Progress(run, algo.env, eval_every=ev["every_frames"], episodes=ev["episodes"])
    ck = resume_checkpoint(run, resume)
    owed = 0
    if ck is not None:
        algo.restore(ck, run)
        restored("the run's progress", p.load_state_dict, ck)
        owed = int(ck.get("owed_updates", 0))
    algo.start(p.frames, ck, run)
    test = None
    if ev["test_town"]:

        def test(actor, best, loggers, *, frames: int) -> dict:
            return final_test(cfg, actor, best, loggers, frames=frames)

    def loggers_at(resumed_at: int | None, *, again: bool = False) -> Loggers:
        return Loggers(
            run,
            backend=lc["backend"],
            project=lc["project"],
            mode=lc["mode"],
            csv=lc["csv"],
            record=cfg,
            resumed_at=resumed_at,
            final_again=again,
        )

    closing = {"episodes": ev["episodes"], "att": algo.att, "test": test}
    remaining = p.remaining(cfg["total_frames"], cfg["collector"]["frames_per_batch"])
    if remaining == 0:  # killed in (or after) the final evaluation: redo it
        log.info("resume: %d frames done; running the final evaluation again", p.frames)
        loggers = loggers_at(p.frames, again=True)
        try:
            with algo.evaluation():
                summary = final_summary(algo.env, algo.actor, loggers, p, **closing)
            return {"run_dir": str(run), **summary}
        finally:
            loggers.close()
            if not algo.env.is_closed:
                algo.env.close()
    collector = algo.make_collector(remaining, p.frames)
    # a resume without a checkpoint starts at frame 0: the killed run's rows all go; one
    # that owes its batch's updates was written before that batch was logged
    loggers = loggers_at(None if not resume else -1 if ck is None else p.frames - bool(owed))
    clock = CheckpointClock(
        every_frames=ckc["every_frames"], every_minutes=ckc["every_minutes"], frames=p.frames
    )
    bar = tqdm(total=cfg["total_frames"], initial=p.frames, unit="frame", dynamic_ncols=True)

    def save(owed: int = 0) -> None:
        state = {**algo.state_dict(), **p.state_dict(), "owed_updates": owed}
        with phase(bar, "checkpoint"):
            if save_checkpoint(run, state, algo.replay):
                p.saved_at = p.frames
        clock.saved(p.frames)

    switch_off = cfg["attention"]["switch_off"]
    try:
        if owed:  # killed between collecting a batch and learning from it
            loggers.log(algo.learn_owed(owed, p, bar=bar, save=save), step=p.frames)
        for batch in watch_workers(collector, run=run, progress=p):
            # --- collect, update
            n = batch.numel()
            p.collected(n)
            metrics = algo.learn(batch, p, bar=bar, save=save)
            switch_off_targets(algo.att, algo.loss, switch_off=switch_off)
            metrics.update(batch_metrics(p.stats, updates=p.updates, timers=p.timers, att=algo.att))
            metrics.update(action_metrics(batch))
            metrics.update(algo.batch_metrics(batch))
            # --- evaluate (train town, own episodes; the last batch's is the final one)
            # and checkpoint (every batch, or on a frame and a wall-clock cadence)
            if p.eval_due() and p.frames < cfg["total_frames"]:
                with algo.evaluation():
                    metrics.update(p.evaluate(algo.env, algo.actor, algo.att, collector, bar=bar))
            loggers.log(metrics, step=p.frames)
            if algo.checkpoint_every_batch or clock.due(p.frames):
                save()
            show_progress(bar, n, p.stats, p.updates)
            p.batch_done()
            algo.after_batch(p.frames)
        if p.saved_at != p.frames:
            save()
        algo.before_final(collector)
        with algo.evaluation():
            summary = final_summary(algo.env, algo.actor, loggers, p, bar=bar, **closing)
    finally:
        bar.close()
        shut_down(collector)
        loggers.close()
        if not algo.env.is_closed:
            algo.env.close()
    return {"run_dir": str(run), **summary}
