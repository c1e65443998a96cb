"""The difficulty card: how each scenario × town treats simple drivers.

    python benchmarks/scenario_card.py [--scenarios dos1 left_turn] [--episodes 10] [--jobs 2]
        [--json card.json]

For every scenario × town it drives: constant actions 1.0 / 0.6 / 0.3 / 0.0 (0 holds the
speed), full brake (−1), the scripted driver with privileged state (``expert``), the same
driver counting only the actors the cameras showed (``seen``, DOS only) and the
pixel-only reference driver (``pixels``, :mod:`aegis.envs.pixel_driver`: it reads nothing
but the policy's semantic camera frames and its own past commands). DOS rows run the 20
evaluation cases (cases 5–24), the other scenarios ``--episodes`` seeds. Each row prints
success / collision rates and the mean return; DOS rows also print how long before the hidden
actor reaches the conflict point it first becomes visible (time from its first visible pixel
in any camera to its arrival at the conflict point [s], median over the cases where both
happen, and in how many cases they did).

libsumo is one simulation per process: every scenario × town runs in a worker process.
"""

from __future__ import annotations

import argparse
import json
import multiprocessing as mp
import statistics
import sys

POLICIES = ("1.0", "0.6", "0.3", "0.0", "-1", "expert", "seen", "pixels")
SCENARIO_ORDER = ("car_following", "left_turn", "dos1", "dos2", "dos3", "dos4")


def _run(job: tuple[str, str, int, tuple[str, ...]]) -> dict:
    """One scenario × town in this (worker) process: every policy, every episode."""
    import numpy as np

    from aegis.envs.core import DrivingCore
    from aegis.envs.pixel_driver import PixelDriver
    from aegis.envs.scenarios import make_scenario
    from aegis.envs.scenarios.dos_common import EVAL_CASES

    name, town, episodes, policies = job
    scenario = make_scenario(name, town=town)
    dos = scenario.n_cases > 0
    runs = [(c, 0) for c in EVAL_CASES] if dos else [(None, s) for s in range(episodes)]
    core = DrivingCore(scenario, instance=True)
    rows = {}
    try:
        for pol in policies:
            if pol == "seen" and not dos:
                continue  # the camera-only scripted driver is DOS's
            out = {"goal": [], "collision": [], "return": [], "warning": []}
            driver = PixelDriver(name, core.cameras) if pol == "pixels" else None
            for case, seed in runs:
                if dos:
                    scenario.case = case
                obs, _ = core.reset(seed)
                if driver is not None:
                    driver.reset()
                total, seen_at = 0.0, None
                while True:
                    if pol == "expert":
                        a = core.expert_action()
                    elif pol == "seen":
                        a = core.expert_action(seen_only=True)
                    elif driver is not None:
                        a = driver.act(obs["pixels"])
                    else:
                        a = float(pol)
                    obs, r, term, trunc, info = core.step(a)
                    total += r
                    actors = core.world.actors
                    if dos and seen_at is None and scenario.hidden_id in actors.ids:
                        inst = actors.inst[actors.index(scenario.hidden_id)]
                        if np.any(obs["instance"] == inst):
                            seen_at = core.sim.time
                    if term or trunc:
                        break
                out["goal"].append(bool(info["goal"]))
                out["collision"].append(bool(info["collision"]))
                out["return"].append(total)
                reached = scenario.hidden.reached_at if dos else None
                if seen_at is not None and reached is not None:
                    out["warning"].append(reached - seen_at)
            rows[pol] = {
                "success": float(np.mean(out["goal"])),
                "collision": float(np.mean(out["collision"])),
                "return": float(np.mean(out["return"])),
                "n": len(runs),
                "warning": statistics.median(out["warning"]) if out["warning"] else None,
                "seen": len(out["warning"]),
            }
    finally:
        core.close()
        if dos:
            scenario.case = None
    return {"scenario": name, "town": town, "rows": rows}


def format_card(results: list[dict]) -> str:
    """Markdown table of the card."""
    lines = [
        "| scenario | town | driver | success | collision | mean return | hidden actor seen [s] |",
        "|---|---|---|---|---|---|---|",
    ]
    for res in results:
        for pol, row in res["rows"].items():
            label = {
                "expert": "scripted",
                "seen": "scripted, cameras only",
                "pixels": "pixel-only",
                "-1": "full brake",
            }.get(pol, f"constant {pol}")
            warn = ""
            if row["warning"] is not None:
                warn = f"{row['warning']:.1f} ({row['seen']}/{row['n']} cases)"
            lines.append(
                f"| {res['scenario']} | {res['town']} | {label} | {row['success']:.2f} | "
                f"{row['collision']:.2f} | {row['return']:.1f} | {warn} |"
            )
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    p.add_argument("--scenarios", nargs="+", default=list(SCENARIO_ORDER))
    p.add_argument("--towns", nargs="+", default=["train", "test"])
    p.add_argument("--policies", nargs="+", default=list(POLICIES))
    p.add_argument("--episodes", type=int, default=10, help="seeds per non-DOS scenario")
    p.add_argument("--jobs", type=int, default=2)
    p.add_argument("--json", default=None)
    args = p.parse_args(argv)
    jobs = [(s, t, args.episodes, tuple(args.policies)) for s in args.scenarios for t in args.towns]
    with mp.get_context("spawn").Pool(args.jobs, maxtasksperchild=1) as pool:
        results = pool.map(_run, jobs, chunksize=1)
    print(format_card(results))
    if args.json:
        with open(args.json, "w") as fh:
            json.dump(results, fh, indent=1)
    return 0


if __name__ == "__main__":
    sys.exit(main())
