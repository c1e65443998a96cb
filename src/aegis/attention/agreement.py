"""How different recorded people are from the simulation: agreement between the attention a
session recorded (:mod:`aegis.attention.collect`) and the 20 synthetic observers on the same
frames.

On every frame with a valid recorded sample: the recorded map is the one training uses (the
last 10 frames' points of the same camera, :func:`~aegis.attention.gaze_maps.gaze_maps`),
the synthetic map pools the 20 observers' points of that frame on that camera. Reported: CC
and SIM between the two maps, KL(recorded ‖ synthetic), NSS of the synthetic map at the
recorded point — and the same for the centred Gaussian and the shipped (or a given)
human-attention network against the recording, so the numbers have a floor and a reference.
Frames where no observer looked at the participant's camera (DOS's side cameras) have no
synthetic map and are counted apart.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import torch

from aegis.attention import metrics as M
from aegis.attention.dataset import load_dataset
from aegis.attention.gaze_maps import centred_gaussian, gaze_maps, window_points
from aegis.attention.model_io import load_human_attention
from aegis.attention.replays import load_replay

KEYS = ("cc", "sim", "kl", "nss")


def _scores(pred: torch.Tensor, ref: torch.Tensor, fix: torch.Tensor) -> dict[str, torch.Tensor]:
    return {
        "cc": M.cc(pred, ref),
        "sim": M.sim(pred, ref),
        "kl": M.kl(pred, ref),
        "nss": M.nss(pred, fix),
    }


def agreement(dataset: Path, *, weights: Path | None = None) -> dict:
    """Agreement of a recorded dataset with the synthetic observers (module docstring)."""
    dataset = Path(dataset)
    card = json.loads((dataset / "card.json").read_text())
    if card.get("gaze_kind") != "mouse" or "replays" not in card:
        raise ValueError(
            f"{str(dataset)!r} is not a recorded session's dataset (aegis.attention.collect "
            "--finish writes one)"
        )
    data = load_dataset(dataset)
    replays = {}
    for ep in data["episode"].unique().tolist():
        replays[ep] = load_replay(Path(card["replays"]) / f"episode-{ep:04d}.npz")
    rows = torch.nonzero(data["gaze_valid"]).squeeze(-1)
    pts, ok = window_points(data, rows)
    ref, _ = gaze_maps(pts, ok)
    _, fix = gaze_maps(data["gaze"][rows][:, None], torch.ones(rows.numel(), 1, dtype=torch.bool))
    obs_pts, obs_ok = [], []
    for r in rows.tolist():
        rep = replays[int(data["episode"][r])]
        t, cam = int(data["index"][r]), int(data["camera"][r])
        obs_pts.append(torch.from_numpy(rep["obs_gaze"][t]))
        obs_ok.append(torch.from_numpy(rep["obs_camera"][t] == cam))
    syn, _ = gaze_maps(torch.stack(obs_pts), torch.stack(obs_ok))
    has = torch.stack(obs_ok).any(1)
    net = load_human_attention(weights)
    with torch.no_grad():
        learned = torch.cat(
            [net(data["frame"][rows[i : i + 64]]) for i in range(0, rows.numel(), 64)]
        )
    base = centred_gaussian().expand_as(ref)
    out: dict = {"dataset": str(dataset), "people": card.get("people", {})}
    for name, pred, mask in (
        ("synthetic_observers", syn, has),
        ("learned_network", learned, torch.ones_like(has)),
        ("centred_gaussian", base, torch.ones_like(has)),
    ):
        s = _scores(pred[mask].double(), ref[mask].double(), fix[mask])
        out[name] = {k: float(np.nanmean(v.numpy())) for k, v in s.items()}
    out["frames"] = int(rows.numel())
    out["frames_without_observers_on_that_camera"] = int((~has).sum())
    out["note"] = "recorded = mouse-contingent attention; KL is KL(recorded || map)"
    return out
