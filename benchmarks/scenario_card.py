"""The difficulty card: how each scenario × town treats simple drivers.

    python benchmarks/scenario_card.py [--scenarios dos1 left_turn] [--episodes 10] [--jobs 2]
        [--towns train test | none] [--drawn 20 [--drawn-from 0]] [--json card.json]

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

``--drawn N`` adds a row group of N towns drawn from seeds (one episode each; DOS: one
evaluation case each). Every row is checked against the honesty properties
(:func:`aegis.envs.card.honesty_failures`); the exit status is 1 if one fails.

libsumo is one simulation per process: every scenario × town runs in a worker process.
"""

from __future__ import annotations

import argparse
import json
import multiprocessing as mp
import sys

from aegis.envs.card import POLICIES

SCENARIO_ORDER = ("car_following", "left_turn", "dos1", "dos2", "dos3", "dos4")


def _run(job: tuple[str, str, tuple, int, tuple[str, ...]]) -> dict:
    """One scenario × town group in this (worker) process: every policy, every episode."""
    from aegis.envs.card import drive, honesty_failures
    from aegis.envs.scenarios import scenario_class

    name, label, towns, episodes, policies = job
    rows = drive(name, towns, policies=policies, episodes=episodes)
    bad = honesty_failures(rows, dos=scenario_class(name).n_cases > 0)
    return {"scenario": name, "town": label, "rows": rows, "honesty": bad}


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
    p.add_argument(
        "--drawn",
        type=int,
        default=0,
        help="also N towns drawn from seeds --drawn-from.. (one episode each), as one row group",
    )
    p.add_argument("--drawn-from", type=int, default=0)
    p.add_argument("--policies", nargs="+", default=list(POLICIES))
    p.add_argument("--episodes", type=int, default=10, help="seeds per non-DOS scenario")
    p.add_argument("--jobs", type=int, default=2)
    p.add_argument("--json", default=None)
    args = p.parse_args(argv)
    groups = [(t, (t,)) for t in args.towns if t != "none"]
    if args.drawn:
        seeds = tuple(range(args.drawn_from, args.drawn_from + args.drawn))
        groups.append((f"drawn {seeds[0]}..{seeds[-1]}", seeds))
    pols = tuple(args.policies)
    jobs = [(s, lb, towns, args.episodes, pols) for s in args.scenarios for lb, towns in groups]
    with mp.get_context("spawn").Pool(args.jobs, maxtasksperchild=1) as pool:
        results = pool.map(_run, jobs, chunksize=1)
    print(format_card(results))
    bad = [(r["scenario"], r["town"], b) for r in results for b in r["honesty"]]
    for scenario, town, line in bad:
        print(f"NOT HONEST: {scenario} / {town}: {line}")
    if not bad:
        print("every row is honest (aegis.envs.card.honesty_failures)")
    if args.json:
        with open(args.json, "w") as fh:
            json.dump(results, fh, indent=1)
    return 1 if bad else 0


if __name__ == "__main__":
    sys.exit(main())
