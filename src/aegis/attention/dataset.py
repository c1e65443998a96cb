"""The gaze dataset on disk: TensorDict memmap shards, a dataset card, real-gaze import.

Layout of a dataset folder::

    shard-00000/ …      one TensorDict memmap per recorded episode (renamed into place when
                        complete; ``.shard-*.tmp`` folders are unfinished and never read)
    card.json, card.md  counts, how it was made, and whether the gaze is SYNTHETIC
    real_gaze.pt        optional: gaze imported from an eye tracker (replaces the synthetic)

Per frame: ``frame`` (72×128 class ids of the looked-at camera), ``policy_frame`` (45×80,
same camera), ``gaze`` (x, y in [0, 1]), ``gaze_valid``, ``camera``, ``action`` [-1, 1],
``speed`` [m/s], ``scenario``, ``town``, ``participant``, ``episode``, ``index`` (frame).

Real eye-tracking CSV (``import_gaze_csv``): header ``episode,frame,gaze_x,gaze_y`` with
optional ``timestamp`` [s] and ``valid`` (0/1) columns; ``gaze_x``/``gaze_y`` normalised
to [0, 1] of the recorded frame (x right, y down). Every row must name a recorded
(episode, frame); problems are reported with file and line, never dropped silently.
"""

from __future__ import annotations

import csv
import json
import os
import shutil
from collections import Counter
from pathlib import Path

import torch
from tensordict import TensorDict

SCENARIO_IDS = ("car_following", "left_turn", "dos1", "dos2", "dos3", "dos4")
TOWN_IDS = ("train", "test")


def shard_dirs(root: Path) -> list[Path]:
    return sorted(p for p in Path(root).glob("shard-*") if p.is_dir())


def write_shard(root: Path, td: TensorDict) -> Path:
    """Write one episode atomically: memmap into a hidden folder, then rename."""
    root.mkdir(parents=True, exist_ok=True)
    idx = len(shard_dirs(root))
    while (root / f"shard-{idx:05d}").exists():
        idx += 1
    tmp = root / f".shard-{idx:05d}.tmp"
    shutil.rmtree(tmp, ignore_errors=True)
    td.memmap_(str(tmp))
    final = root / f"shard-{idx:05d}"
    os.replace(tmp, final)
    return final


def load_dataset(root: str | Path) -> TensorDict:
    """All complete shards concatenated (in memory); real gaze replaces synthetic if imported."""
    root = Path(root)
    shards = shard_dirs(root)
    if not shards:
        raise FileNotFoundError(
            f"no dataset shards in {str(root)!r} (record one with python -m aegis.attention.record)"
        )
    parts = []
    for s in shards:
        try:
            parts.append(TensorDict.load_memmap(str(s)).to_tensordict())
        except Exception as err:
            raise RuntimeError(f"dataset shard {str(s)!r} is corrupt: {err}") from err
    td = torch.cat(parts, 0)
    real = root / "real_gaze.pt"
    if real.exists():
        g = torch.load(real, weights_only=True)
        if g["gaze"].shape[0] != td.shape[0]:
            raise RuntimeError(
                f"{str(real)!r} has {g['gaze'].shape[0]} rows, the dataset "
                f"{td.shape[0]}: re-import the CSV"
            )
        td["gaze"] = g["gaze"]
        td["gaze_valid"] = g["valid"]
    return td


#: what a dataset's gaze is, by the card's ``gaze_kind``
GAZE_SOURCES = {
    "synthetic": "SYNTHETIC: simulated observers (aegis.attention.observers), not human "
    "eye-tracking data",
    "eye_tracker": "real eye-tracking import",
    "mouse": "mouse-contingent attention recorded in the browser (blurred-window viewing, "
    "aegis.attention.collect): a proxy for gaze, more dispersed than fixations",
}
#: card keys that describe where the gaze came from; a re-import keeps them
SOURCE_KEYS = ("gaze_kind", "people", "replays")


def write_card(root: Path, *, synthetic: bool, command: str, extra: dict | None = None) -> dict:
    td = load_dataset(root)
    kind = (extra or {}).get("gaze_kind") or ("synthetic" if synthetic else "eye_tracker")
    card = {
        "name": "aegis gaze dataset",
        "synthetic": synthetic,
        "gaze_kind": kind,
        "gaze_source": GAZE_SOURCES[kind],
        "frames": int(td.shape[0]),
        "episodes": int(td["episode"].unique().numel()),
        "participants": sorted(int(x) for x in td["participant"].unique()),
        "frames_per_scenario": {
            SCENARIO_IDS[k]: v for k, v in Counter(td["scenario"].tolist()).items()
        },
        "frames_per_town": {TOWN_IDS[k]: v for k, v in Counter(td["town"].tolist()).items()},
        "valid_gaze_frames": int(td["gaze_valid"].sum()),
        "frame_size": list(td["frame"].shape[1:]),
        "policy_frame_size": list(td["policy_frame"].shape[1:]),
        "made_with": command,
        **(extra or {}),
    }
    (root / "card.json").write_text(json.dumps(card, indent=1))
    lines = [f"# {card['name']}", "", f"**Gaze source: {card['gaze_source']}.**", ""]
    lines += [
        f"- {k}: {v}"
        for k, v in card.items()
        if k not in ("name", "gaze_source", "participant_parameters")
    ]
    if "participant_parameters" in card:
        lines += ["", "## Simulated participants (synthetic observers)", ""]
        lines += [f"- {row}" for row in card["participant_parameters"]]
    (root / "card.md").write_text("\n".join(lines) + "\n")
    return card


def import_gaze_csv(root: str | Path, csv_path: str | Path) -> dict:
    """Align a real eye-tracking CSV to the recorded frames and store it as ``real_gaze.pt``.

    Raises:
        ValueError: listing every bad row as ``file:line: reason`` (out-of-range values,
            unknown episodes or frames, duplicates, malformed numbers, missing columns).
    """
    root, csv_path = Path(root), Path(csv_path)
    td = load_dataset(root)
    key_to_row = {
        (int(e), int(f)): i
        for i, (e, f) in enumerate(zip(td["episode"].tolist(), td["index"].tolist(), strict=True))
    }
    gaze = torch.full((td.shape[0], 2), float("nan"))
    valid = torch.zeros(td.shape[0], dtype=torch.bool)
    errors, seen = [], {}
    with csv_path.open(newline="") as fh:
        reader = csv.DictReader(fh)
        need = {"episode", "frame", "gaze_x", "gaze_y"}
        if reader.fieldnames is None or not need <= set(reader.fieldnames):
            raise ValueError(
                f"{csv_path}:1: header must contain {sorted(need)}, got {reader.fieldnames!r}"
            )
        for line, row in enumerate(reader, start=2):
            where = f"{csv_path}:{line}"
            try:
                ep, fr = int(row["episode"]), int(row["frame"])
                x, y = float(row["gaze_x"]), float(row["gaze_y"])
                ok = bool(int(row.get("valid") or 1))
            except (TypeError, ValueError) as err:
                errors.append(f"{where}: malformed value ({err})")
                continue
            if (ep, fr) in seen:
                errors.append(
                    f"{where}: duplicate of line {seen[(ep, fr)]} (episode {ep}, frame {fr})"
                )
                continue
            seen[(ep, fr)] = line
            if (ep, fr) not in key_to_row:
                kind = "episode" if not any(k[0] == ep for k in key_to_row) else "frame"
                errors.append(f"{where}: unknown {kind} (episode {ep}, frame {fr})")
                continue
            if not (0.0 <= x <= 1.0 and 0.0 <= y <= 1.0):
                errors.append(f"{where}: gaze ({x}, {y}) outside [0, 1]")
                continue
            i = key_to_row[(ep, fr)]
            gaze[i] = torch.tensor([x, y])
            valid[i] = ok
    if errors:
        raise ValueError(f"{len(errors)} problem(s) in {csv_path}:\n" + "\n".join(errors[:50]))
    tmp = root / ".real_gaze.pt.tmp"
    torch.save({"gaze": torch.nan_to_num(gaze, nan=0.5), "valid": valid}, tmp)
    os.replace(tmp, root / "real_gaze.pt")
    old = json.loads((root / "card.json").read_text()) if (root / "card.json").exists() else {}
    write_card(
        root,
        synthetic=False,
        command=f"import_gaze_csv({str(csv_path)!r})",
        extra={
            **{k: old[k] for k in SOURCE_KEYS if k in old and old[k] != "synthetic"},
            "real_gaze_rows": len(seen),
            "real_gaze_matched": int(valid.sum()),
        },
    )
    return {"rows": len(seen), "matched": int(valid.sum()), "frames": td.shape[0]}
