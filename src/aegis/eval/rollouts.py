"""Evaluation episodes of a policy in one town, with what it looked at.

:func:`evaluate_policy` opens its own env (libsumo is one simulation per process: close any
other env first), drives deterministic episodes — in a DOS test town the 20 evaluation cases,
one episode each, else ``episodes`` seeded episodes — and returns per-episode driving metrics
(success, collision, timeout, return, survival distance [m], mean TTC [s]) and, with
``attention=True``, per-episode means of the machine attention's similarity to the learned
human attention, its spatial entropy and its focus-category ratios (and the same entropy and
ratios of the learned human attention, the paper's reference row).
"""

from __future__ import annotations

import collections
import logging
import time
from collections.abc import Iterator
from typing import Any

import torch
from tensordict import TensorDictBase
from torchrl.envs.utils import ExplorationType, set_exploration_type

from aegis.attention import HumanAttention
from aegis.build import machine_grid, make_env, n_cameras
from aegis.envs.classes import NUM_CLASSES
from aegis.envs.corruption import MaskCorruption
from aegis.envs.scenarios import scenario_class
from aegis.envs.scenarios.dos_common import EVAL_CASES
from aegis.envs.town_draw import HELD_OUT_FROM
from aegis.eval import attention_stats as A

log = logging.getLogger(__name__)

EVAL_TOWNS = ("train", "test", "unseen")
DRIVING = ("success", "collision", "timeout", "return", "travelled", "ttc", "steps")
SIMILARITY = ("cc", "kl", "sim", "nss")


#: an evaluation env's seed is the run's seed plus this, per town (no evaluation replays a
#: training episode's seed)
EVAL_SEED_OFFSET = {"test": 10_000, "train": 20_000, "unseen": 30_000}


def episode_steps(env) -> int:
    """Decisions an evaluation rollout may take: the scenario's time limit, and a margin."""
    return env.base_env.scenario.config["time_limit"] + 5


def episode_metrics(rollout) -> dict[str, float]:
    """How one rollout ended and went: success / collision / timeout flags, return,
    survival distance ``travelled`` [m] (up to the end or the incident), mean TTC [s]."""
    nxt = rollout["next"]
    goal, hit = bool(nxt["goal"][-1]), bool(nxt["collision"][-1])
    return {
        "success": float(goal),
        "collision": float(hit),
        "timeout": float(not (goal or hit)),
        "return": float(nxt["reward"].sum()),
        "travelled": float(nxt["travelled"][-1]),
        "ttc": float(nxt["ttc"].mean()),
        "steps": float(rollout.numel()),
    }


def attention_metrics(rollout, *, grid: tuple[int, int], cameras: int) -> dict[str, Any]:
    """Per-episode means of the attention statistics (:mod:`aegis.eval.attention_stats`) of
    the machine attention the policy wrote and the learned human attention on its frames."""
    machine = rollout["machine_attention"].double()
    human = rollout["human_attention"].double()
    newest = rollout["pixels"][:, -cameras:]  # frames are stacked oldest → newest
    classes = A.token_classes(newest, grid, n_cameras=cameras)
    out: dict[str, Any] = {k: float(v.mean()) for k, v in A.similarity(machine, human).items()}
    out["entropy"] = float(A.spatial_entropy(machine).mean())
    out["human_entropy"] = float(A.spatial_entropy(human).mean())
    out["focus"] = A.focus_ratios(machine, classes).mean(0)
    out["human_focus"] = A.focus_ratios(human, classes).mean(0)
    return out


def evaluate_policy(cfg: dict[str, Any], actor, *, attention: bool = True, **setting) -> dict:
    """Episodes of ``actor`` (a TensorDictModule writing ``action`` and
    ``machine_attention``; ``setting``: town, episodes, fixed action, corruption, seed,
    sampled — see :func:`rollouts`); returns ``{"episodes": [...], "mean": {...}, "focus": {...},
    "human_focus": {...}, "seconds": s}``. ``attention`` also computes the attention
    statistics (renders the 72×128 frames and runs the human-attention network each step)."""
    t0 = time.perf_counter()
    grid, cameras = machine_grid(cfg), n_cameras(cfg["env"]["scenario"])
    rows: list[dict[str, Any]] = []
    for case, r in rollouts(cfg, actor, attention=attention, **setting):
        row: dict[str, Any] = {
            "case": case,
            # with the actions the episode replays exactly (aegis.attention.collect --replay)
            "episode_seed": r.get_non_tensor("episode_seed"),
            "episode_town": r.get_non_tensor("episode_town"),
            "actions": [float(a) for a in r["action"].reshape(-1)],  # exact: replays need them
            **episode_metrics(r),
        }
        if attention:
            row.update(attention_metrics(r, grid=grid, cameras=cameras))
        rows.append(row)
    out = summarise(rows, seconds=time.perf_counter() - t0)
    out["policy"] = "sampled" if setting.get("sampled") else "deterministic"
    return out


def rollouts(
    cfg: dict[str, Any],
    actor,
    *,
    town: str,
    episodes: int,
    fixed_action: float | None = None,
    attention: bool = True,
    corruption: float = 0.0,
    seed: int | None = None,
    sampled: bool = False,
) -> Iterator[tuple[int | None, TensorDictBase]]:
    """The evaluation episodes as ``(DOS case or None, rollout)`` pairs; the env is opened
    here and closed when the iteration ends.

    Args:
        cfg: the run's resolved config.
        town: ``"train"`` (the run's training towns), ``"test"`` (the paper's unseen town) or
            ``"unseen"``: ``episodes`` towns drawn from the held-out seeds
            (:data:`~aegis.envs.town_draw.HELD_OUT_FROM` on), one episode each (DOS: the k-th
            drives evaluation case ``5 + k mod 20``).
        episodes: episodes to drive (ignored in a DOS test town: its 20 evaluation cases).
        fixed_action: drive with this constant action instead of the policy's (the paper's
            fixed-action setting, throttle 0.6): every method then sees the same frames; the
            policy's own action is still recorded.
        attention: render the 72×128 frames and attach ``human_attention``.
        corruption: degrade the segmentation masks at this level
            (:class:`~aegis.envs.corruption.MaskCorruption`, seeded like the env).
        seed: env seed (default: the run's seed + 10,000 in the test town, + 20,000 in the
            train town, so no evaluation replays a training episode's seed).
        sampled: drive the policy's samples (``ExplorationType.RANDOM``, torch seeded with
            ``seed``) instead of its deterministic action: for PPO the stochastic policy the
            objective trained; a TD3 actor is deterministic either way.
    """
    if town not in EVAL_TOWNS:
        raise ValueError(f"town must be one of {EVAL_TOWNS}, got {town!r}")
    dos = scenario_class(cfg["env"]["scenario"]).n_cases > 0  # DOS: its evaluation cases
    cases = EVAL_CASES if dos and town == "test" else (None,) * int(episodes)
    towns: list[int] = []
    if town == "unseen":
        towns = [HELD_OUT_FROM + k for k in range(int(episodes))]
        if dos:
            cases = tuple(EVAL_CASES[k % len(EVAL_CASES)] for k in range(len(towns)))
    env = make_env(
        cfg,
        town=towns[0] if towns else town,
        case="eval" if dos and town != "train" else None,
        fixed_action=fixed_action,
        attention=attention,
    )
    if seed is None:
        seed = int(cfg["seed"]) + EVAL_SEED_OFFSET[town]
    try:
        if corruption:  # before frame stacking: each new frame is corrupted once
            env.insert_transform(0, MaskCorruption(level=corruption, seed=seed))
        if attention:
            env.append_transform(HumanAttention(grid=machine_grid(cfg)))
        env.set_seed(seed)
        if sampled:
            torch.manual_seed(seed)
        mode = ExplorationType.RANDOM if sampled else ExplorationType.DETERMINISTIC
        max_steps = episode_steps(env)
        for k, case in enumerate(cases):
            if towns:
                env.base_env.set_town(towns[k])
            if case is not None:
                env.base_env.scenario.case = case
            with set_exploration_type(mode), torch.no_grad():
                r = env.rollout(max_steps, actor, break_when_any_done=True)
            r.set_non_tensor("episode_seed", env.base_env.episode_seed)
            r.set_non_tensor("episode_town", env.base_env.town)
            yield case, r
    finally:
        env.close()


def summarise(rows: list[dict[str, Any]], *, seconds: float) -> dict[str, Any]:
    """Means over episodes of every scalar; focus ratios as ``{class: share}``."""
    sums: dict[str, float] = collections.defaultdict(float)
    focus = {"focus": torch.zeros(NUM_CLASSES), "human_focus": torch.zeros(NUM_CLASSES)}
    for row in rows:
        for k, v in row.items():
            if k in focus:
                focus[k] += v / len(rows)
            elif isinstance(v, float):
                sums[k] += v / len(rows)
    episodes = [{k: v for k, v in row.items() if k not in focus} for row in rows]
    out: dict[str, Any] = {"episodes": episodes, "mean": dict(sums), "seconds": seconds}
    if rows and "focus" in rows[0]:
        for k, v in focus.items():
            out[k] = A.named_ratios(v[None], min_share=0.005)
    return out
