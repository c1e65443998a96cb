"""Look at a scenario as a person would.

    python -m aegis.envs.preview --scenario dos1 --town test --out preview.mp4


Writes a video (``.mp4``/``.avi``) or a PNG strip of palette-coloured policy cameras beside the
bird's-eye view, driven by the scenario's scripted driver (or a fixed throttle).
"""

from __future__ import annotations

import argparse
import logging
from pathlib import Path

import cv2
import numpy as np

from aegis.envs.core import DrivingCore
from aegis.envs.frames import compose_frame
from aegis.envs.scenarios import SCENARIOS, make_scenario
from aegis.envs.town_draw import parse_town

log = logging.getLogger(__name__)


def record(
    scenario: str,
    *,
    town: str | int = "train",
    case: int | str | None = None,
    seed: int = 0,
    steps: int = 300,
    policy: str = "expert",
) -> list[np.ndarray]:
    """RGB frames of one episode. ``policy``: ``"expert"`` or a throttle value like ``"0.6"``."""
    core = DrivingCore(make_scenario(scenario, town=town, case=case))
    try:
        core.reset(seed)
        frames = [compose_frame(core)]
        for _ in range(steps):
            a = core.expert_action() if policy == "expert" else float(policy)
            _, _, term, trunc, _ = core.step(a)
            frames.append(compose_frame(core))
            if term or trunc:
                break
        return frames
    finally:
        core.close()


def write(frames: list[np.ndarray], out: Path, *, fps: int = 10, strip: int = 6) -> None:
    """Save frames as a video, or as a PNG strip of ``strip`` evenly spaced frames."""
    out.parent.mkdir(parents=True, exist_ok=True)
    if out.suffix.lower() == ".png":
        idx = np.linspace(0, len(frames) - 1, min(strip, len(frames))).astype(int)
        cv2.imwrite(str(out), np.concatenate([frames[i] for i in idx], axis=0)[..., ::-1])
        return
    if out.suffix.lower() not in (".mp4", ".avi"):
        raise ValueError(f"--out must end in .mp4, .avi or .png, got {str(out)!r}")
    h, w = frames[0].shape[:2]
    fourcc = cv2.VideoWriter_fourcc(*("mp4v" if out.suffix.lower() == ".mp4" else "MJPG"))
    vw = cv2.VideoWriter(str(out), fourcc, fps, (w, h))
    if not vw.isOpened():
        raise RuntimeError(f"OpenCV could not open a video writer for {str(out)!r}")
    for f in frames:
        vw.write(np.ascontiguousarray(f[..., ::-1]))
    vw.release()


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--scenario", default="left_turn", help=f"one of {sorted(SCENARIOS)}")
    p.add_argument("--town", default="train", help="'train', 'test' or an int seed of a drawn town")
    p.add_argument("--case", default=None, help="DOS case 0..24, 'train' or 'eval'")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--steps", type=int, default=300)
    p.add_argument("--policy", default="expert", help="'expert' or a fixed throttle, e.g. 0.6")
    p.add_argument("--out", type=Path, default=Path("preview.mp4"))
    args = p.parse_args(argv)
    logging.basicConfig(level=logging.INFO, format="%(message)s")
    if args.scenario not in SCENARIOS:
        p.error(f"unknown scenario {args.scenario!r}; valid scenarios: {sorted(SCENARIOS)}")
    try:
        town = parse_town(args.town)
    except ValueError as e:
        p.error(str(e))
    case = args.case
    if case is not None and case not in ("train", "eval"):
        case = int(case)
    frames = record(
        args.scenario,
        town=town,
        case=case,
        seed=args.seed,
        steps=args.steps,
        policy=args.policy,
    )
    write(frames, args.out)
    log.info("wrote %d frames to %s", len(frames), args.out)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
