"""``python -m aegis.eval RUN_DIR [--town test|train|unseen] [--fixed-action 0.6] [--episodes N]
[--sampled]``: the run's kept actor evaluated; ``RUN_DIR/eval/<town>[-fixed0p6][-sampled]``
``.json`` and ``.md``."""

from __future__ import annotations

import argparse
import logging
from pathlib import Path

from aegis.eval.run import evaluate_run, output_tag, to_markdown, write


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m aegis.eval", description=__doc__.splitlines()[0])
    p.add_argument("run_dir", type=Path)
    p.add_argument(
        "--town",
        choices=("train", "test", "unseen"),
        default="test",
        help="unseen: --episodes towns drawn from the held-out seeds, one episode each",
    )
    p.add_argument("--episodes", type=int, default=10, help="ignored in a DOS test town (20 cases)")
    p.add_argument("--fixed-action", type=float, default=None, help="e.g. 0.6 (the paper's)")
    p.add_argument(
        "--corruption", type=float, default=0.0, help="noisier masks at this level in [0, 1]"
    )
    p.add_argument("--no-attention", action="store_true", help="driving metrics only")
    p.add_argument(
        "--sampled",
        action="store_true",
        help="drive the policy's samples (PPO's stochastic policy) instead of its mean",
    )
    p.add_argument("--out", type=Path, default=None, help="output path without suffix")
    args = p.parse_args(argv)
    logging.basicConfig(level=logging.INFO, format="%(message)s")
    if args.episodes < 1:
        p.error(f"--episodes must be >= 1, got {args.episodes!r}")
    if not 0.0 <= args.corruption <= 1.0:
        p.error(f"--corruption must lie in [0, 1], got {args.corruption!r}")
    if args.fixed_action is not None and not -1.0 <= args.fixed_action <= 1.0:
        p.error(f"--fixed-action must lie in [-1, 1], got {args.fixed_action!r}")
    try:
        res = evaluate_run(
            args.run_dir,
            town=args.town,
            episodes=args.episodes,
            fixed_action=args.fixed_action,
            attention=not args.no_attention,
            corruption=args.corruption,
            sampled=args.sampled,
        )
    except (FileNotFoundError, ValueError, RuntimeError) as err:
        p.exit(2, f"python -m aegis.eval: error: {err}\n")
    tag = output_tag(args.town, args.fixed_action, args.corruption, args.sampled)
    js, md = write(res, args.out or args.run_dir / "eval" / tag)
    logging.info("%s\nwrote %s and %s", to_markdown(res), js, md)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
