"""Where does PPO's starting policy drive a DOS scenario? No learning.

    python benchmarks/ppo_start_reach.py [--scenario dos1] [--episodes 40] [--offsets 0 0.3]

Builds the PPO policy exactly as the trainer does (``aegis.build.make_ppo_modules``, the
scenario's shipped PPO YAML, torch seeded with ``--seed``) once per ``network.loc_offset``, and
drives its samples (``ExplorationType.RANDOM``: what PPO's first batch collects) in the
scenario's train cases; prints, side by side in one run, the share of episodes that reach
the goal, collide or time out, the distance travelled, the mean action and the return. PPO
learns only from what its batches hold: a start that never reaches the goal gives it nothing
to move towards, and one whose failures score higher than its attempts teaches it to fail.
"""

from __future__ import annotations

import argparse
import logging

import torch
from torchrl.envs.utils import ExplorationType, set_exploration_type

from aegis.build import make_env, make_ppo_modules
from aegis.config import load_config
from aegis.eval.rollouts import episode_metrics, episode_steps

log = logging.getLogger("ppo_start_reach")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--scenario", default="dos1")
    ap.add_argument("--episodes", type=int, default=40, help="episodes per row")
    ap.add_argument("--offsets", type=float, nargs="+", default=[0.0, 0.3])
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args()
    logging.basicConfig(level=logging.INFO, format="%(message)s")
    torch.set_num_threads(1)
    keys = ("success", "collision", "timeout", "travelled", "return")
    log.info("%-22s %8s %9s %8s %10s %12s %8s", "loc_offset", *keys[:4], "mean action", "return")
    for offset in args.offsets:
        cfg = load_config(
            "ppo",
            scenario=args.scenario,
            overrides=[("method", "vanilla"), ("network.loc_offset", str(offset))],
        )
        env = make_env(cfg, attention=False)
        torch.manual_seed(args.seed)
        actor, _ = make_ppo_modules(cfg, env.action_spec)
        env.set_seed(args.seed)
        rows, actions = [], []
        with set_exploration_type(ExplorationType.RANDOM), torch.no_grad():
            for _ in range(args.episodes):
                td = env.rollout(episode_steps(env), actor, break_when_any_done=True)
                rows.append(episode_metrics(td))
                actions.append(td["action"].flatten())
        env.close()
        out = {k: sum(r[k] for r in rows) / len(rows) for k in keys}
        log.info(
            "%-22s %8.2f %9.2f %8.2f %8.1f m %12.2f %8.1f",
            f"{offset:g}",
            *(out[k] for k in keys[:3]),
            out["travelled"],
            torch.cat(actions).mean().item(),
            out["return"],
        )


if __name__ == "__main__":
    main()
