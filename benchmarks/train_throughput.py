"""Training throughput: TD3 updates/s at batch 16, PPO minibatches/s, env frames/s in training.

    python benchmarks/train_throughput.py [--updates 40] [--frames 600] [--compile]

Part 1 times the guided TD3 update (critic step + actor step + soft target update) of the
paper's networks, side by side: the naive layout (TorchRL's two independent critics under
``vmap``, contiguous memory) on 1 and 2 threads, then the optimised one the trainer uses (one
critic encoder shared by the two Q heads, channels-last convolutions, the actor loss running
Q1 only, on π(s) and the demonstrated action with one critic encoder pass — the batch carries
the recipe's demonstration labels), and ``torch.compile`` (with ``--compile``); then the
shipped (reward) recipe's update — the state critic, batch 64 — on 1 and 2 threads. Every row
prints updates/s and samples learned per second (updates/s × batch) and its ratio to the naive
1-thread row. Part 2 runs
a short real training run (TD3 on the left turn, AEGIS by default, one update per frame) and
prints the share of wall-clock spent collecting (env + policy), in the attention network,
and in updates.
Part 3 times a PPO minibatch on DOS (three cameras: a 7×56 token grid) with the policy and the
value network on separate encoders (the earliest layout), on one shared trunk that the loss
runs twice (policy, then value), and on one trunk pass per minibatch (the trainer's), all
with the class ids as one channel per frame; then the trainer's layout with the one-hot class
groups of the DOS1 / DOS2 YAMLs and with those groups in the plane (two channels a frame); and
what a run's updates cost at the shipped budget and epochs.
Part 4 times the replay's sample augmentations (``replay_buffer.shift``, ``class_noise``) on
a batch of the shipped recipe, beside that recipe's update on the same thread count.
"""

from __future__ import annotations

import argparse
import copy
import tempfile
import time

import torch
from tensordict import TensorDict
from torchrl.data import Bounded
from torchrl.objectives import SoftUpdate, TD3Loss

from aegis.build import (
    make_ppo_loss,
    make_ppo_modules,
    make_td3_loss,
    make_td3_modules,
)
from aegis.config import load_config
from aegis.envs.core import STATE_SIZE
from aegis.models.augment import sample_augmentation

PAPER_NAIVE = "~13 updates/s (1 thread), ~15 (2 threads) for a plain PyTorch version (issue #4)"


def _batch(b: int) -> TensorDict:
    px = torch.randint(0, 28, (b, 3, 45, 80), dtype=torch.uint8)
    return TensorDict(
        {
            "pixels": px,
            "state": torch.randn(b, STATE_SIZE),
            "action": torch.rand(b, 1) * 2 - 1,
            "ttc": torch.rand(b, 1) * 5,
            # the recipe's demonstration term rates the scripted driver's label too
            "expert_action": torch.rand(b, 1) * 2 - 1,
            "demo": torch.ones(b, 1, dtype=torch.bool),
            "next": {
                "pixels": torch.randint(0, 28, (b, 3, 45, 80), dtype=torch.uint8),
                "state": torch.randn(b, STATE_SIZE),
                "reward": torch.randn(b, 1),
                "done": torch.zeros(b, 1, dtype=torch.bool),
                "terminated": torch.zeros(b, 1, dtype=torch.bool),
            },
        },
        [b],
    )


def updates_per_second(
    threads: int,
    n: int,
    *,
    optimised: bool = True,
    compile_: bool = False,
    method: str = "vanilla",
    recipe: str = "imitation",
    batch: int = 16,
) -> float:
    """TD3 updates/s; ``method`` aegis / cam keeps the guidance term on for every update
    (AEGIS: a target map in the batch; CAM: Grad-CAM of the actor's encoder each update).
    ``recipe``: the networks of the shipped left-turn YAML of that recipe (``reward``: the
    critic on the privileged state, the actor every ``loss.policy_delay``-th update)."""
    torch.set_num_threads(threads)
    over = [("method", method), ("loss.guidance_updates", "1000000000")]
    if recipe == "imitation":
        over.append(("network.shared_critic_encoder", str(optimised)))
    cfg = load_config("td3", scenario="left_turn", recipe=recipe, overrides=over)
    delay = cfg["loss"]["policy_delay"]
    spec = Bounded(-1.0, 1.0, (1,))
    actor, critic, _ = make_td3_modules(cfg, spec)
    if not optimised:  # the actor's encoder back to contiguous memory
        enc = actor.module.encoder
        enc.memory_format = torch.contiguous_format
        enc.conv.to(memory_format=torch.contiguous_format)
    if compile_:  # the networks' entry points the loss calls (the critic's forward uses values)
        actor.module.forward = torch.compile(actor.module.forward)
        critic.module.values = torch.compile(critic.module.values)
    loss = make_td3_loss(cfg, actor, critic, spec)
    upd = SoftUpdate(loss, tau=0.001)
    pa = [p for p in loss.actor_network_params.values(True, True) if p.requires_grad]
    pc = [p for p in loss.qvalue_network_params.values(True, True) if p.requires_grad]
    fused = True if optimised else None  # the trainer uses fused Adam
    oa = torch.optim.Adam(pa, 5e-4, fused=fused)
    oc = torch.optim.Adam(pc, 2e-4, fused=fused)
    td = _batch(batch)
    if method == "aegis":
        td["human_attention"] = torch.rand(batch, *actor.module.encoder.grid)
    count = [0]

    def one() -> None:
        lq, _ = loss.value_loss(td)
        oc.zero_grad(set_to_none=True)
        lq.backward()
        oc.step()
        if count[0] % delay == 0:
            la, _ = loss.actor_loss(td) if optimised else TD3Loss.actor_loss(loss, td)
            oa.zero_grad(set_to_none=True)
            la.backward()
            oa.step()
        count[0] += 1
        upd.step()

    for _ in range(5 if not compile_ else 10):
        one()
    t = time.perf_counter()
    for _ in range(n):
        one()
    return n / (time.perf_counter() - t)


def augmentation_seconds(
    threads: int, n: int, *, batch: int, shift: int = 0, class_noise: float = 0.0
) -> float:
    """Seconds one sampled batch's augmentation takes (observation and next observation).
    The frames are blocky (class regions of 9×10 px, like a rendered scene's boundaries):
    the noise's cost grows with the boundary pixels, which uniform random ids make all."""
    torch.set_num_threads(threads)
    aug = sample_augmentation(shift=shift, class_noise=class_noise)
    g = torch.Generator().manual_seed(0)

    def blocky() -> torch.Tensor:
        cells = torch.randint(0, 28, (batch, 3, 5, 8), dtype=torch.uint8, generator=g)
        return cells.repeat_interleave(9, 2).repeat_interleave(10, 3)

    td = TensorDict({"pixels": blocky(), ("next", "pixels"): blocky()}, [batch])
    aug(td.clone())  # warm up
    t0 = time.perf_counter()
    for _ in range(n):
        aug(td.clone())
    return (time.perf_counter() - t0) / n


def ppo_seconds_per_minibatch(
    threads: int, n: int, *, layout: str, minibatch: int = 64, encoding: str = "id"
) -> float:
    """Seconds per PPO minibatch update (DOS1, three cameras). ``layout``: ``separate`` (the
    value network on an encoder of its own), ``twice`` (one shared trunk, run by the policy
    and again by the value term), ``once`` (the trainer's: the value head reads the policy
    pass's features). ``encoding``: ``network.class_encoding`` (``id``: one channel per
    frame; ``groups``: five one-hot channels per frame, the DOS1 / DOS2 YAMLs'; ``groups2d``:
    the five groups as points on a circle, two channels per frame)."""
    torch.set_num_threads(threads)
    cfg = load_config(
        "ppo",
        scenario="dos1",
        recipe="imitation",
        overrides=[("method", "vanilla"), ("network.class_encoding", encoding)],
    )
    spec = Bounded(-1.0, 1.0, (1,))
    actor, critic = make_ppo_modules(cfg, spec)
    if layout == "separate":
        critic = copy.deepcopy(critic)
    loss = make_ppo_loss(cfg, actor, critic, one_trunk_pass=layout == "once")
    opt = torch.optim.Adam(loss.parameters(), 3e-4)
    b = minibatch
    td = TensorDict(
        {
            "pixels": torch.randint(0, 28, (b, 9, 45, 80), dtype=torch.uint8),
            "action": torch.rand(b, 1) * 1.8 - 0.9,
            "action_log_prob": torch.randn(b),
            "ego_speed": torch.rand(b, 1) * 9,
            "expert_action": torch.rand(b, 1) * 2 - 1,
            "advantage": torch.randn(b, 1),
            "value_target": torch.randn(b, 1),
        },
        [b],
    )

    def one() -> None:
        out = loss(td)
        total = out["loss_objective"] + out["loss_critic"] + out["loss_entropy"] + out["loss_demo"]
        opt.zero_grad(set_to_none=True)
        total.backward()
        opt.step()

    for _ in range(2):
        one()
    t = time.perf_counter()
    for _ in range(n):
        one()
    return (time.perf_counter() - t) / n


def training_shares(frames: int, method: str) -> dict[str, float]:
    from aegis.trainers.td3 import train

    with tempfile.TemporaryDirectory() as d:
        cfg = load_config(
            "td3",
            scenario="left_turn",
            overrides=[
                ("method", method),
                ("total_frames", str(frames)),
                ("run_dir", d),
                ("collector.init_random_frames", "100"),
                ("bc.pretrain", "false"),  # the cloned start is a separate phase, not timed here
                ("logger.backend", "none"),
                ("eval.every_frames", "1000000"),
                ("eval.episodes", "1"),
                ("checkpoint.every_frames", "1000000"),
                ("checkpoint.replay", "false"),
            ],
        )
        t0 = time.perf_counter()
        s = train(copy.deepcopy(cfg))
        wall = time.perf_counter() - t0
    tm = s["timers"]
    return {
        "wall_s": wall,
        "frames_per_s": s["frames"] / wall,
        "updates_per_s": s["updates"] / max(tm["update"], 1e-9),
        "collect_share": tm["collect"] / wall,
        "update_share": tm["update"] / wall,
        "attention_share": s.get("attention_seconds", 0.0) / wall,
    }


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--updates", type=int, default=40)
    p.add_argument("--frames", type=int, default=600)
    p.add_argument("--compile", action="store_true")
    p.add_argument(
        "--method", default="aegis", help="aegis (with the attention transform) or vanilla"
    )
    args = p.parse_args()
    rb = load_config("td3", scenario="left_turn")  # the shipped (reward) recipe
    big, delay = rb["replay_buffer"]["batch_size"], rb["loss"]["policy_delay"]
    rows = [
        (
            "naive (2 vmapped critics), 1 thread",
            16,
            updates_per_second(1, args.updates, optimised=False),
        ),
        (
            "naive (2 vmapped critics), 2 threads",
            16,
            updates_per_second(2, args.updates, optimised=False),
        ),
        ("optimised (shared twin encoder), 1 thread", 16, updates_per_second(1, args.updates)),
        ("optimised (shared twin encoder), 2 threads", 16, updates_per_second(2, args.updates)),
    ]
    shipped = [
        (
            f"reward recipe (state critic, delay {delay}), {t} thr",
            big,
            updates_per_second(t, args.updates, recipe="reward", batch=big),
        )
        for t in (1, 2)
    ]
    rows += shipped
    if args.compile:
        rows.append(
            (
                "optimised + torch.compile, 2 threads",
                16,
                updates_per_second(2, args.updates, compile_=True),
            )
        )
    guided = [
        (
            "guidance on, AEGIS target (in the batch), 2 thr",
            16,
            updates_per_second(2, args.updates, method="aegis"),
        ),
        (
            "guidance on, CAM target (Grad-CAM), 2 threads",
            16,
            updates_per_second(2, args.updates, method="cam"),
        ),
    ]
    rows += guided
    base = rows[0][1] * rows[0][2]
    print(f"\nguided-TD3 gradient updates (reference: {PAPER_NAIVE})\n")
    print(f"{'':48s} {'batch':>5s} {'updates/s':>10s} {'samples/s':>10s} {'vs naive':>9s}")
    for name, b, r in rows:
        print(f"{name:48s} {b:5d} {r:10.1f} {r * b:10.0f} {r * b / base:9.2f}")
    print(f"CAM-guided update time / AEGIS-guided: {guided[0][2] / guided[1][2]:.2f}×")
    cfg = load_config("ppo", scenario="dos1", recipe="imitation")
    o, total = cfg["optim"], cfg["total_frames"]
    per_run = total * o["epochs"] / o["minibatch"]
    print(
        f"\nPPO minibatch of {o['minibatch']} on DOS (3 cameras), {o['epochs']} epochs; "
        f"a {total:,}-frame run is {per_run:,.0f} minibatch updates\n"
    )
    print(f"{'':48s} {'s/minibatch':>12s} {'run [h]':>8s} {'speed-up':>9s}")
    layouts = {
        "separate": "separate encoders",
        "twice": "shared trunk, run twice",
        "once": "shared trunk, run once (trainer)",
    }
    prow = [
        (f"{name}, {t} thread{'s' * (t > 1)}", ppo_seconds_per_minibatch(t, 5, layout=key))
        for key, name in layouts.items()
        for t in (1, 2)
    ]
    encodings = {"groups": "one-hot class groups", "groups2d": "class groups in the plane"}
    prow += [
        (
            f"run once, {name}, {t} thread{'s' * (t > 1)}",
            ppo_seconds_per_minibatch(t, 5, layout="once", encoding=key),
        )
        for key, name in encodings.items()
        for t in (1, 2)
    ]
    for name, sec in prow:
        print(f"{name:48s} {sec:12.3f} {sec * per_run / 3600:8.2f} {prow[0][1] / sec:9.2f}")
    upd = shipped[0][2]  # the shipped recipe's updates/s, 1 thread
    print(f"\nsample augmentation, batch {big}, 1 thread (the update: {1e3 / upd:.0f} ms)\n")
    print(f"{'':48s} {'ms/batch':>9s} {'vs update':>10s}")
    for name, kw in (
        ("random shift 3 px", {"shift": 3}),
        ("class-id noise 0.1", {"class_noise": 0.1}),
        ("both", {"shift": 3, "class_noise": 0.1}),
    ):
        sec = augmentation_seconds(1, 4 * args.updates, batch=big, **kw)
        print(f"{name:48s} {sec * 1e3:9.1f} {sec * upd:10.1%}")
    torch.set_num_threads(2)
    sh = training_shares(args.frames, args.method)
    print(
        f"\nshort {args.method} training run ({args.frames} frames, 1 update/frame, "
        "2 threads; attention transform off after the 500-update guidance window):"
    )
    print(f"  env frames/s during training  {sh['frames_per_s']:.1f}")
    print(f"  updates/s inside the loop     {sh['updates_per_s']:.1f}")
    print(f"  share collecting (env+policy) {sh['collect_share']:.1%}")
    print(f"  share updating                {sh['update_share']:.1%}")
    print(f"  share in the attention network {sh['attention_share']:.1%}")


if __name__ == "__main__":
    main()
