"""PPO trainer: ``python -m aegis.trainers.ppo --scenario dos1 [--method aegis|vanilla|random]``.

TorchRL ``Collector`` (2,048 frames per batch) → GAE (γ 0.99, λ 0.95) →
:class:`~aegis.losses.GuidedPPOLoss` (clip 0.2, value coefficient 0.5, + α·KL for the first
500 updates) → 10 epochs of minibatches of 64 (Stable-Baselines3 defaults, as the paper).
Same run directory, logging, checkpoint and ``--resume`` behaviour as the TD3 trainer.
"""

from __future__ import annotations

import contextlib
import itertools
import logging
import time
from collections.abc import Iterator
from typing import Any

import torch
from tensordict.nn import TensorDictSequential
from torchrl.collectors import Collector
from torchrl.data import LazyTensorStorage, ReplayBuffer
from torchrl.data.replay_buffers.samplers import SamplerWithoutReplacement

from aegis.build import (
    add_attention,
    make_collect_env,
    make_demo_buffer,
    make_env,
    make_gae,
    make_ppo_loss,
    make_ppo_modules,
    make_ppo_warmup,
)
from aegis.models.policy import PPOPolicyHead
from aegis.trainers import skeleton
from aegis.trainers.common import restored, run_main, trainable
from aegis.trainers.loop import phase, shut_down, value_metrics
from aegis.trainers.progress import Progress
from aegis.trainers.shaping import shape_progress
from aegis.trainers.skeleton import Algorithm, Save

log = logging.getLogger(__name__)

_TERMS = (
    "loss_objective",
    "loss_critic",
    "loss_entropy",
    "loss_attention",
    "loss_ttc",
    "loss_demo",
)


def ppo_epochs(
    loss,
    opt,
    batch,
    *,
    epochs: int,
    minibatch: int,
    max_grad_norm: float,
    demos=None,
    target_kl: float | None = None,
    tick=None,
) -> tuple[int, dict, dict[str, float]]:
    """``epochs`` passes over ``batch`` (advantages already in it) in shuffled minibatches
    of ``minibatch`` (TorchRL's ``SamplerWithoutReplacement``): one clipped step of the sum
    of the loss terms each; returns the number of updates, the last loss output and the
    means over the batch's minibatches of ``kl_approx`` and ``clip_fraction`` (the share of
    samples whose ratio is clipped: their objective gradient is zero).
    ``demos``: a :func:`make_demo_buffer` the demonstration term draws its states from
    (nested under ``"demo"`` in each minibatch). ``target_kl``: the batch's updates stop at
    the first minibatch whose approximate KL from the collecting policy exceeds 1.5 ×
    ``target_kl`` (Stable-Baselines3's early stop; that minibatch takes no step); None = all
    epochs. ``tick(done, total)`` is called after every update."""
    rb = ReplayBuffer(
        storage=LazyTensorStorage(batch.numel()),
        sampler=SamplerWithoutReplacement(),
        batch_size=minibatch,
    )
    rb.extend(batch.reshape(-1))
    n, out = 0, None
    seen: dict[str, list[float]] = {}  # kl_approx / clip_fraction of every minibatch
    for mb in itertools.chain.from_iterable(rb for _ in range(epochs)):  # a pass = an epoch
        if demos is not None:
            mb.set("demo", demos.sample(mb.numel()))
        out = loss(mb)
        for key in ("kl_approx", "clip_fraction"):
            if key in out.keys():
                seen.setdefault(key, []).append(float(out[key]))
        if target_kl is not None and seen["kl_approx"][-1] > 1.5 * target_kl:
            break
        total = sum(out[k] for k in _TERMS)
        opt.zero_grad(set_to_none=True)
        total.backward()
        torch.nn.utils.clip_grad_norm_(loss.parameters(), max_grad_norm)
        opt.step()
        loss.step()
        n += 1
        if tick is not None:
            tick(n, epochs * -(-batch.numel() // minibatch))
    return n, out, {k: sum(v) / len(v) for k, v in seen.items()}


def advantages(batch, gae, *, gamma: float, shaping: float) -> None:
    """GAE (``advantage``, ``value_target``) of the learning reward, in place: the printed
    ``("next", "reward")`` plus the potential-based progress shaping of ``shaping`` reward
    per metre (:func:`~aegis.trainers.shaping.shape_progress`; 0 = the printed reward)."""
    shape_progress(batch, gamma=gamma, weight=shaping)
    with torch.no_grad():
        gae(batch)


def clone_demonstrations(loss, demos, *, updates: int, lr: float, batch_size: int) -> float:
    """Behaviour cloning of the scripted driver: ``updates`` Adam steps (an optimiser of its
    own, ``lr``) of the demonstration term's measure (:meth:`GuidedPPOLoss.imitation`:
    ``demo_form``, ``demo_brake_weight``) on ``batch_size`` aggregated demonstrations each;
    returns the last step's squared distance of the deterministic action to
    ``expert_action``. The policy's and value's shared trunk moves with it."""
    opt = torch.optim.Adam(trainable(loss.actor_network_params), lr=lr)
    mse = torch.zeros(())
    for _ in range(updates):
        term, mse = loss.imitation(demos.sample(batch_size))
        opt.zero_grad(set_to_none=True)
        term.backward()
        opt.step()
    return float(mse.detach())


def linear_ramp(start: float, end: float, frames: int, span: int) -> float:
    """``start`` at 0 collected frames, linear to ``end`` at ``span`` frames, ``end`` past it
    (the std schedule and the timing curriculum)."""
    return start + (end - start) * min(1.0, frames / span)


class PPO(Algorithm):
    """PPO (clipped, GAE; a shared policy / value trunk) in the training skeleton: a batch of
    ``frames_per_batch`` decisions, then ``epochs`` passes of minibatches; a scripted
    warm-up batch (imitation recipe) is cloned instead. Checkpointed after every batch."""

    checkpoint_every_batch = True

    def __init__(self, cfg: dict[str, Any]) -> None:
        # env, shared-trunk actor / value, loss, GAE, Adam: in this order
        self.cfg = cfg  # for the collecting env and the warm-up, built at start()
        self.workers = cfg["collector"]["workers"]
        # the in-process env: evaluation, and collection too with one worker
        self.env = make_env(cfg, attention=None if self.workers == 1 else False)
        self.env.set_seed(cfg["seed"])
        self.actor, critic = make_ppo_modules(cfg, self.env.action_spec)
        self.loss = make_ppo_loss(cfg, self.actor, critic)
        self.gae = make_gae(cfg, critic)
        o = cfg["optim"]
        self.opt = torch.optim.Adam(self.loss.parameters(), lr=o["lr"])
        self.lr, self.lr_end = o["lr"], o["lr_end"]
        self.epochs, self.minibatch = o["epochs"], o["minibatch"]
        self.max_grad_norm, self.target_kl = o["max_grad_norm"], o["target_kl"]
        self.bc = dict(cfg["bc"])
        self.frames_per_batch = cfg["collector"]["frames_per_batch"]
        self.total_frames = cfg["total_frames"]
        self.scale_schedule = cfg["network"]["scale_schedule"]
        self.curriculum = cfg["env"]["timing_curriculum"]
        self.timing_draw = cfg["env"]["timing_draw"]
        self.demo_replay = cfg["loss"]["demo_replay"]
        self.gamma, self.shaping = cfg["loss"]["gamma"], cfg["loss"]["progress_shaping"]
        self.head = next(m for m in self.actor.modules() if isinstance(m, PPOPolicyHead))
        self.warm = self.cenv = None

    def state_dict(self) -> dict[str, Any]:
        return {"loss": self.loss.state_dict(), "opt": self.opt.state_dict()}

    def restore(self, ck: dict[str, Any], run) -> None:
        restored("the loss", self.loss.load_state_dict, ck["loss"])
        restored("the optimiser", self.opt.load_state_dict, ck["opt"])

    def start(self, frames: int, ck, run) -> None:
        self.warm = make_ppo_warmup(self.cfg)  # the scripted driver drives the first batches
        if self.warm is not None:
            self.warm.step(frames)
        self.apply_schedules(frames)
        if self.demo_replay > 0:
            self.replay = make_demo_buffer(self.cfg)
            if ck is not None and "replay_dir" in ck:
                where = f"the demonstrations {ck['replay_dir']!r}"
                restored(where, self.replay.loads, run / ck["replay_dir"])

    def apply_schedules(self, frames: int) -> None:
        """Everything set per batch from the frames collected so far: the policy's std, the
        learning rate of the batch's updates and the hidden actor's timing (at the start, a
        resume included, and after every batch)."""
        self.apply_scale_schedule(frames)
        self.apply_lr_schedule(frames)
        self.apply_curriculum(frames)

    def apply_scale_schedule(self, frames: int) -> None:
        """Set the policy's fixed std for a batch collected after ``frames`` frames
        (``network.scale_schedule``, linear from start to end over ``total_frames``);
        nothing when the std is learned."""
        if self.scale_schedule is not None:
            start, end = self.scale_schedule
            self.head.set_scale(linear_ramp(start, end, frames, self.total_frames))

    def apply_lr_schedule(self, frames: int) -> None:
        """Set Adam's learning rate for the updates on a batch collected after ``frames``
        frames (``optim.lr_end``: linear from ``optim.lr`` to it over ``total_frames``; a
        restored optimiser's rate is overwritten); nothing when the rate is constant."""
        if self.lr_end is not None:
            lr = linear_ramp(self.lr, self.lr_end, frames, self.total_frames)
            for group in self.opt.param_groups:
                group["lr"] = lr

    def curriculum_scale(self, frames: int) -> float:
        """The hidden actor's timing scale for a batch collected after ``frames`` frames
        (``env.timing_curriculum`` [start, F]: start at 0, linear to 1 at F; 1 when off)."""
        if self.curriculum is None:
            return 1.0
        start, span = self.curriculum
        return linear_ramp(start, 1.0, frames, span)

    def apply_curriculum(self, frames: int) -> None:
        if self.curriculum is not None:
            self.env.base_env.scenario.timing_scale = self.curriculum_scale(frames)
        if self.timing_draw is not None:
            self.env.base_env.scenario.timing_range = tuple(self.timing_draw)

    @contextlib.contextmanager
    def evaluation(self) -> Iterator[None]:
        """Evaluations drive the scenario's own timing; collection goes on where it was."""
        if self.curriculum is None and self.timing_draw is None:
            yield
            return
        scenario = self.env.base_env.scenario
        kept = scenario.timing_scale, scenario.timing_range
        scenario.timing_scale, scenario.timing_range = 1.0, None
        try:
            yield
        finally:
            scenario.timing_scale, scenario.timing_range = kept

    def make_collector(self, remaining: int, frames: int) -> Collector:
        # worker processes are seeded from the seed and the frame they start at (their
        # scenario generators live in them, so a resume reseeds instead of restoring them)
        self.cenv = make_collect_env(self.cfg, self.env, seed=self.cfg["seed"] + 1 + frames)
        self.att = add_attention(self.cenv, self.cfg)
        return Collector(
            self.cenv,
            self.actor if self.warm is None else TensorDictSequential(self.actor, self.warm),
            frames_per_batch=self.frames_per_batch,
            total_frames=remaining,
            auto_register_policy_transforms=True,
        )

    def learn(self, batch, p: Progress, *, bar, save: Save) -> dict[str, float]:
        p.stats.update(batch)  # the printed reward
        # advantages (of the shaped reward, loss.progress_shaping), then epochs of minibatches
        # (a warm-up batch, driven by the scripted driver: cloning instead, on the aggregated
        # demonstrations)
        t0 = time.perf_counter()
        advantages(batch, self.gae, gamma=self.gamma, shaping=self.shaping)
        demos, loss = self.replay, self.loss
        if demos is not None:
            demos.extend(batch.reshape(-1))
        if self.warm is not None and self.warm.active:
            metrics = {"losses/bc_mse": clone_demonstrations(loss, demos, **self.bc)}
            metrics["train/expert_driven"] = 1.0
            self.warm.step(batch.numel())
        else:
            with phase(bar, "update") as tick:
                k, out, means = ppo_epochs(
                    loss,
                    self.opt,
                    batch,
                    epochs=self.epochs,
                    minibatch=self.minibatch,
                    max_grad_norm=self.max_grad_norm,
                    demos=demos if loss.demo_bc > 0 else None,
                    target_kl=self.target_kl,
                    tick=tick,
                )
            p.updates += k
            metrics = {f"losses/{t}": float(out[t].detach()) for t in _TERMS}
            metrics["losses/demo_mse"] = float(out["demo_mse"])
            metrics["losses/demo_weight"] = loss.demo_weight
            # how far the last minibatch moved the policy from the collecting one, and the
            # batch's updates (fewer than epochs × minibatches: target_kl stopped)
            metrics["losses/kl_approx"] = float(out["kl_approx"])
            # … and over the whole batch: with a large demonstration term the policy moves
            # past the clip within the batch, and PPO's objective stops contributing
            metrics.update({f"losses/{k}_batch_mean": v for k, v in means.items()})
            metrics["train/updates_per_batch"] = k
            metrics["train/expert_driven"] = 0.0
        p.timers["update"] += time.perf_counter() - t0
        # the policy's spread (pre-tanh std): wide, the sampled driver that collects and the
        # deterministic one that is evaluated are different drivers
        metrics["train/policy_scale"] = float(batch["scale"].mean())
        metrics["train/lr"] = self.opt.param_groups[0]["lr"]
        return metrics

    def batch_metrics(self, batch) -> dict[str, float]:
        return value_metrics(batch)

    def after_batch(self, frames: int) -> None:
        self.apply_schedules(frames)  # the next batch's std, learning rate, actor timing

    def before_final(self, collector) -> None:
        if self.cenv is not self.env:
            shut_down(collector)  # the worker processes go before the test town's env comes


def train(cfg: dict[str, Any], *, resume: bool = False) -> dict[str, Any]:
    """Run (or continue) one PPO run; returns a summary of the final evaluation."""
    return skeleton.train(cfg, PPO, resume=resume)


def main(argv: list[str] | None = None) -> int:
    return run_main("ppo", train, argv, __doc__.splitlines()[0])


if __name__ == "__main__":
    raise SystemExit(main())
