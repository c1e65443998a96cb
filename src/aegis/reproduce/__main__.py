"""``python -m aegis.reproduce --target NAME [--budget smoke|full] [--seeds 0 1 2]``: the runs
and evaluations a result of the paper needs, then its table or figure; ``--list`` names the
targets. Finished jobs are skipped and a killed grid resumes where it stopped.
``--ray-address`` runs the jobs as Ray tasks (``local`` starts a local Ray instance)."""

from __future__ import annotations

import argparse
import json
import logging
import sys
import time
from pathlib import Path

from aegis.config import RECIPES
from aegis.extras import REPRO_MODULES, MissingExtra, missing
from aegis.reproduce.budget import BUDGETS, Context
from aegis.reproduce.grid import execute
from aegis.reproduce.report import write_report
from aegis.reproduce.targets import TARGETS, plan
from aegis.trainers.common import atomic_write_text, git_hash

log = logging.getLogger("aegis.reproduce")


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(
        prog="python -m aegis.reproduce", description=__doc__.splitlines()[0]
    )
    p.add_argument("--list", action="store_true", help="name every target and exit")
    p.add_argument(
        "--target", action="append", default=[], help="a target name, or all (repeatable)"
    )
    p.add_argument("--budget", choices=sorted(BUDGETS), default="smoke")
    p.add_argument(
        "--seeds", type=int, nargs="+", default=None, help="default: 0 … budget's count − 1"
    )
    p.add_argument(
        "--recipe",
        choices=RECIPES,
        default="reward",
        help="reward (from the reward alone) | imitation (a scripted driver's labels beside RL)",
    )
    p.add_argument("--root", type=Path, default=None, help="default: repro/<budget> (+ -imitation)")
    p.add_argument("--workers", type=int, default=2, help="jobs at a time on this machine")
    p.add_argument("--threads", type=int, default=1, help="torch threads (Ray CPUs) per job")
    p.add_argument("--ray-address", default=None, help="Ray cluster address, or local")
    args = p.parse_args(argv)
    logging.basicConfig(level=logging.INFO, format="%(asctime)s %(message)s", datefmt="%H:%M:%S")
    if args.list:
        for t in TARGETS.values():
            sys.stdout.write(f"{t.name:22s} {t.description}\n")
        return 0
    names = list(TARGETS) if "all" in args.target else args.target
    unknown = [n for n in names if n not in TARGETS]
    if not names or unknown:
        p.error(f"unknown target(s) {unknown!r}; valid: {sorted(TARGETS)} or all (see --list)")
    gone = missing(REPRO_MODULES)
    if gone:  # before hours of runs, not at the analysis after them
        log.error("%s", MissingExtra("repro", f"the targets need {', '.join(gone)}"))
        return 2
    budget = BUDGETS[args.budget]
    seeds = args.seeds if args.seeds is not None else list(range(budget.seeds))
    suffix = "" if args.recipe == "reward" else f"-{args.recipe}"
    root = args.root or Path("repro") / f"{budget.name}{suffix}"
    ctx = Context(root=root, budget=budget, seeds=seeds, recipe=args.recipe)
    runs, evals = plan(ctx, names)
    log.info("targets %s: %d runs, %d evaluations under %s", names, len(runs), len(evals), root)
    t0 = time.perf_counter()
    kw = {"workers": args.workers, "threads": args.threads, "ray_address": args.ray_address}
    seconds = execute(runs, root, **kw)
    seconds |= execute(evals, root, **kw)
    written = {n: [str(x) for x in TARGETS[n].analyse(ctx)] for n in names}
    manifest = root / "results" / "manifest.json"
    old = json.loads(manifest.read_text()) if manifest.exists() else {}
    atomic_write_text(
        manifest,
        json.dumps(
            {
                "git": git_hash(),
                "budget": budget.name,
                "recipe": args.recipe,
                "seeds": seeds,
                "targets": {**old.get("targets", {}), **written},
                "job_seconds": {**old.get("job_seconds", {}), **seconds},
                "last_wall_clock_s": time.perf_counter() - t0,
            },
            indent=1,
        ),
    )
    report = write_report(ctx)
    log.info("wrote %s and %s", ", ".join(x for v in written.values() for x in v), report)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
