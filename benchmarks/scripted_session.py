"""A scripted attention-recording session in headless Chromium, end to end.

    python benchmarks/scripted_session.py --out /tmp/people [--path cars|centre]
        [--episodes 8] [--max-steps 150] [--screenshot docs/collect.png]

Starts ``python -m aegis.attention.collect`` for the left turn (train town) at 10 Hz, opens
the page in headless Chromium and moves the mouse while the clips play: ``centre`` holds it
at the picture's centre; ``cars`` puts it on the centroid of the car pixels of the frame on
screen (read from the replay the page is showing; the road centre when no car is in view) —
a stand-in for a person who watches the oncoming stream. Then prints how many rows were
written, the agreement with the synthetic observers (``aegis.attention.evaluate
--agreement``) and trains a network on the recording through ``aegis.attention.train``.
Mouse paths are scripted here: the numbers say how the tool behaves, not how people look.
"""

from __future__ import annotations

import argparse
import json
import re
import shutil
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

CAR = 14  # aegis.envs.classes.CAR


def _target(frame: np.ndarray, path: str) -> tuple[float, float]:
    """Where the scripted pointer goes on a (72, 128) class-id frame, as canvas fractions."""
    if path == "cars":
        ys, xs = np.nonzero(frame == CAR)
        if xs.size:
            return (xs.mean() + 0.5) / 128, (ys.mean() + 0.5) / 72
        return 0.5, 0.6
    return 0.5, 0.5


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    p.add_argument("--out", type=Path, required=True)
    p.add_argument("--path", choices=("cars", "centre"), default="cars")
    p.add_argument("--participant", default=None, help="default: scripted-<path>")
    p.add_argument("--episodes", type=int, default=8)
    p.add_argument("--max-steps", type=int, default=150)
    p.add_argument("--screenshot", type=Path, default=None)
    args = p.parse_args(argv)
    from playwright.sync_api import sync_playwright

    from aegis.attention.replays import load_replay, replay_dir

    who = args.participant or f"scripted-{args.path}"
    cmd = [
        sys.executable, "-m", "aegis.attention.collect", "--scenario", "left_turn",
        "--town", "train", "--participant", who, "--out", str(args.out),
        "--episodes", str(args.episodes), "--max-steps", str(args.max_steps), "--port", "0",
    ]  # fmt: skip
    srv = subprocess.Popen(cmd, stderr=subprocess.PIPE, text=True)
    url = next(m[1] for line in srv.stderr if (m := re.search(r"serving (http://\S+)", line)))
    folder = replay_dir(args.out, "left_turn", "train", 0, args.max_steps)
    replays = [
        load_replay(folder / f"episode-{k:04d}.npz")["attention"] for k in range(args.episodes)
    ]
    t0 = time.perf_counter()
    try:
        with sync_playwright() as pw:
            chromium = shutil.which("chromium") or shutil.which("chromium-browser")
            browser = pw.chromium.launch(executable_path=chromium, args=["--no-sandbox"])
            page = browser.new_page(viewport={"width": 1000, "height": 620})
            page.goto(url)
            page.click("#start")
            box = page.locator("#stage").bounding_box()
            shot = args.screenshot is not None
            while not page.evaluate("window.aegis.done"):
                ep, t = page.evaluate("[window.aegis.episode, window.aegis.frame]")
                if ep >= 0 and t >= 0:
                    fx, fy = _target(replays[ep][t][0], args.path)
                    page.mouse.move(box["x"] + fx * box["width"], box["y"] + fy * box["height"])
                    if shot and ep == 0 and t >= 25:
                        args.screenshot.parent.mkdir(parents=True, exist_ok=True)
                        page.screenshot(path=str(args.screenshot))
                        shot = False
                page.wait_for_timeout(30)
            browser.close()
    finally:
        srv.terminate()
        srv.wait()
    seconds = time.perf_counter() - t0
    session = args.out / who / "left_turn-train"
    dataset = session / "dataset"
    card = json.loads((dataset / "card.json").read_text())
    print(f"session: {seconds:.0f} s, {card['frames']} frames, {card['real_gaze_matched']} valid")
    agree = session / "agreement.json"
    subprocess.run(
        [sys.executable, "-m", "aegis.attention.evaluate", "--agreement", "--data", str(dataset),
         "--json", str(agree)],
        check=True,
    )  # fmt: skip
    print(json.dumps(json.loads(agree.read_text()), indent=1))
    net = session / "net.pt"
    subprocess.run(
        [sys.executable, "-m", "aegis.attention.train", "--data", str(dataset), "--out", str(net),
         "--epochs", "3", "--width", "16", "--frames-per-epoch", "800"],
        check=True,
    )  # fmt: skip
    print(net.with_name("net.card.md").read_text())
    return 0


if __name__ == "__main__":
    sys.exit(main())
