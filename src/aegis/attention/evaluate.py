"""Held-out evaluation: ``python -m aegis.attention.evaluate --data data/gaze --json out.json``.

``--agreement``: the data are a recorded session's dataset (``aegis.attention.collect``);
reports how its people agree with the synthetic observers on the same frames
(:mod:`aegis.attention.agreement`: CC, SIM, KL, NSS).

Learned model vs a centred Gaussian on the test split (participants 16–19 in the unseen test
towns), like the paper's table: KL, NSS, SIM, CC, IG (bits per fixation; baseline = the
centred Gaussian, so its own IG is 0), plus AUC-Judd.
"""

from __future__ import annotations

import argparse
import json
import logging
from pathlib import Path

import torch

from aegis.attention import metrics as M
from aegis.attention.agreement import KEYS as AKEYS
from aegis.attention.agreement import agreement
from aegis.attention.dataset import load_dataset
from aegis.attention.gaze_maps import centred_gaussian
from aegis.attention.model_io import load_human_attention
from aegis.attention.train import batch, split_index

log = logging.getLogger(__name__)
KEYS = ("kl", "nss", "sim", "cc", "ig", "auc_judd")


def evaluate(
    data_dir: Path,
    weights: Path | None = None,
    *,
    max_frames: int = 2000,
    seed: int = 0,
    reference: Path | None = None,
) -> dict:
    """Metrics of the learned network (and of a ``reference`` network, e.g. a distillation
    teacher, with the relative change ``(learned − reference) / |reference|``) against the
    centred Gaussian on the held-out split."""
    data = load_dataset(data_dir)
    te = split_index(data, "test")
    if te.numel() == 0:
        raise ValueError(
            f"dataset {str(data_dir)!r} has no test frames (participants 16-19 in the test towns)"
        )
    te = te[torch.randperm(te.numel(), generator=torch.Generator().manual_seed(seed))[:max_frames]]
    model = load_human_attention(weights)
    ref = load_human_attention(reference) if reference is not None else None
    base = centred_gaussian()
    names = ["learned", "centred_gaussian"] + (["reference"] if ref is not None else [])
    sums = {name: dict.fromkeys(KEYS, 0.0) for name in names}
    n = 0
    with torch.no_grad():
        for i in range(0, te.numel(), 64):
            x, y, fix = batch(data, te[i : i + 64])
            pred = model(x)
            preds = [("learned", pred), ("centred_gaussian", base.expand_as(pred))]
            if ref is not None:
                preds.append(("reference", ref(x)))
            for name, p in preds:
                s = sums[name]
                s["kl"] += float(M.kl(p, y).sum())
                s["nss"] += float(M.nss(p, fix).sum())
                s["sim"] += float(M.sim(p, y).sum())
                s["cc"] += float(M.cc(p, y).sum())
                s["ig"] += float(M.information_gain(p, fix, base).sum())
                s["auc_judd"] += float(M.auc_judd(p, fix).nansum())
            n += x.shape[0]
    out = {k: {m: v / n for m, v in s.items()} for k, s in sums.items()}
    if ref is not None:
        out["reference_weights"] = str(reference)
        out["relative_to_reference"] = {
            m: (out["learned"][m] - out["reference"][m]) / max(abs(out["reference"][m]), 1e-12)
            for m in KEYS
        }
    out["frames"] = n
    out["split"] = "participants 16-19, test towns"
    out["synthetic_gaze"] = not (Path(data_dir) / "real_gaze.pt").exists()
    out["learned_beats_gaussian"] = {
        m: (out["learned"][m] < out["centred_gaussian"][m])
        if m == "kl"
        else (out["learned"][m] > out["centred_gaussian"][m])
        for m in ("kl", "nss", "sim", "cc", "ig")
    }
    return out


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--data", type=Path, required=True)
    p.add_argument("--weights", type=Path, default=None)
    p.add_argument("--json", type=Path, default=None)
    p.add_argument("--max-frames", type=int, default=2000)
    p.add_argument("--reference", type=Path, default=None, help="e.g. the distillation teacher")
    p.add_argument(
        "--agreement", action="store_true", help="recorded people vs the synthetic observers"
    )
    args = p.parse_args(argv)
    logging.basicConfig(level=logging.INFO, format="%(message)s")
    if args.agreement:
        res = agreement(args.data, weights=args.weights)
        rows = [f"{'vs the recording':22s}" + "".join(f"{k:>9s}" for k in AKEYS)]
        for name in ("synthetic_observers", "learned_network", "centred_gaussian"):
            rows.append(f"{name:22s}" + "".join(f"{res[name][k]:9.3f}" for k in AKEYS))
        log.info("%s\n%d frames", "\n".join(rows), res["frames"])
        if args.json:
            args.json.write_text(json.dumps(res, indent=1))
        return 0
    res = evaluate(args.data, args.weights, max_frames=args.max_frames, reference=args.reference)
    rows = [f"{'':18s}" + "".join(f"{k:>9s}" for k in KEYS)]
    for name in [k for k in ("learned", "reference", "centred_gaussian") if k in res]:
        rows.append(f"{name:18s}" + "".join(f"{res[name][k]:9.3f}" for k in KEYS))
    if "relative_to_reference" in res:
        rel = res["relative_to_reference"]
        rows.append(f"{'rel. to reference':18s}" + "".join(f"{rel[k]:+9.1%}" for k in KEYS))
    log.info("\n".join(rows))
    if args.json:
        args.json.write_text(json.dumps(res, indent=1))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
