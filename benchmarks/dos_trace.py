"""What does a trained DOS policy do, decision by decision? No learning.

    python benchmarks/dos_trace.py RUN_DIR [--timing-scale 0.5] [--every 2]

Loads the run's kept actor (``best_actor.pt``, as ``python -m aegis.eval`` does), drives
its deterministic action in each of the scenario's train cases (train town) and logs per
decision the action, the ego's speed and arc length along its path, and the hidden actor's
state: committed or not, its speed and its distance to the conflict point (negative: it
has crossed). ``--timing-scale`` < 1 makes the hidden actor cross early (the training
timing levers' ``DOSScenario.timing_scale``): a policy that brakes at the same place with
the actor long gone brakes at a place, not for the actor.
"""

from __future__ import annotations

import argparse
import logging
from pathlib import Path

import torch
from torchrl.envs.utils import ExplorationType, set_exploration_type

from aegis.build import make_env
from aegis.envs.scenarios import scenario_class
from aegis.eval.rollouts import EVAL_SEED_OFFSET, episode_metrics, episode_steps
from aegis.eval.run import load_actor

log = logging.getLogger("dos_trace")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("run_dir", type=Path)
    ap.add_argument("--timing-scale", type=float, default=1.0, help="in (0, 1]; 1 = own")
    ap.add_argument("--every", type=int, default=1, help="log every k-th decision")
    args = ap.parse_args()
    logging.basicConfig(level=logging.INFO, format="%(message)s")
    torch.set_num_threads(1)
    cfg, actor, meta = load_actor(args.run_dir)
    if cfg["algo"] != "ppo" or scenario_class(cfg["env"]["scenario"]).n_cases == 0:
        raise ValueError(
            f"needs a PPO run on a DOS scenario, got {cfg['algo']!r} on {cfg['env']['scenario']!r}"
        )
    log.info("kept actor: %s", meta)
    env = make_env(cfg, town="train", attention=False)
    env.set_seed(int(cfg["seed"]) + EVAL_SEED_OFFSET["train"])  # as a train-town evaluation
    base = env.base_env
    scenario = base.scenario
    scenario.timing_scale = args.timing_scale
    try:
        for case in scenario.split_cases():
            scenario.case = case
            rows: list[tuple[float, ...]] = []

            def record(_env, td, rows=rows) -> None:
                ego, hidden = base.core.world.ego, scenario.hidden
                s = float(scenario.path.project(ego.xy[None])[0][0])
                rows.append(
                    (
                        float(td["action"].flatten()[0]),
                        ego.speed,
                        s,
                        float(hidden.committed),
                        hidden.v,
                        hidden.s_conflict - hidden.s,
                    )
                )

            with set_exploration_type(ExplorationType.DETERMINISTIC), torch.no_grad():
                r = env.rollout(
                    episode_steps(env), actor, break_when_any_done=True, callback=record
                )
            m = episode_metrics(r)
            log.info(
                "case %d (timing %.2f): success %d collision %d, %d decisions",
                case,
                scenario.params["timing"],
                m["success"],
                m["collision"],
                len(rows),
            )
            for i, (a, v, s, c, hv, hd) in enumerate(rows):
                if i % args.every == 0 or i == len(rows) - 1:
                    log.info(
                        "  %3d action %+.2f  ego %5.2f m/s at %6.1f m | hidden "
                        "committed %d  %5.2f m/s  %6.1f m to the conflict point",
                        i,
                        a,
                        v,
                        s,
                        c,
                        hv,
                        hd,
                    )
    finally:
        env.close()


if __name__ == "__main__":
    main()
