"""Attention videos like the paper's video figure: segmentation mask | learned human attention
| each method's machine attention, with every method's action trace, on the same frames.

In the fixed-action setting (throttle 0.6) every method sees the same episode, so the columns
differ only in where each policy looks; the trace shows the action each policy *would* take.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import cv2
import numpy as np

from aegis.attention.tokens import TOKEN_OFFSET, TOKEN_STRIDE
from aegis.envs.camera import POLICY_SIZE
from aegis.envs.classes import colorize
from aegis.eval.rollouts import rollouts
from aegis.eval.run import load_actor

COLOURS_BGR = [(40, 40, 220), (60, 170, 60), (200, 120, 30), (0, 140, 255), (160, 60, 160)]
ENCODER_HEIGHT = POLICY_SIZE[0]  # the attention maps live on the policy frame's token grid


def record(
    runs: dict[str, Path], *, town: str = "test", fixed_action: float = 0.6, seed: int = 0
) -> dict[str, Any]:
    """One fixed-action episode per method (same seed, so the same frames): ``frames``
    (T, n_cameras, 72, 128) class ids, ``human`` (T, gh, gw), and per method its ``machine``
    attention (T, gh, gw) and ``action`` (T,)."""
    out: dict[str, Any] = {"methods": {}}
    for name, run in runs.items():
        cfg, actor, _ = load_actor(run)
        kw = {"town": town, "episodes": 1, "fixed_action": fixed_action, "seed": seed}
        (_, r), *_ = list(rollouts(cfg, actor, **kw))
        out.setdefault("frames", r["attention_pixels"].numpy())
        out.setdefault("human", r["human_attention"].numpy())
        t = min(len(out["frames"]), r.numel())
        out["frames"], out["human"] = out["frames"][:t], out["human"][:t]
        out["methods"][name] = {
            "machine": r["machine_attention"].numpy()[:t],
            "action": r["action"].reshape(-1).numpy()[:t],
        }
    for m in out["methods"].values():  # one length for all (episodes end together)
        t = len(out["frames"])
        m["machine"], m["action"] = m["machine"][:t], m["action"][:t]
    return out


def grid_to_image(att: np.ndarray, size: tuple[int, int], n_cameras: int) -> np.ndarray:
    """A token-grid map ``(gh, gw)`` on the image: each token's 4×4 cell of the 45-row encoder
    input, that canvas resized to ``size`` (h, w), scaled to [0, 1]."""
    gh, gw = att.shape
    h, w = ENCODER_HEIGHT, round(ENCODER_HEIGHT * size[1] / size[0])
    canvas = np.zeros((h, w), dtype=np.float32)
    cells = np.kron(att, np.ones((TOKEN_STRIDE, TOKEN_STRIDE), dtype=np.float32))
    canvas[
        TOKEN_OFFSET : TOKEN_OFFSET + gh * TOKEN_STRIDE,
        TOKEN_OFFSET : TOKEN_OFFSET + gw * TOKEN_STRIDE,
    ] = cells
    img = cv2.resize(canvas, (size[1], size[0]), interpolation=cv2.INTER_LINEAR)
    lo, hi = float(img.min()), float(img.max())
    return (img - lo) / (hi - lo) if hi > lo else np.zeros_like(img)


def overlay(mask_rgb: np.ndarray, att01: np.ndarray, alpha: float = 0.75) -> np.ndarray:
    """A heat map over the mask, opaque where the attention is high (the mask shows through
    where it is low)."""
    heat = cv2.applyColorMap((att01 * 255).astype(np.uint8), cv2.COLORMAP_JET)[..., ::-1]
    a = (alpha * att01)[..., None]
    return (mask_rgb * (1 - a) + heat * a).astype(np.uint8)


def _label(img: np.ndarray, text: str) -> np.ndarray:
    img = img.copy()
    cv2.putText(img, text, (4, 14), cv2.FONT_HERSHEY_SIMPLEX, 0.42, (255, 255, 255), 1, cv2.LINE_AA)
    return img


def compose(rec: dict[str, Any], t: int, *, scale: int = 2) -> np.ndarray:
    """The RGB frame at step ``t``: mask | learned human | machine attention of each method,
    above the action traces up to ``t``."""
    frame = rec["frames"][t]  # (n, 72, 128)
    n = frame.shape[0]
    side = np.concatenate(list(frame), axis=1)
    mask = colorize(side)
    size = mask.shape[:2]
    panels = [
        _label(mask, "mask"),
        _label(overlay(mask, grid_to_image(rec["human"][t], size, n)), "learned human"),
    ]
    for name, m in rec["methods"].items():
        panels.append(
            _label(
                overlay(mask, grid_to_image(m["machine"][t], size, n)),
                f"{name} a={m['action'][t]:+.2f}",
            )
        )
    cols = 3 if len(panels) > 3 and n > 1 else len(panels)
    rows = [panels[i : i + cols] for i in range(0, len(panels), cols)]
    rows[-1] += [np.zeros_like(mask)] * (cols - len(rows[-1]))
    top = np.concatenate([np.concatenate(r, axis=1) for r in rows], axis=0)
    top = cv2.resize(
        top, (top.shape[1] * scale, top.shape[0] * scale), interpolation=cv2.INTER_NEAREST
    )
    return np.concatenate([top, _trace(rec, t, top.shape[1])], axis=0)


def _trace(rec: dict[str, Any], t: int, width: int, height: int = 90) -> np.ndarray:
    """Action traces in [−1, 1] of every method up to ``t`` (BGR colours drawn as RGB)."""
    img = np.full((height, width, 3), 30, dtype=np.uint8)
    total = max(len(rec["frames"]) - 1, 1)
    y = lambda a: int((1 - (a + 1) / 2) * (height - 10) + 5)  # noqa: E731
    cv2.line(img, (0, y(0.0)), (width, y(0.0)), (90, 90, 90), 1)
    for k, (name, m) in enumerate(rec["methods"].items()):
        col = COLOURS_BGR[k % len(COLOURS_BGR)][::-1]
        pts = np.array(
            [
                [int(i / total * (width - 1)), y(float(a))]
                for i, a in enumerate(m["action"][: t + 1])
            ]
        )
        if len(pts) > 1:
            cv2.polylines(img, [pts.reshape(-1, 1, 2)], False, col, 2)
        cv2.putText(
            img, name, (6 + 90 * k, height - 6), cv2.FONT_HERSHEY_SIMPLEX, 0.4, col, 1, cv2.LINE_AA
        )
    return img


def _pad16(img: np.ndarray) -> np.ndarray:
    """Pad to multiples of 16 px (H.264 macro blocks) instead of letting the encoder resize."""
    h, w = img.shape[:2]
    return np.pad(img, ((0, -h % 16), (0, -w % 16), (0, 0)))


def write(rec: dict[str, Any], base: Path, *, fps: float = 2.5, keyframes: int = 4) -> list[Path]:
    """``base.mp4`` (H.264, plays in a browser) and ``base.png``: ``keyframes`` evenly spaced
    frames stacked, like the paper's t1 … t4 figure."""
    import imageio.v2 as imageio

    base = Path(base)
    base.parent.mkdir(parents=True, exist_ok=True)
    frames = [_pad16(compose(rec, t)) for t in range(len(rec["frames"]))]
    mp4 = base.with_name(base.name + ".mp4")
    with imageio.get_writer(mp4, fps=fps, codec="libx264", macro_block_size=8, quality=7) as w:
        for f in frames:
            w.append_data(f)
    idx = np.linspace(0, len(frames) - 1, min(keyframes, len(frames))).round().astype(int)
    png = base.with_name(base.name + ".png")
    still = np.concatenate(
        [_label(frames[i], f"t{j + 1}: step {i}") for j, i in enumerate(idx)], axis=0
    )
    cv2.imwrite(str(png), still[..., ::-1])
    return [mp4, png]
