"""Record a gaze dataset: ``python -m aegis.attention.record --out data/gaze``.

Runs every chosen (scenario, town, participant, episode) with the participant's human-like
driver and gaze observer, and appends one shard per episode (safe to interrupt: a shard
becomes visible only when complete). The gaze is SYNTHETIC; the card says so.
"""

from __future__ import annotations

import argparse
import itertools
import logging
import shlex
import sys
import zlib
from pathlib import Path

import numpy as np
import torch
from tensordict import TensorDict
from tqdm import tqdm

from aegis.attention.dataset import SCENARIO_IDS, TOWN_IDS, shard_dirs, write_card, write_shard
from aegis.attention.drivers import HumanDriver
from aegis.attention.observers import (
    GazeObserver,
    participant_table,
    participants,
    privileged_inputs,
)
from aegis.envs.camera import ATTENTION_SIZE
from aegis.envs.core import DrivingCore
from aegis.envs.scenarios import make_scenario, scenario_class

log = logging.getLogger(__name__)


def record_episode(
    core: DrivingCore, observer: GazeObserver, driver: HumanDriver, *, seed: int, max_steps: int
) -> dict[str, np.ndarray]:
    """One episode's frames, gaze, actions and speeds."""
    obs, _ = core.reset(seed)
    observer.reset()
    driver.reset()
    rows = {k: [] for k in ("frame", "policy_frame", "gaze", "camera", "action", "speed")}
    for _ in range(max_steps):
        lead, dist = privileged_inputs(core)
        k, g = observer.step(
            obs["attention_pixels"], obs["attention_instance"], lead_inst=lead, dist=dist
        )
        action = driver.act(core)
        rows["frame"].append(obs["attention_pixels"][k])
        rows["policy_frame"].append(obs["pixels"][k])
        rows["gaze"].append(g)
        rows["camera"].append(k)
        rows["action"].append(action)
        rows["speed"].append(core.world.ego.speed)
        obs, _, term, trunc, _ = core.step(action)
        if term or trunc:
            break
    return {k: np.asarray(v) for k, v in rows.items()}


def record(
    out: Path,
    *,
    scenarios: list[str],
    towns: list[str],
    participant_ids: list[int],
    episodes: int,
    max_steps: int,
    seed: int = 0,
) -> int:
    """Append shards for every combination; returns the number of frames written."""
    people = participants()
    done = 0
    next_episode = len(shard_dirs(out))
    jobs = list(itertools.product(scenarios, towns))
    bar = tqdm(total=len(jobs) * len(participant_ids) * episodes, unit="episode")
    for scenario, town in jobs:
        tabled = scenario_class(scenario).n_cases > 0  # DOS: a case table, not a seed
        case = ("train" if town == "train" else "eval") if tabled else None
        core = DrivingCore(
            make_scenario(scenario, town=town, case=case),
            attention_size=ATTENTION_SIZE,
            instance=True,
        )
        try:
            for pid, ep in itertools.product(participant_ids, range(episodes)):
                p = people[pid]
                ep_seed = seed * 100_003 + zlib.crc32(f"{scenario}/{town}/{pid}/{ep}".encode())
                s = int(np.random.default_rng(ep_seed).integers(2**31 - 1))
                rows = record_episode(
                    core,
                    GazeObserver(p, core.att_raster.cameras, seed=s),
                    HumanDriver(p, seed=s + 1),
                    seed=s,
                    max_steps=max_steps,
                )
                t = len(rows["action"])
                td = TensorDict(
                    {
                        "frame": torch.from_numpy(rows["frame"]),
                        "policy_frame": torch.from_numpy(rows["policy_frame"]),
                        "gaze": torch.from_numpy(rows["gaze"]).float(),
                        "gaze_valid": torch.ones(t, dtype=torch.bool),
                        "camera": torch.from_numpy(rows["camera"]).long(),
                        "action": torch.from_numpy(rows["action"]).float(),
                        "speed": torch.from_numpy(rows["speed"]).float(),
                        "scenario": torch.full((t,), SCENARIO_IDS.index(scenario)),
                        "town": torch.full((t,), TOWN_IDS.index(town)),
                        "participant": torch.full((t,), pid),
                        "episode": torch.full((t,), next_episode),
                        "index": torch.arange(t),
                    },
                    [t],
                )
                write_shard(out, td)
                next_episode += 1
                done += t
                bar.update(1)
                bar.set_postfix(frames=done)
        finally:
            core.close()
    bar.close()
    return done


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--out", type=Path, required=True)
    p.add_argument("--scenarios", nargs="+", default=list(SCENARIO_IDS))
    p.add_argument("--towns", nargs="+", default=list(TOWN_IDS), choices=list(TOWN_IDS))
    p.add_argument("--participants", nargs="+", type=int, default=list(range(20)))
    p.add_argument("--episodes", type=int, default=1)
    p.add_argument("--max-steps", type=int, default=200)
    p.add_argument("--seed", type=int, default=0)
    args = p.parse_args(argv)
    logging.basicConfig(level=logging.INFO, format="%(message)s")
    bad = [s for s in args.scenarios if s not in SCENARIO_IDS]
    if bad:
        p.error(f"unknown scenario(s) {bad}; valid scenarios: {list(SCENARIO_IDS)}")
    bad = [i for i in args.participants if not 0 <= i < 20]
    if bad:
        p.error(f"participants must be in 0..19, got {bad}")
    n = record(
        args.out,
        scenarios=args.scenarios,
        towns=args.towns,
        participant_ids=args.participants,
        episodes=args.episodes,
        max_steps=args.max_steps,
        seed=args.seed,
    )
    card = write_card(
        args.out,
        synthetic=True,
        command="python -m aegis.attention.record " + shlex.join(sys.argv[1:]),
        extra={"participant_parameters": participant_table()},
    )
    log.info("wrote %d frames; dataset now holds %d frames (SYNTHETIC gaze)", n, card["frames"])
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
