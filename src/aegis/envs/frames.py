"""Compose palette-coloured camera images and the bird's-eye view into one RGB frame."""

from __future__ import annotations

import cv2
import numpy as np

from aegis.envs.classes import colorize


def compose_frame(core, *, scale: int = 4) -> np.ndarray:
    """Policy cameras side by side (upscaled ×``scale``) next to the BEV, as RGB uint8.

    Args:
        core: a :class:`aegis.envs.core.DrivingCore` after ``reset``.
        scale: integer upscaling of the 45×80 camera images.
    """
    pix = core.raster.render(core.world.ego, core.world.actors)
    cams = [
        cv2.resize(
            colorize(p), (p.shape[1] * scale, p.shape[0] * scale), interpolation=cv2.INTER_NEAREST
        )
        for p in pix
    ]
    strip = np.concatenate(cams, axis=1)
    h = strip.shape[0]
    bev = colorize(core.bev())
    bev = cv2.resize(bev, (h, h), interpolation=cv2.INTER_NEAREST)
    frame = np.concatenate([strip, bev], axis=1)
    info = core.info
    text = f"t={core.world.time:5.1f}s v={info.ego_speed:4.1f}m/s ttc={info.ttc:3.1f}s"
    if info.collision:
        text += " COLLISION"
    elif info.goal:
        text += " GOAL"
    cv2.putText(
        frame, text, (4, h - 6), cv2.FONT_HERSHEY_SIMPLEX, 0.4, (255, 255, 255), 1, cv2.LINE_AA
    )
    return np.ascontiguousarray(frame)
