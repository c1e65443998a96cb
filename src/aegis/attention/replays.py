"""Deterministic replay episodes for recording people's attention.

A replay is one scenario episode — driven by the scripted driver from a seed, or a policy's
evaluation episode (its seed and actions, from ``python -m aegis.eval``'s JSON) — with every
attention camera's 72×128 class-id frames (exactly the frames a training run renders for the
human-attention network), the policy's 45×80 frames, the actions and speeds, and the gaze of
the 20 synthetic observers on the same frames (for the agreement between people and the
simulation, :mod:`aegis.attention.agreement`). Replays are cached as one ``.npz`` per episode
(written atomically), so every participant of a study sees the same frames.
"""

from __future__ import annotations

import json
import os
import zlib
from pathlib import Path

import numpy as np
import yaml

from aegis.attention.observers import GazeObserver, participants, privileged_inputs
from aegis.envs.camera import ATTENTION_SIZE
from aegis.envs.core import DrivingCore
from aegis.envs.scenarios import make_scenario, scenario_class

REPLAY_KEYS = ("attention", "policy", "action", "speed", "obs_camera", "obs_gaze")


def replay_dir(root: Path, scenario: str, town: str, seed: int, max_steps: int) -> Path:
    return Path(root) / "replays" / f"{scenario}-{town}-seed{seed}-steps{max_steps}"


def episode_seed(scenario: str, town: str, seed: int, episode: int) -> int:
    """The env seed of replay ``episode`` (the same in every study with these settings)."""
    return int(zlib.crc32(f"replay/{scenario}/{town}/{seed}/{episode}".encode()))


def _drive(
    core: DrivingCore, s: int, max_steps: int, actions: list[float] | None = None, repeat: int = 1
):
    """One episode from core seed ``s``: the scripted driver's, or ``actions`` each held for
    ``repeat`` SUMO steps (a policy's decisions)."""
    observers = [
        GazeObserver(p, core.att_raster.cameras, seed=s + 7 * i)
        for i, p in enumerate(participants())
    ]
    obs, _ = core.reset(s)
    rows: dict[str, list] = {key: [] for key in REPLAY_KEYS}
    for _ in range(max_steps):
        lead, dist = privileged_inputs(core)
        cams, gaze = [], []
        for o in observers:
            c, g = o.step(
                obs["attention_pixels"], obs["attention_instance"], lead_inst=lead, dist=dist
            )
            cams.append(c)
            gaze.append(g)
        if actions is None:
            action = core.expert_action()
        elif len(rows["action"]) // repeat < len(actions):
            action = float(actions[len(rows["action"]) // repeat])
        else:
            break
        rows["attention"].append(obs["attention_pixels"])
        rows["policy"].append(obs["pixels"])
        rows["action"].append(action)
        rows["speed"].append(core.world.ego.speed)
        rows["obs_camera"].append(cams)
        rows["obs_gaze"].append(gaze)
        obs, _, term, trunc, _ = core.step(action)
        if term or trunc:
            break
    return {
        "attention": np.asarray(rows["attention"], dtype=np.uint8),
        "policy": np.asarray(rows["policy"], dtype=np.uint8),
        "action": np.asarray(rows["action"], dtype=np.float32),
        "speed": np.asarray(rows["speed"], dtype=np.float32),
        "obs_camera": np.asarray(rows["obs_camera"], dtype=np.int8),
        "obs_gaze": np.asarray(rows["obs_gaze"], dtype=np.float32),
    }


def make_replays(
    root: Path, *, scenario: str, town: str, seed: int, episodes: int, max_steps: int
) -> list[Path]:
    """The replay episodes' files, recorded now where missing (each atomically)."""
    folder = replay_dir(root, scenario, town, seed, max_steps)
    paths = [folder / f"episode-{k:04d}.npz" for k in range(episodes)]
    todo = [k for k, p in enumerate(paths) if not p.exists()]
    if not todo:
        return paths
    folder.mkdir(parents=True, exist_ok=True)
    dos = scenario_class(scenario).n_cases > 0
    case = ("train" if town == "train" else "eval") if dos else None
    core = DrivingCore(
        make_scenario(scenario, town=town, case=case), attention_size=ATTENTION_SIZE, instance=True
    )
    try:
        for k in todo:
            _save(paths[k], _drive(core, episode_seed(scenario, town, seed, k), max_steps))
    finally:
        core.close()
    return paths


def policy_replays(root: Path, evaluation: Path, *, max_steps: int) -> tuple[list[Path], dict]:
    """Replays of a policy's evaluation episodes (``python -m aegis.eval``'s JSON: each
    episode's seed, town and actions; the run's config gives the scenario settings and the
    action repeat): each decision held for ``action_repeat`` SUMO steps, so the participant
    sees every 0.1 s frame of the policy's own trajectory. Returns the paths and
    ``{"scenario", "town", "run_dir"}``."""
    try:
        res = json.loads(Path(evaluation).read_text())
        cfg = yaml.safe_load((Path(res["run_dir"]) / "config.yaml").read_text())
        episodes = res["episodes"]
        towns = {e["episode_town"] for e in episodes}
        actions = [e["actions"] for e in episodes]
    except (OSError, ValueError, KeyError, TypeError) as err:
        raise ValueError(
            f"{str(evaluation)!r} is not an evaluation JSON of python -m aegis.eval with "
            f"episode seeds and actions: {err}"
        ) from err
    if len(towns) != 1 or not isinstance(next(iter(towns)), str):
        raise ValueError(f"the episodes must share one named town, got {sorted(map(str, towns))}")
    scenario, town = res["scenario"], towns.pop()
    tag = zlib.crc32(json.dumps([[e["episode_seed"], e["actions"]] for e in episodes]).encode())
    folder = Path(root) / "replays" / f"{scenario}-{town}-policy{tag:08x}-steps{max_steps}"
    paths = [folder / f"episode-{k:04d}.npz" for k in range(len(episodes))]
    todo = [k for k, p in enumerate(paths) if not p.exists()]
    if todo:
        folder.mkdir(parents=True, exist_ok=True)
        e = cfg["env"]
        core = DrivingCore(
            make_scenario(scenario, town=town, case=0 if episodes[0]["case"] is not None else None,
                          config=e["scenario_config"] or None),
            attention_size=ATTENTION_SIZE,
            instance=True,
        )  # fmt: skip
        try:
            for k in todo:
                if episodes[k]["case"] is not None:
                    core.scenario.case = int(episodes[k]["case"])
                ep = _drive(
                    core, int(episodes[k]["episode_seed"]), max_steps, actions[k],
                    int(e["action_repeat"]),
                )  # fmt: skip
                _save(paths[k], ep)
        finally:
            core.close()
    return paths, {"scenario": scenario, "town": town, "run_dir": res["run_dir"]}


def _save(path: Path, ep: dict[str, np.ndarray]) -> None:
    tmp = path.with_name(f".{path.stem}.tmp.npz")
    np.savez_compressed(tmp, **ep)
    os.replace(tmp, path)


def load_replay(path: Path) -> dict[str, np.ndarray]:
    """One replay episode; a damaged file says which and why."""
    try:
        with np.load(path) as z:
            return {k: z[k] for k in REPLAY_KEYS}
    except Exception as err:
        raise RuntimeError(
            f"replay {str(path)!r} is corrupt: {err}; delete it to re-record"
        ) from err
