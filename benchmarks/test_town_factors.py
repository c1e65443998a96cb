"""What makes the paper's left-turn test town hard? One factor at a time. No learning.

    python benchmarks/test_town_factors.py RUN [RUN ...] [--episodes 20]

Evaluates each run's kept actor (as ``python -m aegis.eval RUN --town test`` does: the same
episode seeds in every row, so the rows are paired) in the paper's left-turn test town and in
variants of it that each change one factor towards the train town or the middle of the drawn
towns' ranges: orthogonal arms, one lane, narrower lanes and sidewalk, the train town's
roadside rows on plain ground, no bridge. Prints success (collisions, time-outs) per variant
and run, in one table. The variants are built like any town (netconvert, cached by digest);
only the ``test`` town of the left-turn family is replaced, for the duration of the script.
"""

from __future__ import annotations

import argparse
import logging
from pathlib import Path
from unittest import mock

import torch

from aegis.envs import towns
from aegis.eval.run import evaluate_run, load_config

log = logging.getLogger("test_town_factors")

#: variant label → changes to the test town's :data:`~aegis.envs.towns.LEFT_TURN_TOWNS` entry
VARIANTS: dict[str, dict] = {
    "the paper's test town": {},
    "orthogonal arms (N 90°, W 180°, E 0°)": {
        "arms": {"S": (-90.0, 90.0), "N": (90.0, 110.0), "W": (180.0, 120.0), "E": (0.0, 90.0)}
    },
    "one lane per direction": {"lanes": 1},
    "lanes 3.2 m, sidewalk 2 m (the train town's)": {"width": 3.2, "sidewalk": 2.0},
    "the train town's roadside on plain ground": {
        "rows": towns.LEFT_TURN_TOWNS["train"]["rows"],
        "background": "ground",
    },
    "no bridge over water": {"bridge_arm": None},
}


def varied(changes: dict):
    """A left-turn town generator whose ``test`` town carries ``changes``."""

    def generate(variant: str) -> towns.TownSpec:
        return towns.left_turn_town(variant, **(changes if variant == "test" else {}))

    return generate


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("runs", nargs="+", type=Path, help="left-turn run directories")
    ap.add_argument("--episodes", type=int, default=20)
    ap.add_argument("--threads", type=int, default=1)
    args = ap.parse_args()
    logging.basicConfig(level=logging.INFO, format="%(message)s")
    torch.set_num_threads(args.threads)
    for run in args.runs:
        scenario = load_config(run)["env"]["scenario"]
        if scenario != "left_turn":
            raise ValueError(f"{run} is a {scenario!r} run; this compares left-turn towns")
    log.info("| variant | %s |", " | ".join(r.name for r in args.runs))
    log.info("|---|%s", "---|" * len(args.runs))
    for label, changes in VARIANTS.items():
        cells = []
        with mock.patch.dict(towns._GENERATORS, {"left_turn": varied(changes)}):
            for run in args.runs:
                m = evaluate_run(run, town="test", episodes=args.episodes, attention=False)["mean"]
                cells.append(
                    f"{m['success']:.2f} ({m['collision']:.2f} coll., {m['timeout']:.2f} t/o)"
                )
        log.info("| %s | %s |", label, " | ".join(cells))


if __name__ == "__main__":
    main()
