"""PPO trainer: ``python -m aegis.trainers.ppo --scenario dos1 [--method aegis|vanilla|random]``.

TorchRL ``Collector`` (2,048 frames per batch) → GAE (γ 0.99, λ 0.95) →
:class:`~aegis.losses.GuidedPPOLoss` (clip 0.2, value coefficient 0.5, + α·KL for the first
500 updates) → 10 epochs of minibatches of 64 (Stable-Baselines3 defaults, as the paper).
Same run directory, logging, checkpoint and ``--resume`` behaviour as the TD3 trainer.
"""

from __future__ import annotations

import itertools
import logging
import time
from typing import Any

import torch
from tensordict.nn import TensorDictSequential
from torchrl.collectors import Collector
from torchrl.data import LazyTensorStorage, ReplayBuffer
from torchrl.data.replay_buffers.samplers import SamplerWithoutReplacement
from tqdm import tqdm

from aegis.build import (
    make_collect_env,
    make_demo_buffer,
    make_env,
    make_gae,
    make_ppo_loss,
    make_ppo_modules,
    make_ppo_warmup,
    set_torch_threads,
)
from aegis.models.policy import PPOPolicyHead
from aegis.trainers.common import (
    Loggers,
    make_run_dir,
    restored,
    resume_checkpoint,
    run_main,
    save_checkpoint,
    seed_everything,
    trainable,
)
from aegis.trainers.loop import (
    action_metrics,
    add_attention,
    batch_metrics,
    final_again,
    final_summary,
    phase,
    show_progress,
    shut_down,
    switch_off_targets,
    value_metrics,
    watch_workers,
)
from aegis.trainers.progress import Progress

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


def apply_scale_schedule(head: PPOPolicyHead, cfg: dict[str, Any], frames: int) -> None:
    """Set the policy's fixed std for a batch collected after ``frames`` frames
    (``network.scale_schedule``, linear from start to end over ``total_frames``); nothing
    when the std is learned."""
    sched = cfg["network"]["scale_schedule"]
    if sched is not None:
        start, end = sched
        head.set_scale(start + (end - start) * min(1.0, frames / cfg["total_frames"]))


def train(cfg: dict[str, Any], *, resume: bool = False) -> dict[str, Any]:
    """Run (or continue) one PPO run; returns a summary of the final evaluation."""
    # --- setup: env (+ human attention), shared-trunk actor / value, loss, GAE, Adam
    set_torch_threads(cfg["threads"])
    seed_everything(cfg["seed"])
    run = make_run_dir(cfg, resume=resume)
    workers = cfg["collector"]["workers"]
    # the in-process env: evaluation, and collection too with one worker
    env = make_env(cfg, attention=None if workers == 1 else False)
    env.set_seed(cfg["seed"])
    actor, critic = make_ppo_modules(cfg, env.action_spec)
    loss = make_ppo_loss(cfg, actor, critic)
    gae = make_gae(cfg, critic)
    o = cfg["optim"]
    opt = torch.optim.Adam(loss.parameters(), lr=o["lr"])
    p = Progress(run, env, eval_every=cfg["eval"]["every_frames"])
    ck = resume_checkpoint(run, resume)
    if ck is not None:
        restored("the loss", loss.load_state_dict, ck["loss"])
        restored("the optimiser", opt.load_state_dict, ck["opt"])
        restored("the run's progress", p.load_state_dict, ck)
    warm = make_ppo_warmup(cfg)  # the scripted driver drives the first batches
    if warm is not None:
        warm.step(p.frames)
    head = next(m for m in actor.modules() if isinstance(m, PPOPolicyHead))
    apply_scale_schedule(head, cfg, p.frames)
    demos = None
    if cfg["loss"]["demo_replay"] > 0:
        demos = make_demo_buffer(cfg)
        if ck is not None and "replay_dir" in ck:
            where = f"the demonstrations {ck['replay_dir']!r}"
            restored(where, demos.loads, run / ck["replay_dir"])
    fpb = cfg["collector"]["frames_per_batch"]
    remaining = p.remaining(cfg["total_frames"], fpb)
    if remaining == 0:  # killed in (or after) the final evaluation: redo it
        return {"run_dir": str(run), **final_again(env, actor, cfg, p, att=None)}
    # worker processes are seeded from the seed and the frame they start at (their scenario
    # generators live in them, so a resume reseeds instead of restoring them)
    cenv = make_collect_env(cfg, env, seed=cfg["seed"] + 1 + p.frames)
    att = add_attention(cenv, cfg)
    collector = Collector(
        cenv,
        actor if warm is None else TensorDictSequential(actor, warm),
        frames_per_batch=fpb,
        total_frames=remaining,
        auto_register_policy_transforms=True,
    )
    # a resume without a checkpoint starts at frame 0: the killed run's rows all go
    loggers = Loggers(cfg, run, resumed_at=None if not resume else -1 if ck is None else p.frames)
    bar = tqdm(total=cfg["total_frames"], initial=p.frames, unit="frame", dynamic_ncols=True)
    try:
        for batch in watch_workers(collector, run=run, progress=p):
            # --- collect
            n = batch.numel()
            p.collected(n)
            p.stats.update(batch)
            # --- update: advantages, then epochs of minibatches (a warm-up batch, driven by
            # the scripted driver: cloning instead, on the aggregated demonstrations)
            t0 = time.perf_counter()
            with torch.no_grad():
                gae(batch)
            if demos is not None:
                demos.extend(batch.reshape(-1))
            if warm is not None and warm.active:
                metrics = {"losses/bc_mse": clone_demonstrations(loss, demos, **cfg["bc"])}
                metrics["train/expert_driven"] = 1.0
                warm.step(n)
            else:
                with phase(bar, "update") as tick:
                    k, out, means = ppo_epochs(
                        loss,
                        opt,
                        batch,
                        epochs=o["epochs"],
                        minibatch=o["minibatch"],
                        max_grad_norm=o["max_grad_norm"],
                        demos=demos if loss.demo_bc > 0 else None,
                        target_kl=o["target_kl"],
                        tick=tick,
                    )
                p.updates += k
                metrics = {f"losses/{t}": float(out[t].detach()) for t in _TERMS}
                metrics["losses/demo_mse"] = float(out["demo_mse"])
                metrics["losses/demo_weight"] = loss.demo_weight
                # how far the last minibatch moved the policy from the collecting one, and
                # the batch's updates (fewer than epochs × minibatches: target_kl stopped)
                metrics["losses/kl_approx"] = float(out["kl_approx"])
                # … and over the whole batch: with a large demonstration term the policy moves
                # past the clip within the batch, and PPO's objective stops contributing
                metrics.update({f"losses/{k}_batch_mean": v for k, v in means.items()})
                metrics["train/updates_per_batch"] = k
                metrics["train/expert_driven"] = 0.0
            p.timers["update"] += time.perf_counter() - t0
            # the policy's spread (pre-tanh std): wide, the sampled driver that collects and
            # the deterministic one that is evaluated are different drivers
            metrics["train/policy_scale"] = float(batch["scale"].mean())
            switch_off_targets(att, loss, cfg)
            metrics.update(batch_metrics(p.stats, updates=p.updates, timers=p.timers, att=att))
            metrics.update(action_metrics(batch))
            metrics.update(value_metrics(batch))
            # --- evaluate (train town, own episodes; the last batch's is the final one) and
            # checkpoint (every batch: minutes)
            if p.eval_due() and p.frames < cfg["total_frames"]:
                metrics.update(p.evaluate(env, actor, cfg, att, collector, bar=bar))
            loggers.log(metrics, step=p.frames)
            with phase(bar, "checkpoint"):
                if save_checkpoint(
                    run,
                    {"loss": loss.state_dict(), "opt": opt.state_dict(), **p.state_dict()},
                    replay=demos,
                ):
                    p.saved_at = p.frames
            show_progress(bar, n, p.stats, p.updates)
            p.batch_done()
            apply_scale_schedule(head, cfg, p.frames)  # the next batch's std
        if cenv is not env:
            shut_down(collector)  # the worker processes go before the test town's env comes
        summary = final_summary(env, actor, loggers, cfg, p, att=att, bar=bar)
    finally:
        bar.close()
        shut_down(collector)
        loggers.close()
        if not env.is_closed:
            env.close()
    return {"run_dir": str(run), **summary}


def main(argv: list[str] | None = None) -> int:
    return run_main("ppo", train, argv, __doc__.splitlines()[0])


if __name__ == "__main__":
    raise SystemExit(main())
