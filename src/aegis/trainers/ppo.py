"""PPO trainer: ``python -m aegis.trainers.ppo --scenario dos1 [--method aegis|vanilla|random]``.

TorchRL ``Collector`` (2,048 frames per batch) → GAE (γ 0.99, λ 0.95) →
:class:`~aegis.losses.GuidedPPOLoss` (clip 0.2, value coefficient 0.5, + α·KL for the first
500 updates) → 10 epochs of minibatches of 64 (Stable-Baselines3 defaults, as the paper).
Same run directory, logging, checkpoint and ``--resume`` behaviour as the TD3 trainer.
"""

from __future__ import annotations

import logging
import math
import time
from typing import Any

import torch
from torchrl.collectors import Collector
from torchrl.data import LazyTensorStorage, ReplayBuffer
from torchrl.data.replay_buffers.samplers import SamplerWithoutReplacement
from tqdm import tqdm

from aegis.trainers.common import (
    Loggers,
    load_checkpoint,
    make_run_dir,
    rng_state,
    run_main,
    save_checkpoint,
    seed_everything,
    set_rng_state,
)
from aegis.trainers.factories import (
    make_env,
    make_gae,
    make_ppo_loss,
    make_ppo_modules,
    set_torch_threads,
)
from aegis.trainers.loop import (
    BestActor,
    EpisodeStats,
    action_metrics,
    add_attention,
    batch_metrics,
    final_summary,
    show_progress,
    switch_off_targets,
    timed_eval,
)

log = logging.getLogger(__name__)

_TERMS = (
    "loss_objective",
    "loss_critic",
    "loss_entropy",
    "loss_attention",
    "loss_ttc",
    "loss_demo",
)


def train(cfg: dict[str, Any], *, resume: bool = False) -> dict[str, Any]:
    """Run (or continue) one PPO run; returns a summary of the final evaluation."""
    set_torch_threads(cfg["threads"])
    seed_everything(cfg["seed"])
    run = make_run_dir(cfg)
    env = make_env(cfg)
    env.set_seed(cfg["seed"])
    att = add_attention(env, cfg)
    actor, critic = make_ppo_modules(cfg, env.action_spec)
    loss = make_ppo_loss(cfg, actor, critic)
    gae = make_gae(cfg, critic)
    o = cfg["optim"]
    opt = torch.optim.Adam(loss.parameters(), lr=o["lr"])
    stats = EpisodeStats()
    best = BestActor(run)
    frames = updates = 0
    if resume:
        ck = load_checkpoint(run)
        loss.load_state_dict(ck["loss"])
        opt.load_state_dict(ck["opt"])
        frames, updates, stats.episodes = ck["frames"], ck["updates"], ck["episodes"]
        best.load_state_dict(ck.get("best", best.state_dict()))
        set_rng_state(ck["rng"])
        env.base_env._rng.bit_generator.state = ck["env_rng"]
        log.info("resumed %s at %d frames, %d updates", run, frames, updates)
    fpb = cfg["collector"]["frames_per_batch"]
    remaining = int(math.ceil(max(cfg["total_frames"] - frames, 0) / fpb) * fpb)
    summary: dict[str, Any] = {"run_dir": str(run)}
    if remaining == 0:
        env.close()
        return summary | {"frames": frames, "updates": updates}
    loggers = Loggers(cfg, run)
    collector = Collector(
        env,
        actor,
        frames_per_batch=fpb,
        total_frames=remaining,
        auto_register_policy_transforms=True,
    )
    rb = ReplayBuffer(
        storage=LazyTensorStorage(fpb),
        sampler=SamplerWithoutReplacement(),
        batch_size=o["minibatch"],
    )
    ev = cfg["eval"]
    next_eval = (frames // ev["every_frames"] + 1) * ev["every_frames"]
    timers = {"collect": 0.0, "update": 0.0, "eval": 0.0}

    def checkpoint() -> None:
        save_checkpoint(
            run,
            {
                "loss": loss.state_dict(),
                "opt": opt.state_dict(),
                "frames": frames,
                "updates": updates,
                "episodes": stats.episodes,
                "rng": rng_state(),
                "best": best.state_dict(),
                "env_rng": env.base_env._rng.bit_generator.state,
            },
        )

    env_open = True
    bar = tqdm(total=cfg["total_frames"], initial=frames, unit="frame", dynamic_ncols=True)
    t_last = time.perf_counter()
    try:
        for batch in collector:
            timers["collect"] += time.perf_counter() - t_last
            n = batch.numel()
            frames += n
            stats.update(batch)
            t0 = time.perf_counter()
            with torch.no_grad():
                gae(batch)
            flat = batch.reshape(-1)
            metrics: dict[str, float] = {}
            for _ in range(o["epochs"]):
                rb.empty()
                rb.extend(flat)
                for mb in rb:
                    out = loss(mb)
                    total = sum(out[k] for k in _TERMS)
                    opt.zero_grad(set_to_none=True)
                    total.backward()
                    torch.nn.utils.clip_grad_norm_(loss.parameters(), o["max_grad_norm"])
                    opt.step()
                    if loss.guidance is not None:
                        loss.guidance.step()
                    updates += 1
            metrics.update({f"losses/{k}": float(out[k].detach()) for k in _TERMS})
            metrics["losses/demo_mse"] = float(out["demo_mse"])
            # the policy's spread (pre-tanh std): wide, the sampled driver that collects and
            # the deterministic one that is evaluated are different drivers
            metrics["train/policy_scale"] = float(batch["scale"].mean())
            timers["update"] += time.perf_counter() - t0
            switch_off_targets(att, loss, cfg)
            metrics.update(batch_metrics(stats, updates=updates, timers=timers, att=att))
            metrics.update(action_metrics(batch))
            if frames >= next_eval:
                metrics.update(timed_eval(env, actor, cfg, att, timers))
                best.offer(actor, metrics["eval/success"], frames)
                collector.reset()
                stats.cut()
                next_eval += ev["every_frames"]
            loggers.log(metrics, step=frames)
            checkpoint()  # one per batch: a PPO batch is minutes of work
            show_progress(bar, n, stats, updates)
            t_last = time.perf_counter()
        env_open = False  # final_summary closes it
        summary.update(
            final_summary(
                env,
                actor,
                loggers,
                cfg,
                best,
                frames=frames,
                updates=updates,
                stats=stats,
                timers=timers,
                att=att,
            )
        )
    finally:
        bar.close()
        collector.shutdown()
        loggers.close()
        if env_open:
            env.close()
    return summary


def main(argv: list[str] | None = None) -> int:
    return run_main("ppo", train, argv, __doc__.splitlines()[0])


if __name__ == "__main__":
    raise SystemExit(main())
