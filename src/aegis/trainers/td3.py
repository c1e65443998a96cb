"""TD3 trainer: ``python -m aegis.trainers.td3 --scenario left_turn [--method aegis|vanilla]``.

One readable loop over TorchRL parts: ``Collector`` → ``TensorDictReplayBuffer`` (uniform,
38,400) → :class:`~aegis.losses.GuidedTD3Loss` (TD3 + α·KL for the first 500 updates + β·TTC
MSE) → Adam (lr decay 0.995 per episode) → ``SoftUpdate`` (τ = 0.001). Metrics go to
``train/``, ``eval/``, ``losses/``, ``time/``; the run directory holds the resolved config,
the git hash, csv metrics, wandb files and an atomic checkpoint (with the replay buffer)
that ``--resume`` continues from.
"""

from __future__ import annotations

import logging
import time
from typing import Any

import torch
from torchrl.collectors import Collector
from torchrl.objectives import SoftUpdate

from aegis.build import (
    add_attention,
    expert_warmup,
    exploration_noise,
    make_env,
    make_replay,
    make_td3_loss,
    make_td3_modules,
    module_warmup,
)
from aegis.trainers import skeleton
from aegis.trainers.common import restored, run_main, trainable
from aegis.trainers.loop import phase
from aegis.trainers.multistep import MultiStepReturns
from aegis.trainers.progress import Progress
from aegis.trainers.shaping import shape_progress
from aegis.trainers.skeleton import Algorithm, Save

log = logging.getLogger(__name__)


class TD3Learner:
    """TD3's optimisation state around a :class:`~aegis.losses.GuidedTD3Loss`: one fused
    Adam per network (one kernel per step instead of a loop over the parameters, ~10 % of
    an update), an exponential learning-rate decay per finished episode, and TorchRL's
    ``SoftUpdate`` of the target networks.

    Args:
        loss: the TD3 loss (its actor, critics and their targets).
        lr_actor, lr_critic: Adam learning rates.
        lr_decay: learning-rate factor per finished episode.
        tau: target-network update rate.
        policy_delay: critic updates per actor update.
    """

    def __init__(
        self,
        loss,
        *,
        lr_actor: float,
        lr_critic: float,
        lr_decay: float,
        tau: float,
        policy_delay: int,
    ) -> None:
        if policy_delay < 1:
            raise ValueError(f"policy_delay must be >= 1, got {policy_delay!r}")
        self.loss = loss
        self.policy_delay = int(policy_delay)
        self.updater = SoftUpdate(loss, tau=tau)
        self.opt_a = torch.optim.Adam(trainable(loss.actor_network_params), lr=lr_actor, fused=True)
        self.opt_c = torch.optim.Adam(
            trainable(loss.qvalue_network_params), lr=lr_critic, fused=True
        )
        self.sch_a = torch.optim.lr_scheduler.ExponentialLR(self.opt_a, gamma=lr_decay)
        self.sch_c = torch.optim.lr_scheduler.ExponentialLR(self.opt_c, gamma=lr_decay)

    def episodes_ended(self, k: int) -> None:
        for _ in range(k):
            self.sch_a.step()
            self.sch_c.step()

    def update(
        self, rb, n_updates: int, *, updates: int, train_actor: bool = True
    ) -> tuple[int, dict[str, float]]:
        """``n_updates`` gradient updates on uniform replay samples, the actor every
        ``policy_delay``-th (never with ``train_actor=False``); returns the update counter
        and the ``losses/`` metrics of the last ones."""
        loss, metrics = self.loss, {}
        for _ in range(n_updates):
            sample = rb.sample()
            lq, meta = loss.value_loss(sample)
            self.opt_c.zero_grad(set_to_none=True)
            lq.backward()
            self.opt_c.step()
            if train_actor and updates % self.policy_delay == 0:
                la, terms = loss.actor_loss(sample)
                self.opt_a.zero_grad(set_to_none=True)
                la.backward()
                self.opt_a.step()
                metrics.update({f"losses/{k}": float(v) for k, v in terms.items()})
                if loss.guidance is not None:
                    # the guidance window counts the updates the KL term acts on
                    loss.guidance.step()
            self.updater.step()
            updates += 1
        if n_updates > 0:
            metrics["losses/loss_qvalue"] = float(lq.detach())
            # the critics' values against their TD targets on the last sample
            metrics["losses/q_pred"] = float(meta["pred_value"].mean())
            metrics["losses/q_target"] = float(meta["target_value"].mean())
            metrics["losses/q_action_spread"] = q_action_spread(loss, rb.sample())
        return updates, metrics

    def state_dict(self) -> dict[str, Any]:
        return {
            "loss": self.loss.state_dict(),
            "opt_actor": self.opt_a.state_dict(),
            "opt_critic": self.opt_c.state_dict(),
            "sch_actor": self.sch_a.state_dict(),
            "sch_critic": self.sch_c.state_dict(),
        }

    def load_state_dict(self, state: dict[str, Any]) -> None:
        self.loss.load_state_dict(state["loss"])
        for obj, key in (
            (self.opt_a, "opt_actor"),
            (self.opt_c, "opt_critic"),
            (self.sch_a, "sch_actor"),
            (self.sch_c, "sch_critic"),
        ):
            obj.load_state_dict(state[key])


def q_action_spread(loss, sample, actions: tuple[float, ...] = (-1.0, 0.0, 1.0)) -> float:
    """Mean over ``sample`` of max − min of Q1(s, a) over ``actions``: how much the critic's
    value depends on the action. Near 0 (against |Q|) the actor's gradient is noise — the
    left turn's critic read 0.3 on Q ≈ 20 when the actor slid to full brake."""
    with torch.no_grad():
        a = sample.get(loss.tensor_keys.action)
        grid = torch.stack([torch.full_like(a, v) for v in actions])
        q = loss._q_actions(sample, grid, loss.qvalue_network_params)[..., 0]
    return float((q.amax(0) - q.amin(0)).mean())


def bc_pretrain(
    loss,
    rb,
    *,
    updates: int,
    lr: float,
    batch_size: int,
    key: str = "expert_action",
    tick=None,
) -> float:
    """Behaviour cloning: fit the actor's action to ``key`` (MSE) on replay samples; returns
    the last batch's MSE. The paper's BC baseline starts RL from such a pretrained policy.
    ``tick(done, updates)`` is called every 100 updates."""
    params = trainable(loss.actor_network_params)
    opt = torch.optim.Adam(params, lr=lr)
    mse = torch.zeros(())
    for i in range(updates):
        if tick is not None and i % 100 == 0:
            tick(i, updates)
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


class TD3(Algorithm):
    """TD3 (+ the bc baseline's clone) in the training skeleton: frame-stack replay, n-step
    targets, an update every ``1 / utd_ratio`` decisions after the warm-up."""

    def __init__(self, cfg: dict[str, Any]) -> None:
        pretrain = cfg["method"] == "bc" or cfg["bc"]["pretrain"]
        if pretrain and not expert_warmup(cfg):
            raise ValueError(
                "behaviour cloning (--method bc, bc.pretrain) learns from the scripted driver's "
                "warm-up frames: it needs "
                f"collector.warmup=expert and init_random_frames > 0, got {cfg['collector']!r}"
            )
        # env (+ attention targets), networks, loss, optimisers, replay: in this order
        self.env = make_env(cfg)
        self.env.set_seed(cfg["seed"])
        self.att = add_attention(self.env, cfg)
        self.actor, critic, self.explore = make_td3_modules(cfg, self.env.action_spec)
        self.loss = make_td3_loss(cfg, self.actor, critic, self.env.action_spec)
        o, lc, col = cfg["optim"], cfg["loss"], cfg["collector"]
        self.learner = TD3Learner(
            self.loss,
            lr_actor=o["lr_actor"],
            lr_critic=o["lr_critic"],
            lr_decay=o["lr_decay"],
            tau=o["tau"],
            policy_delay=lc["policy_delay"],
        )
        self.rb = make_replay(cfg)
        self.replay = self.rb if cfg["checkpoint"]["replay"] else None
        self.nstep = (
            MultiStepReturns(gamma=lc["gamma"], n_steps=lc["n_steps"])
            if lc["n_steps"] > 1
            else None
        )
        self.bc_done = not pretrain
        self.bc = dict(cfg["bc"])
        self.gamma, self.shaping = lc["gamma"], lc["progress_shaping"]
        self.utd_ratio = o["utd_ratio"]
        self.frames_per_batch = col["frames_per_batch"]
        self.init_random, self.warmup = col["init_random_frames"], col["warmup"]
        # a scripted or constant warm-up is a policy module (ExpertWarmup, ConstantWarmup),
        # not random steps
        self.module_warmup = module_warmup(cfg)

    def state_dict(self) -> dict[str, Any]:
        return {
            **self.learner.state_dict(),
            "explore": self.explore.state_dict(),
            "bc_done": self.bc_done,
        }

    def restore(self, ck: dict[str, Any], run) -> None:
        restored("the learner", self.learner.load_state_dict, ck)
        restored("the exploration state", self.explore.load_state_dict, ck["explore"])
        if "replay_dir" in ck:
            restored(
                f"the replay buffer {ck['replay_dir']!r}", self.rb.loads, run / ck["replay_dir"]
            )
        self.bc_done = bool(ck["bc_done"]) if "bc_done" in ck else self.bc_done

    def start(self, frames: int, ck, run) -> None:
        if frames < self.init_random:
            log.info("warm-up: %d frames (%s)", self.init_random, self.warmup)

    def make_collector(self, remaining: int, frames: int) -> Collector:
        return Collector(
            self.env,
            self.explore,
            frames_per_batch=self.frames_per_batch,
            total_frames=remaining,
            init_random_frames=0 if self.module_warmup else max(self.init_random - frames, 0),
            auto_register_policy_transforms=True,
        )

    def learn_owed(self, owed: int, p: Progress, *, bar, save: Save) -> dict[str, float]:
        return self._updates(owed, p, bar=bar, save=save)

    def _updates(self, n_up: int, p: Progress, *, bar, save: Save) -> dict[str, float]:
        """``n_up`` updates (the clone first, once, for the bc baseline); their metrics."""
        metrics: dict[str, float] = {}
        t0 = time.perf_counter()
        if not self.bc_done:
            with phase(bar, "behaviour cloning") as tick:
                p.updates, m = clone_then_fit_critic(
                    self.learner, self.rb, self.bc, p.updates, tick=tick
                )
            metrics.update(m)
            self.bc_done = True
            save(n_up)  # the clone is minutes of work
        p.updates, m = self.learner.update(self.rb, n_up, updates=p.updates)
        metrics.update(m)
        p.timers["update"] += time.perf_counter() - t0
        return metrics

    def learn(self, batch, p: Progress, *, bar, save: Save) -> dict[str, float]:
        # store the batch (n-step returns: "next" becomes the observation n decisions ahead,
        # the reward their discounted sum)
        n = batch.numel()
        learn = shape_progress(batch.clone(), gamma=self.gamma, weight=self.shaping)
        self.rb.extend((self.nstep(learn) if self.nstep is not None else learn).reshape(-1))
        for m in self.explore.module[1:]:
            m.step(n)
        self.learner.episodes_ended(p.stats.update(batch))
        # update (behaviour cloning first, once, for the bc baseline)
        ready = p.frames >= self.init_random and len(self.rb) >= self.rb.batch_size
        n_up = max(1, int(n * self.utd_ratio)) if ready else 0
        if p.frames >= self.init_random > p.frames - n:
            save(n_up)  # the warm-up's frames are safe before the first update
        return self._updates(n_up, p, bar=bar, save=save) if n_up else {}

    def batch_metrics(self, batch) -> dict[str, float]:
        return {
            "train/sigma": float(exploration_noise(self.explore).sigma),
            "train/lr_actor": self.learner.sch_a.get_last_lr()[0],
        }


def train(cfg: dict[str, Any], *, resume: bool = False) -> dict[str, Any]:
    """Run (or continue) one TD3 training run; returns a summary of the final evaluation."""
    return skeleton.train(cfg, TD3, resume=resume)


def clone_then_fit_critic(
    learner: TD3Learner, rb, bc: dict[str, Any], updates: int, *, tick=None
) -> tuple[int, dict[str, float]]:
    """The bc baseline's start: clone the scripted driver (:func:`bc_pretrain`), then fit
    the critics to the cloned policy before their gradients move the actor."""
    mse = bc_pretrain(
        learner.loss,
        rb,
        updates=bc["updates"],
        lr=bc["lr"],
        batch_size=bc["batch_size"],
        tick=tick,
    )
    updates, metrics = learner.update(rb, bc["critic_updates"], updates=updates, train_actor=False)
    log.info(
        "behaviour cloning: %d updates, mse %.4f; %d critic-only updates",
        bc["updates"],
        mse,
        bc["critic_updates"],
    )
    return updates, {**metrics, "losses/bc_mse": mse}


def main(argv: list[str] | None = None) -> int:
    return run_main("td3", train, argv, __doc__.splitlines()[0])


if __name__ == "__main__":
    raise SystemExit(main())
