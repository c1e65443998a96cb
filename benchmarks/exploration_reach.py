"""How often does each exploration process reach the goal from a standing start? No learning.

    python benchmarks/exploration_reach.py [--episodes 48] [--towns 0..15]

Drives the left turn (the generalisation target's env: drawn towns, the −100 time-out) with
an actor that always outputs the same mean action, through the exploration modules the
trainer builds (``aegis.build.make_exploration_noise``) — TorchRL's uniform random warm-up,
i.i.d. Gaussian noise on the action or on the commanded acceleration, Ornstein–Uhlenbeck
noise on the commanded acceleration — and prints, side by side in one run, the share of
episodes that reach the goal, collide or time out, and the mean distance travelled and
return. A replay buffer that holds no goal teaches the critic that waiting is the best the
world offers; this measures which exploration puts goals into it, around a neutral actor
(mean action 0) and around one that has learned to hold the brake (mean −0.3).
"""

from __future__ import annotations

import argparse
import copy
import logging

import torch
from tensordict.nn import TensorDictModule, TensorDictSequential
from torchrl.envs.utils import ExplorationType, set_exploration_type

from aegis.build import make_env, make_exploration_noise
from aegis.config import load_config
from aegis.eval.rollouts import episode_metrics, episode_steps

log = logging.getLogger("exploration_reach")


class MeanAction(torch.nn.Module):
    """An actor that outputs ``value`` whatever it sees."""

    def __init__(self, value: float) -> None:
        super().__init__()
        self.value = value

    def forward(self, pixels: torch.Tensor) -> torch.Tensor:
        return torch.full((*pixels.shape[:-3], 1), self.value)


def rows() -> list[tuple[str, float, dict[str, object] | None]]:
    """(label, actor mean, exploration overrides; None = TorchRL's uniform random actions)."""
    g = {"process": "gaussian"}
    ou = {"process": "ou", "space": "acceleration", "theta": 0.15}
    return [
        ("uniform random (the warm-up)", 0.0, None),
        ("gaussian on the action, σ 0.5", 0.0, {**g, "space": "action"}),
        ("gaussian on the acceleration, σ 0.5", 0.0, {**g, "space": "acceleration"}),
        ("OU on the acceleration, σ 0.5, θ 0.15", 0.0, ou),
        ("OU on the acceleration, σ 0.5, θ 0.05", 0.0, {**ou, "theta": 0.05}),
        ("gaussian on the acceleration, σ 0.5, mean −0.3", -0.3, {**g, "space": "acceleration"}),
        ("OU on the acceleration, σ 0.5, θ 0.15, mean −0.3", -0.3, ou),
    ]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--episodes", type=int, default=48, help="episodes per row")
    ap.add_argument("--towns", default="0..15", help="env.towns of the runs")
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args()
    logging.basicConfig(level=logging.INFO, format="%(message)s")
    cfg = load_config(
        "td3",
        scenario="left_turn",
        overrides=[
            ("method", "vanilla"),
            ("env.towns", args.towns),
            ("env.scenario_config", "{reward: {timeout: -100.0}}"),
        ],
    )
    env = make_env(cfg)
    log.info(
        "%-50s %8s %9s %8s %10s %8s",
        "exploration",
        "success",
        "collision",
        "timeout",
        "travelled",
        "return",
    )
    for label, mean, over in rows():
        actor = TensorDictModule(MeanAction(mean), in_keys=["pixels"], out_keys=["action"])
        if over is None:
            policy = None
        else:
            c = copy.deepcopy(cfg)
            c["exploration"].update(over)
            policy = TensorDictSequential(actor, make_exploration_noise(c, env.action_spec))
        env.set_seed(args.seed)
        torch.manual_seed(args.seed)
        episodes = []
        with set_exploration_type(ExplorationType.RANDOM):
            for _ in range(args.episodes):
                td = env.rollout(episode_steps(env), policy=policy, break_when_any_done=True)
                episodes.append(episode_metrics(td))
        keys = ("success", "collision", "timeout", "travelled", "return")
        out = {k: sum(e[k] for e in episodes) for k in keys}
        n = args.episodes
        log.info(
            "%-50s %8.2f %9.2f %8.2f %9.1f m %8.1f",
            label,
            out["success"] / n,
            out["collision"] / n,
            out["timeout"] / n,
            out["travelled"] / n,
            out["return"] / n,
        )


if __name__ == "__main__":
    main()
