"""TD3 trainer: ``python -m aegis.trainers.td3 --scenario left_turn [--method aegis|vanilla]``.

One readable loop over TorchRL parts: ``Collector`` → ``TensorDictReplayBuffer`` (uniform,
38,400) → :class:`~aegis.losses.GuidedTD3Loss` (TD3 + α·KL for the first 500 updates + β·TTC
MSE) → Adam (lr decay 0.995 per episode) → ``SoftUpdate`` (τ = 0.001). Metrics go to
``train/``, ``eval/``, ``losses/``, ``time/``; the run directory holds the resolved config,
the git hash, csv metrics, wandb files and an atomic checkpoint (with the replay buffer)
that ``--resume`` continues from.
"""

from __future__ import annotations

import functools
import logging
import math
import time
from typing import Any

import torch
from torchrl.collectors import Collector
from torchrl.objectives import SoftUpdate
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
    expert_warmup,
    make_env,
    make_replay,
    make_td3_loss,
    make_td3_modules,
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
from aegis.trainers.multistep import MultiStepReturns
from aegis.trainers.shaping import shape_progress

log = logging.getLogger(__name__)


def _params(module_params) -> list[torch.nn.Parameter]:
    return [p for p in module_params.values(True, True) if p.requires_grad]


def _update(
    loss,
    rb,
    opt_a,
    opt_c,
    updater,
    *,
    n_updates: int,
    policy_delay: int,
    updates: int,
    metrics: dict[str, float],
    train_actor: bool = True,
) -> int:
    """``n_updates`` TD3 gradient updates on uniform samples; returns the update counter.
    ``train_actor=False`` updates the critic (and the targets) only."""
    if n_updates <= 0:
        return updates
    for _ in range(n_updates):
        sample = rb.sample()
        lq, meta = loss.value_loss(sample)
        opt_c.zero_grad(set_to_none=True)
        lq.backward()
        opt_c.step()
        if train_actor and updates % policy_delay == 0:
            la, terms = loss.actor_loss(sample)
            opt_a.zero_grad(set_to_none=True)
            la.backward()
            opt_a.step()
            metrics.update({f"losses/{k}": float(v) for k, v in terms.items()})
            if loss.guidance is not None:
                # the guidance window counts the updates the KL term acts on: actor updates
                loss.guidance.step()
        updater.step()
        updates += 1
    metrics["losses/loss_qvalue"] = float(lq.detach())
    # the critics' values against their TD targets on the last sample
    metrics["losses/q_pred"] = float(meta["pred_value"].mean())
    metrics["losses/q_target"] = float(meta["target_value"].mean())
    return updates


def q_action_spread(loss, sample, actions: tuple[float, ...] = (-1.0, 0.0, 1.0)) -> float:
    """Mean over ``sample`` of max − min of Q1(s, a) over ``actions``: how much the critic's
    value depends on the action. Near 0 (against |Q|) the actor's gradient is noise — the
    left turn's critic read 0.3 on Q ≈ 20 when the actor slid to full brake."""
    with torch.no_grad():
        td = sample.select(*loss.qvalue_network.in_keys, strict=False)
        a = td.get(loss.tensor_keys.action)
        q = torch.stack(
            [
                loss._q(
                    td.set(loss.tensor_keys.action, torch.full_like(a, v)),
                    loss.qvalue_network_params,
                )[..., 0]
                for v in actions
            ]
        )
    return float((q.amax(0) - q.amin(0)).mean())


def bc_pretrain(
    loss, rb, *, updates: int, lr: float, batch_size: int, key: str = "expert_action"
) -> float:
    """Behaviour cloning: fit the actor's action to ``key`` (MSE) on replay samples; returns
    the last batch's MSE. The paper's BC baseline starts RL from such a pretrained policy."""
    params = _params(loss.actor_network_params)
    opt = torch.optim.Adam(params, lr=lr)
    mse = torch.zeros(())
    for _ in range(updates):
        sample = rb.sample(batch_size=batch_size)
        with loss.actor_network_params.to_module(loss.actor_network):
            out = loss.actor_network(sample.select(*loss.actor_network.in_keys))
        mse = torch.nn.functional.mse_loss(out["action"], sample[key])
        opt.zero_grad(set_to_none=True)
        mse.backward()
        opt.step()
    with torch.no_grad():
        loss.target_actor_network_params.update_(loss.actor_network_params)
    return float(mse.detach())


def train(cfg: dict[str, Any], *, resume: bool = False) -> dict[str, Any]:
    """Run (or continue) one TD3 training run; returns a summary of the final evaluation."""
    pretrain = cfg["method"] == "bc" or cfg["bc"]["pretrain"]
    if pretrain and not expert_warmup(cfg):
        raise ValueError(
            "behaviour cloning (--method bc, bc.pretrain) learns from the scripted driver's "
            "warm-up frames: it needs "
            f"collector.warmup=expert and init_random_frames > 0, got {cfg['collector']!r}"
        )
    set_torch_threads(cfg["threads"])
    seed_everything(cfg["seed"])
    run = make_run_dir(cfg)
    env = make_env(cfg)
    env.set_seed(cfg["seed"])
    att = add_attention(env, cfg)
    actor, critic, explore = make_td3_modules(cfg, env.action_spec)
    loss = make_td3_loss(cfg, actor, critic, env.action_spec)
    updater = SoftUpdate(loss, tau=cfg["optim"]["tau"])
    o = cfg["optim"]
    # fused Adam: one kernel per step instead of a loop over the parameters (~10% of an update)
    opt_a = torch.optim.Adam(_params(loss.actor_network_params), lr=o["lr_actor"], fused=True)
    opt_c = torch.optim.Adam(_params(loss.qvalue_network_params), lr=o["lr_critic"], fused=True)
    sch_a = torch.optim.lr_scheduler.ExponentialLR(opt_a, gamma=o["lr_decay"])
    sch_c = torch.optim.lr_scheduler.ExponentialLR(opt_c, gamma=o["lr_decay"])
    rb = make_replay(cfg)
    stats = EpisodeStats()
    best = BestActor(run)
    lc = cfg["loss"]
    nstep = (
        MultiStepReturns(gamma=lc["gamma"], n_steps=lc["n_steps"]) if lc["n_steps"] > 1 else None
    )
    frames = updates = 0
    bc_done = not pretrain
    timers = {"collect": 0.0, "update": 0.0, "eval": 0.0}
    if resume:
        ck = load_checkpoint(run)
        loss.load_state_dict(ck["loss"])
        explore.load_state_dict(ck["explore"])
        for obj, key in (
            (opt_a, "opt_actor"),
            (opt_c, "opt_critic"),
            (sch_a, "sch_actor"),
            (sch_c, "sch_critic"),
        ):
            obj.load_state_dict(ck[key])
        if "replay_dir" in ck:
            rb.loads(run / ck["replay_dir"])
        frames, updates, stats.episodes = ck["frames"], ck["updates"], ck["episodes"]
        best.load_state_dict(ck.get("best", best.state_dict()))
        bc_done = ck.get("bc_done", bc_done)
        set_rng_state(ck["rng"])
        env.base_env._rng.bit_generator.state = ck["env_rng"]
        log.info("resumed %s at %d frames, %d updates", run, frames, updates)
    fpb = cfg["collector"]["frames_per_batch"]
    remaining = max(cfg["total_frames"] - frames, 0)
    remaining = int(math.ceil(remaining / fpb) * fpb)
    loggers = Loggers(cfg, run)
    summary: dict[str, Any] = {"run_dir": str(run)}
    if remaining == 0:
        env.close()
        return summary | {"frames": frames, "updates": updates}
    collector = Collector(
        env,
        explore,
        frames_per_batch=fpb,
        total_frames=remaining,
        # the scripted-driver warm-up is a policy module (ExpertWarmup), not random steps
        init_random_frames=0
        if expert_warmup(cfg)
        else max(cfg["collector"]["init_random_frames"] - frames, 0),
        auto_register_policy_transforms=True,
    )
    ev, ck_every = cfg["eval"], cfg["checkpoint"]["every_frames"]
    next_eval = (frames // ev["every_frames"] + 1) * ev["every_frames"]
    next_ckpt = (frames // ck_every + 1) * ck_every

    def checkpoint() -> None:
        save_checkpoint(
            run,
            {
                "loss": loss.state_dict(),
                "explore": explore.state_dict(),
                "opt_actor": opt_a.state_dict(),
                "opt_critic": opt_c.state_dict(),
                "sch_actor": sch_a.state_dict(),
                "sch_critic": sch_c.state_dict(),
                "frames": frames,
                "updates": updates,
                "episodes": stats.episodes,
                "bc_done": bc_done,
                "rng": rng_state(),
                "best": best.state_dict(),
                "env_rng": env.base_env._rng.bit_generator.state,
            },
            rb if cfg["checkpoint"]["replay"] else None,
        )

    env_open = True
    bar = tqdm(total=cfg["total_frames"], initial=frames, unit="frame", dynamic_ncols=True)
    t_last = time.perf_counter()
    try:
        for batch in collector:
            timers["collect"] += time.perf_counter() - t_last
            n = batch.numel()
            frames += n
            # n-step returns: "next" becomes the observation n decisions ahead, the reward
            # their discounted sum, and TD(0) discounts by γ^steps_to_next_obs
            learn = shape_progress(batch.clone(), gamma=lc["gamma"], weight=lc["progress_shaping"])
            rb.extend((nstep(learn) if nstep is not None else learn).reshape(-1))
            for m in explore.module[1:]:
                m.step(n)
            for _ in range(stats.update(batch)):
                sch_a.step()
                sch_c.step()
            metrics: dict[str, float] = {}
            t0 = time.perf_counter()
            if frames >= cfg["collector"]["init_random_frames"] and len(rb) >= rb.batch_size:
                update = functools.partial(
                    _update, loss, rb, opt_a, opt_c, updater, metrics=metrics
                )
                if not bc_done:
                    b = cfg["bc"]
                    metrics["losses/bc_mse"] = bc_pretrain(
                        loss, rb, updates=b["updates"], lr=b["lr"], batch_size=b["batch_size"]
                    )
                    # fit the critic to the cloned policy before its gradients move the actor
                    updates = update(
                        n_updates=b["critic_updates"],
                        policy_delay=1,
                        updates=updates,
                        train_actor=False,
                    )
                    bc_done = True
                    log.info(
                        "behaviour cloning: %d updates, mse %.4f; %d critic-only updates",
                        b["updates"],
                        metrics["losses/bc_mse"],
                        b["critic_updates"],
                    )
                updates = update(
                    n_updates=max(1, int(n * o["utd_ratio"])),
                    policy_delay=cfg["loss"]["policy_delay"],
                    updates=updates,
                )
                metrics["losses/q_action_spread"] = q_action_spread(loss, rb.sample())
            timers["update"] += time.perf_counter() - t0
            switch_off_targets(att, loss, cfg)
            metrics.update(batch_metrics(stats, updates=updates, timers=timers, att=att))
            metrics.update(action_metrics(batch))
            metrics.update(
                {"train/sigma": float(explore[1].sigma), "train/lr_actor": sch_a.get_last_lr()[0]}
            )
            if frames >= next_eval:
                metrics.update(timed_eval(env, actor, cfg, att, timers))
                best.offer(actor, metrics["eval/success"], frames)
                collector.reset()
                stats.cut()
                next_eval += ev["every_frames"]
            loggers.log(metrics, step=frames)
            if frames >= next_ckpt:
                checkpoint()
                next_ckpt += ck_every
            show_progress(bar, n, stats, updates)
            t_last = time.perf_counter()
        checkpoint()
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
    return run_main("td3", train, argv, __doc__.splitlines()[0])


if __name__ == "__main__":
    raise SystemExit(main())
