"""Record people's attention in the browser: ``python -m aegis.attention.collect``.

    python -m aegis.attention.collect --scenario left_turn --town train --participant P01 \\
        --out data/people [--episodes 8] [--max-steps 150] [--fps 10] [--port 8765]

Serves a local page (the standard library's HTTP server; nothing leaves the machine) that
plays deterministic replays (:mod:`aegis.attention.replays`: the scripted driver from fixed
seeds, or with ``--replay EVAL.json`` a policy's evaluation episodes; the frames a training
run renders) in the policy cameras' semantic classes, upscaled,
at ``--fps``, **blurred outside a sharp window that follows the mouse** (SALICON's
mouse-contingent viewing): the participant moves the mouse to what they need to see. One row
per (episode, frame) — the mouse position while the frame was shown, normalised to the
camera under it, the time, and whether it is valid (the mouse over a camera and the window
focused) — is appended to ``OUT/<participant>/<scenario>-<town>/gaze.csv`` in
:func:`~aegis.attention.dataset.import_gaze_csv`'s format (plus ``camera`` and
``participant`` columns it ignores). A killed session resumes at the first frame not
recorded (no row is written twice; a row cut by the kill is dropped and its frame replayed).
``session.json`` beside it holds the settings, the software version and every (re)start.
At the end (or with ``--finish``) the frames the participant saw become a gaze dataset
(``dataset/``) and the CSV is imported into it: ``python -m aegis.attention.train --data
OUT/P01/left_turn-train/dataset`` trains on it. Mouse attention is a proxy for gaze, more
dispersed and less consistent between people (docs/attention.md).
"""

from __future__ import annotations

import argparse
import csv
import dataclasses
import io
import json
import logging
import os
import re
import shutil
import threading
import time
import zlib
from http import HTTPStatus
from http.server import BaseHTTPRequestHandler, ThreadingHTTPServer
from pathlib import Path

import cv2
import numpy as np
import torch
from tensordict import TensorDict

import aegis
from aegis.attention.dataset import (
    SCENARIO_IDS,
    TOWN_IDS,
    import_gaze_csv,
    write_card,
    write_shard,
)
from aegis.attention.replays import load_replay, make_replays, policy_replays
from aegis.envs.classes import PALETTE

log = logging.getLogger(__name__)

PAGE = Path(__file__).resolve().parent / "static" / "collect.html"
COLUMNS = ("episode", "frame", "gaze_x", "gaze_y", "timestamp", "valid", "camera", "participant")
_PARTICIPANT = re.compile(r"^[A-Za-z0-9_-]{1,32}$")


@dataclasses.dataclass(frozen=True)
class Settings:
    """A session's settings (stored in ``session.json``). ``window``: radius of the sharp
    window [fraction of a camera's width]; ``blur``: Gaussian blur outside it [camera pixels
    of the 128×72 frame]; ``scale``: screen pixels per frame pixel."""

    scenario: str
    town: str
    participant: str
    seed: int = 0
    episodes: int = 8
    max_steps: int = 150
    fps: float = 10.0
    window: float = 0.1
    blur: float = 3.0
    scale: int = 6
    #: an evaluation JSON of ``python -m aegis.eval``: replay that policy's episodes instead
    #: of the scripted driver's (``episodes`` and ``seed`` are then the evaluation's)
    replay: str | None = None


class Session:
    """A participant's recording: the replays, the CSV and what is in it already."""

    def __init__(self, out: Path, settings: Settings) -> None:
        s = settings
        if not _PARTICIPANT.match(s.participant):
            raise ValueError(
                f"participant must be 1-32 letters, digits, '-' or '_', got {s.participant!r}"
            )
        if s.scenario not in SCENARIO_IDS:
            raise ValueError(f"unknown scenario {s.scenario!r}; valid scenarios: {SCENARIO_IDS}")
        if s.town not in TOWN_IDS:
            raise ValueError(f"town must be one of {TOWN_IDS}, got {s.town!r}")
        if not (s.fps > 0 and 0 < s.window <= 1 and s.blur >= 0 and s.scale >= 1):
            raise ValueError(f"fps > 0, 0 < window <= 1, blur >= 0, scale >= 1; got {s!r}")
        self.settings = s
        self.out = Path(out)
        self.dir = self.out / s.participant / f"{s.scenario}-{s.town}"
        self.csv = self.dir / "gaze.csv"
        self.lock = threading.Lock()
        if s.replay is None:
            self.paths = make_replays(
                self.out,
                scenario=s.scenario,
                town=s.town,
                seed=s.seed,
                episodes=s.episodes,
                max_steps=s.max_steps,
            )
        else:
            self.paths, meta = policy_replays(self.out, Path(s.replay), max_steps=s.max_steps)
            if (meta["scenario"], meta["town"]) != (s.scenario, s.town):
                raise ValueError(
                    f"{s.replay!r} holds {meta['scenario']} episodes in the {meta['town']} "
                    f"town, not {s.scenario} in {s.town}"
                )
        self.lengths, self.cameras = [], 0
        for p in self.paths:
            r = load_replay(p)
            self.lengths.append(int(r["attention"].shape[0]))
            self.cameras = int(r["attention"].shape[1])
        self._png: dict[int, list[bytes]] = {}
        self.recorded: set[tuple[int, int]] = set()
        self._open_csv()
        self._write_sidecar()

    # ------------------------------------------------------------------ the CSV
    def _open_csv(self) -> None:
        self.dir.mkdir(parents=True, exist_ok=True)
        if self.csv.exists():
            data = self.csv.read_bytes()
            if data and not data.endswith(b"\n"):  # a row cut by a kill: drop it
                data = data[: data.rfind(b"\n") + 1]
                with open(self.csv, "r+b") as fh:
                    fh.truncate(len(data))
            for row in csv.DictReader(io.StringIO(data.decode())):
                self.recorded.add((int(row["episode"]), int(row["frame"])))
        new = not self.csv.exists() or self.csv.stat().st_size == 0
        self._fh = open(self.csv, "a", newline="")
        self._w = csv.writer(self._fh)
        if new:
            self._w.writerow(COLUMNS)
            self._flush()

    def _flush(self) -> None:
        self._fh.flush()
        os.fsync(self._fh.fileno())

    def _write_sidecar(self) -> None:
        path = self.dir / "session.json"
        old = json.loads(path.read_text()) if path.exists() else {}
        if old.get("settings", dataclasses.asdict(self.settings)) != dataclasses.asdict(
            self.settings
        ):
            raise ValueError(
                f"{str(path)!r} was recorded with other settings {old['settings']!r}: "
                "use another --out or participant"
            )
        starts = [*old.get("starts", []), {"time": time.time(), "rows": len(self.recorded)}]
        meta = {
            "participant": self.settings.participant,
            "kind": "mouse-contingent attention (blurred-window viewing)",
            "settings": dataclasses.asdict(self.settings),
            "aegis_version": aegis.__version__,
            "cameras": self.cameras,
            "episode_frames": self.lengths,
            "starts": starts,
        }
        tmp = path.with_name(".session.json.tmp")
        tmp.write_text(json.dumps(meta, indent=1))
        os.replace(tmp, path)

    def next_frame(self) -> tuple[int, int] | None:
        """The first (episode, frame) not recorded yet, in playing order."""
        for ep, n in enumerate(self.lengths):
            for t in range(n):
                if (ep, t) not in self.recorded:
                    return ep, t
        return None

    def add(self, rows: list[dict]) -> dict[str, int]:
        """Append valid new rows; rows already recorded are skipped. Bad rows raise."""
        clean = []
        for r in rows:
            ep, t = int(r["episode"]), int(r["frame"])
            if not (0 <= ep < len(self.lengths) and 0 <= t < self.lengths[ep]):
                raise ValueError(f"no frame {t} in episode {ep}")
            cam = int(r["camera"])
            if not 0 <= cam < self.cameras:
                raise ValueError(f"camera must be in [0, {self.cameras}), got {cam}")
            x = min(max(float(r["x"]), 0.0), 1.0)
            y = min(max(float(r["y"]), 0.0), 1.0)
            clean.append((ep, t, x, y, float(r["timestamp"]), int(bool(r["valid"])), cam))
        written = 0
        with self.lock:
            for ep, t, x, y, ts, ok, cam in clean:
                if (ep, t) in self.recorded:
                    continue
                self._w.writerow(
                    [ep, t, f"{x:.5f}", f"{y:.5f}", f"{ts:.3f}", ok, cam, self.settings.participant]
                )
                self.recorded.add((ep, t))
                written += 1
            self._flush()
        return {"written": written, "skipped": len(clean) - written}

    def close(self) -> None:
        self._fh.close()

    # ------------------------------------------------------------------ frames
    def frame_png(self, ep: int, t: int) -> bytes:
        if ep not in self._png:
            if len(self._png) > 4:
                self._png.pop(next(iter(self._png)))
            att = load_replay(self.paths[ep])["attention"]
            s = self.settings.scale
            pngs = []
            for frame in att:
                rgb = PALETTE[np.concatenate(list(frame), axis=1)].astype(np.uint8)
                big = cv2.resize(rgb, None, fx=s, fy=s, interpolation=cv2.INTER_NEAREST)
                pngs.append(cv2.imencode(".png", big[..., ::-1])[1].tobytes())
            self._png[ep] = pngs
        return self._png[ep][t]

    def state(self) -> dict:
        nxt = self.next_frame()
        return {
            "settings": dataclasses.asdict(self.settings),
            "episodes": self.lengths,
            "cameras": self.cameras,
            "frame_size": [128, 72],
            "next": None if nxt is None else list(nxt),
            "recorded": len(self.recorded),
        }

    # ------------------------------------------------------------------ the dataset
    def finish(self) -> dict:
        """The frames seen → a gaze dataset (``dataset/``), the CSV imported into it."""
        with self.lock:
            self._flush()
        by_ep: dict[int, dict[int, int]] = {}
        with open(self.csv, newline="") as fh:
            for row in csv.DictReader(fh):
                by_ep.setdefault(int(row["episode"]), {})[int(row["frame"])] = int(row["camera"])
        if not by_ep:
            raise ValueError(f"{str(self.csv)!r} holds no rows yet: nothing to build")
        root = self.dir / "dataset"
        if root.exists():
            shutil.rmtree(root)
        pid = participant_number(self.settings.participant)
        s = self.settings
        for ep in sorted(by_ep):
            r = load_replay(self.paths[ep])
            n = r["attention"].shape[0]
            front = 1 if self.cameras == 3 else 0
            cams = np.array([by_ep[ep].get(t, front) for t in range(n)], dtype=np.int64)
            idx = np.arange(n)
            td = TensorDict(
                {
                    "frame": torch.from_numpy(r["attention"][idx, cams].copy()),
                    "policy_frame": torch.from_numpy(r["policy"][idx, cams].copy()),
                    "gaze": torch.full((n, 2), 0.5),
                    "gaze_valid": torch.zeros(n, dtype=torch.bool),
                    "camera": torch.from_numpy(cams),
                    "action": torch.from_numpy(r["action"]),
                    "speed": torch.from_numpy(r["speed"]),
                    "scenario": torch.full((n,), SCENARIO_IDS.index(s.scenario)),
                    "town": torch.full((n,), TOWN_IDS.index(s.town)),
                    "participant": torch.full((n,), pid),
                    "episode": torch.full((n,), ep),
                    "index": torch.arange(n),
                },
                [n],
            )
            write_shard(root, td)
        write_card(
            root,
            synthetic=False,
            command="python -m aegis.attention.collect --finish",
            extra={
                "gaze_kind": "mouse",
                "people": {s.participant: pid},
                "replays": str(self.paths[0].parent.resolve()),
            },
        )
        res = import_gaze_csv(root, self.csv)
        log.info("dataset %s: %d frames, %d rows matched", root, res["frames"], res["matched"])
        return {**res, "dataset": str(root)}


def participant_number(participant: str) -> int:
    """The int id a participant's rows carry in a dataset (>= 1000: apart from the synthetic
    observers' 0-19), stable across sessions."""
    return 1000 + zlib.crc32(participant.encode()) % 1_000_000


class _Handler(BaseHTTPRequestHandler):
    session: Session

    def log_message(self, fmt: str, *args) -> None:  # the request log goes to logging
        log.debug("%s " + fmt, self.address_string(), *args)

    def _send(self, body: bytes, ctype: str, status: HTTPStatus = HTTPStatus.OK) -> None:
        self.send_response(status)
        self.send_header("Content-Type", ctype)
        self.send_header("Content-Length", str(len(body)))
        self.send_header("Cache-Control", "no-store")
        self.end_headers()
        self.wfile.write(body)

    def _json(self, obj, status: HTTPStatus = HTTPStatus.OK) -> None:
        self._send(json.dumps(obj).encode(), "application/json", status)

    def do_GET(self) -> None:
        if self.path in ("/", "/index.html"):
            self._send(PAGE.read_bytes(), "text/html; charset=utf-8")
        elif self.path == "/api/state":
            self._json(self.session.state())
        elif m := re.fullmatch(r"/frame/(\d+)/(\d+)\.png", self.path):
            ep, t = int(m[1]), int(m[2])
            if ep >= len(self.session.lengths) or t >= self.session.lengths[ep]:
                self._json({"error": f"no frame {t} in episode {ep}"}, HTTPStatus.NOT_FOUND)
            else:
                self._send(self.session.frame_png(ep, t), "image/png")
        else:
            self._json({"error": f"no page {self.path!r}"}, HTTPStatus.NOT_FOUND)

    def do_POST(self) -> None:
        try:
            body = json.loads(self.rfile.read(int(self.headers.get("Content-Length", 0))) or b"{}")
            if self.path == "/api/samples":
                self._json(self.session.add(body["rows"]))
            elif self.path == "/api/finish":
                self._json(self.session.finish())
            else:
                self._json({"error": f"no endpoint {self.path!r}"}, HTTPStatus.NOT_FOUND)
        except (ValueError, KeyError, TypeError) as err:
            self._json({"error": str(err)}, HTTPStatus.BAD_REQUEST)


def serve(session: Session, *, host: str = "127.0.0.1", port: int = 8765) -> ThreadingHTTPServer:
    """The session's HTTP server (not started: call ``serve_forever``)."""
    handler = type("Handler", (_Handler,), {"session": session})
    return ThreadingHTTPServer((host, port), handler)


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--scenario", required=True, help=f"one of {list(SCENARIO_IDS)}")
    p.add_argument("--town", default="train", help=f"one of {list(TOWN_IDS)}")
    p.add_argument("--participant", required=True, help="e.g. P01 (letters, digits, - and _)")
    p.add_argument("--out", type=Path, default=Path("data/people"))
    d = Settings("", "", "")
    p.add_argument("--seed", type=int, default=d.seed, help="replay seeds")
    p.add_argument("--episodes", type=int, default=d.episodes)
    p.add_argument("--max-steps", type=int, default=d.max_steps, help="frames per episode, at most")
    p.add_argument("--fps", type=float, default=d.fps)
    p.add_argument("--window", type=float, default=d.window, help="sharp radius / camera width")
    p.add_argument("--blur", type=float, default=d.blur, help="blur σ [frame pixels]")
    p.add_argument("--scale", type=int, default=d.scale, help="screen pixels per frame pixel")
    p.add_argument(
        "--replay",
        default=None,
        help="a policy's evaluation JSON (python -m aegis.eval RUN --town train): its episodes",
    )
    p.add_argument("--host", default="127.0.0.1")
    p.add_argument("--port", type=int, default=8765, help="0: any free port")
    p.add_argument("--finish", action="store_true", help="build the dataset from the CSV, exit")
    args = p.parse_args(argv)
    logging.basicConfig(level=logging.INFO, format="%(message)s")
    settings = Settings(
        args.scenario,
        args.town,
        args.participant,
        seed=args.seed,
        episodes=args.episodes,
        max_steps=args.max_steps,
        fps=args.fps,
        window=args.window,
        blur=args.blur,
        scale=args.scale,
        replay=args.replay,
    )
    try:
        session = Session(args.out, settings)
    except ValueError as err:
        p.error(str(err))
    if args.finish:
        res = session.finish()
        log.info("%s", json.dumps(res))
        session.close()
        return 0
    server = serve(session, host=args.host, port=args.port)
    host, port = server.server_address[:2]
    log.info("serving http://%s:%d/ (participant %s; Ctrl-C ends)", host, port, args.participant)
    try:
        server.serve_forever()
    except KeyboardInterrupt:
        pass
    finally:
        server.server_close()
        session.close()
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
