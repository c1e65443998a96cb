"""Train the human-attention U-Net: ``python -m aegis.attention.train --data data/gaze``.

BCE against the 10-frame gaze maps; splits by participant *and* town — train: participants
0–13 in the train towns; validation (early stopping): participants 14–15, train towns;
test (``aegis.attention.evaluate``): participants 16–19 in the unseen test towns. The best
validation checkpoint is written atomically with its metadata (and a model card).

*Distillation* (``--teacher FILE --distill λ``): a narrower student learns from
``(1 − λ)·BCE(student, gaze map) + λ·BCE(student, teacher map)`` — the frozen teacher (e.g.
the paper's width-24 network trained by this command) supplies dense soft targets.
``--distill-kl μ`` adds μ·KL(teacher ‖ student) between the two maps normalised to spatial
distributions — the quantity the saliency metrics (KL, SIM, CC) compare, which a per-pixel BCE
weights weakly where both maps are small. ``--lr-schedule cosine`` decays the learning rate to
zero over the planned epochs (per batch).

*Recorded people* (``aegis.attention.collect``: a dataset whose card says ``gaze_kind:
mouse``): such a dataset has one or a few people, so it splits by episode — every fifth
episode (``episode % 5 == 4``) validates, the rest train. ``--data`` takes several dataset
folders (their rows concatenated); ``--synthetic DIR`` mixes a synthetic-observer dataset in
(its own participant/town split) and ``--synthetic-weight w`` makes ``w`` of each epoch's
frames synthetic (default 0.5), the rest recorded. The model card written beside the weights
(``<weights>.card.md``) names every source: which kind of gaze, how many people and frames.
"""

from __future__ import annotations

import argparse
import json
import logging
import shlex
import sys
import time
from pathlib import Path

import torch
import torch.nn.functional as F
from tensordict import TensorDict

from aegis.attention.dataset import GAZE_SOURCES, load_dataset
from aegis.attention.gaze_maps import gaze_maps, window_points
from aegis.attention.model_io import WEIGHTS, load_human_attention, save_model
from aegis.attention.unet import AttentionUNet

log = logging.getLogger(__name__)

SPLITS = {"train": (range(0, 14), 0), "val": (range(14, 16), 0), "test": (range(16, 20), 1)}


def split_index(data, name: str) -> torch.Tensor:
    """Row indices of a split (participants × town)."""
    if name not in SPLITS:
        raise ValueError(f"unknown split {name!r}; valid: {sorted(SPLITS)}")
    people, town = SPLITS[name]
    mask = torch.isin(data["participant"], torch.tensor(list(people))) & (data["town"] == town)
    return torch.nonzero(mask).squeeze(-1)


def recorded_split(data, name: str) -> torch.Tensor:
    """Row indices of a recorded (mouse) dataset's split: every fifth episode validates."""
    val = data["episode"] % 5 == 4
    if name == "train":
        return torch.nonzero(~val).squeeze(-1)
    if name == "val":
        return torch.nonzero(val).squeeze(-1)
    raise ValueError(f"a recorded dataset has splits 'train' and 'val', got {name!r}")


def dataset_card(root: Path) -> dict:
    path = Path(root) / "card.json"
    return json.loads(path.read_text()) if path.exists() else {}


def load_sources(
    data_dirs: list[Path], synthetic: Path | None = None
) -> tuple[TensorDict, dict[str, torch.Tensor], list[dict]]:
    """The datasets' rows concatenated (episode ids kept apart), the train / val rows of each
    kind (``recorded``: mouse datasets, by episode; ``synthetic``: observer or eye-tracker
    datasets, by participant and town) and one summary per source for the model card."""
    parts, splits, sources, rows, episodes = [], {}, [], 0, 0
    for d, forced in [
        *((d, None) for d in data_dirs),
        *([(synthetic, "synthetic")] if synthetic else []),
    ]:
        td = load_dataset(d)
        card = dataset_card(d)
        kind = card.get("gaze_kind") or (
            "synthetic" if card.get("synthetic", True) else "eye_tracker"
        )
        group = "recorded" if kind == "mouse" else "synthetic"
        if forced == "synthetic" and group != "synthetic":
            raise ValueError(f"--synthetic {str(d)!r} is a recorded dataset ({kind})")
        for name in ("train", "val"):
            idx = recorded_split(td, name) if group == "recorded" else split_index(td, name)
            splits.setdefault(f"{group}_{name}", []).append(idx + rows)
        td["episode"] = td["episode"] + episodes
        episodes = int(td["episode"].max()) + 1
        rows += td.shape[0]
        parts.append(td)
        sources.append(
            {
                "dataset": str(d),
                "gaze_kind": kind,
                "gaze_source": GAZE_SOURCES.get(kind, kind),
                "people": len(card.get("people", {})) or len(card.get("participants", [])),
                "frames": int(td.shape[0]),
                "valid_gaze_frames": int(td["gaze_valid"].sum()),
            }
        )
    cat = {k: torch.cat(v) for k, v in splits.items()}
    return torch.cat(parts, 0), cat, sources


def write_model_card(out: Path, sources: list[dict], result: dict) -> Path:
    """``<weights>.card.md``: what the network learned from, and how it trained."""
    path = out.with_name(out.stem + ".card.md")
    lines = [
        f"# Human-attention network `{out.name}` — model card",
        "",
        "## Trained on",
        "",
    ]
    for src in sources:
        lines.append(
            f"- `{src['dataset']}`: **{src['gaze_source']}** — {src['people']} "
            f"{'person' if src['people'] == 1 else 'people'}, {src['frames']} frames "
            f"({src['valid_gaze_frames']} with valid gaze)"
        )
    lines += [
        "",
        f"Best validation BCE {result['best_val_bce']:.5f} at epoch {result['best_epoch']}, "
        f"{result['train_frames']} training frames, width {result['width']}"
        + (
            f", {result['synthetic_weight']:.0%} of each epoch synthetic"
            if result.get("mixed")
            else ""
        )
        + ".",
    ]
    path.write_text("\n".join(lines) + "\n")
    return path


def batch(data, idx: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    pts, ok = window_points(data, idx)
    maps, fix = gaze_maps(pts, ok)
    return data["frame"][idx], maps, fix


def val_loss(model: AttentionUNet, data, idx: torch.Tensor, bs: int = 64) -> float:
    model.eval()
    tot, n = 0.0, 0
    with torch.no_grad():
        for i in range(0, idx.numel(), bs):
            x, y, _ = batch(data, idx[i : i + bs])
            tot += float(F.binary_cross_entropy_with_logits(model.logits(x), y, reduction="sum"))
            n += y.numel()
    model.train()
    return tot / max(n, 1)


def spatial_kl(student_logits: torch.Tensor, teacher_map: torch.Tensor) -> torch.Tensor:
    """Mean over the batch of KL(teacher ‖ student) [nats] between ``(B, H, W)`` maps, each
    normalised to sum to one over its pixels (student: sigmoid of its logits)."""
    log_s = F.logsigmoid(student_logits).flatten(1)
    log_s = log_s - torch.logsumexp(log_s, dim=1, keepdim=True)
    t = teacher_map.flatten(1)
    t = t / t.sum(1, keepdim=True).clamp_min(1e-12)
    return (t * (torch.log(t.clamp_min(1e-12)) - log_s)).sum(1).mean()


def train(
    data_dir: Path | list[Path],
    out: Path,
    *,
    width: int,
    epochs: int,
    frames_per_epoch: int,
    batch_size: int,
    lr: float,
    patience: int,
    seed: int,
    val_frames: int,
    teacher: Path | None = None,
    distill: float = 0.5,
    distill_kl: float = 0.0,
    lr_schedule: str = "constant",
    synthetic: Path | None = None,
    synthetic_weight: float = 0.5,
) -> dict:
    if not 0.0 <= distill <= 1.0:
        raise ValueError(f"distill must be in [0, 1], got {distill!r}")
    if distill_kl < 0.0:
        raise ValueError(f"distill_kl must be >= 0, got {distill_kl!r}")
    if lr_schedule not in ("constant", "cosine"):
        raise ValueError(f"lr_schedule must be 'constant' or 'cosine', got {lr_schedule!r}")
    if not 0.0 <= synthetic_weight <= 1.0:
        raise ValueError(f"synthetic_weight must be in [0, 1], got {synthetic_weight!r}")
    torch.manual_seed(seed)
    teacher_net = load_human_attention(teacher) if teacher is not None else None
    dirs = [Path(data_dir)] if isinstance(data_dir, (str, Path)) else [Path(d) for d in data_dir]
    data, splits, sources = load_sources(dirs, synthetic)
    empty = torch.zeros(0, dtype=torch.long)
    rec_tr, syn_tr = splits.get("recorded_train", empty), splits.get("synthetic_train", empty)
    tr = torch.cat([rec_tr, syn_tr])
    va = torch.cat([splits.get("recorded_val", empty), splits.get("synthetic_val", empty)])
    if tr.numel() == 0 or va.numel() == 0:
        raise ValueError(
            f"datasets {[str(d) for d in dirs]!r} lack train/val rows: a synthetic dataset "
            "needs participants 0-15 in --towns train, a recorded one at least 5 episodes "
            "(every fifth validates)"
        )
    mixed = rec_tr.numel() > 0 and syn_tr.numel() > 0
    g = torch.Generator().manual_seed(seed)
    va = va[torch.randperm(va.numel(), generator=g)[:val_frames]]
    model = AttentionUNet(width=width)
    opt = torch.optim.Adam(model.parameters(), lr=lr)
    n_batches = epochs * -(-min(frames_per_epoch, tr.numel()) // batch_size)
    sched = (
        torch.optim.lr_scheduler.CosineAnnealingLR(opt, T_max=n_batches)
        if lr_schedule == "cosine"
        else None
    )
    best, best_epoch, history = float("inf"), -1, []
    t0 = time.perf_counter()
    for epoch in range(epochs):
        if mixed:  # synthetic_weight of the epoch's frames from the synthetic observers
            n_syn = round(synthetic_weight * frames_per_epoch)
            pick = [
                syn_tr[torch.randint(syn_tr.numel(), (n_syn,), generator=g)],
                rec_tr[torch.randint(rec_tr.numel(), (frames_per_epoch - n_syn,), generator=g)],
            ]
            order = torch.cat(pick)[torch.randperm(frames_per_epoch, generator=g)]
        else:
            order = tr[torch.randperm(tr.numel(), generator=g)[:frames_per_epoch]]
        run = 0.0
        for i in range(0, order.numel(), batch_size):
            x, y, _ = batch(data, order[i : i + batch_size])
            logits = model.logits(x)
            loss = F.binary_cross_entropy_with_logits(logits, y)
            if teacher_net is not None:
                with torch.no_grad():
                    soft = teacher_net(x)
                loss = (1.0 - distill) * loss + distill * F.binary_cross_entropy_with_logits(
                    logits, soft
                )
                if distill_kl > 0.0:
                    loss = loss + distill_kl * spatial_kl(logits, soft)
            opt.zero_grad(set_to_none=True)
            loss.backward()
            opt.step()
            if sched is not None:
                sched.step()
            run += float(loss.detach()) * x.shape[0]
        v = val_loss(model, data, va)
        history.append({"epoch": epoch, "train_bce": run / order.numel(), "val_bce": v})
        log.info("epoch %d train %.5f val %.5f", epoch, run / order.numel(), v)
        if v < best:
            best, best_epoch = v, epoch
            meta = {"val_bce": v, "epoch": epoch, "width": width, "sources": sources}
            if teacher is not None:
                meta.update(teacher=str(teacher), distill=distill, distill_kl=distill_kl)
            save_model(model, out, meta)
        elif epoch - best_epoch >= patience:
            log.info("early stop at epoch %d (best %d)", epoch, best_epoch)
            break
    result = {
        "best_val_bce": best,
        "best_epoch": best_epoch,
        "history": history,
        "seconds": time.perf_counter() - t0,
        "train_frames": int(tr.numel()),
        "width": width,
        "teacher": None if teacher is None else str(teacher),
        "distill": distill if teacher is not None else 0.0,
        "distill_kl": distill_kl if teacher is not None else 0.0,
        "lr_schedule": lr_schedule,
        "sources": sources,
        "mixed": mixed,
        "synthetic_weight": synthetic_weight if mixed else 0.0,
    }
    result["model_card"] = str(write_model_card(out, sources, result))
    return result


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--data", type=Path, nargs="+", required=True, help="dataset folder(s)")
    p.add_argument("--synthetic", type=Path, default=None, help="mix this synthetic dataset in")
    p.add_argument(
        "--synthetic-weight", type=float, default=0.5, help="share of synthetic frames per epoch"
    )
    p.add_argument("--out", type=Path, default=WEIGHTS)
    p.add_argument("--width", type=int, default=24)
    p.add_argument("--epochs", type=int, default=30)
    p.add_argument("--frames-per-epoch", type=int, default=4000)
    p.add_argument("--val-frames", type=int, default=1500)
    p.add_argument("--batch-size", type=int, default=32)
    p.add_argument("--lr", type=float, default=2e-3)
    p.add_argument("--patience", type=int, default=3)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--threads", type=int, default=2)
    p.add_argument("--teacher", type=Path, default=None, help="weights of a teacher network")
    p.add_argument("--distill", type=float, default=0.5, help="weight of the teacher term")
    p.add_argument(
        "--distill-kl", type=float, default=0.0, help="weight of KL(teacher || student) maps"
    )
    p.add_argument("--lr-schedule", choices=["constant", "cosine"], default="constant")
    args = p.parse_args(argv)
    logging.basicConfig(level=logging.INFO, format="%(message)s")
    torch.set_num_threads(args.threads)
    res = train(
        args.data,
        args.out,
        width=args.width,
        epochs=args.epochs,
        frames_per_epoch=args.frames_per_epoch,
        batch_size=args.batch_size,
        lr=args.lr,
        patience=args.patience,
        seed=args.seed,
        val_frames=args.val_frames,
        teacher=args.teacher,
        distill=args.distill,
        distill_kl=args.distill_kl,
        lr_schedule=args.lr_schedule,
        synthetic=args.synthetic,
        synthetic_weight=args.synthetic_weight,
    )
    res["command"] = "python -m aegis.attention.train " + shlex.join(sys.argv[1:])
    (args.out.parent / f"{args.out.stem}.train.json").write_text(json.dumps(res, indent=1))
    log.info(
        "best val BCE %.5f at epoch %d (%.0f s)",
        res["best_val_bce"],
        res["best_epoch"],
        res["seconds"],
    )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
