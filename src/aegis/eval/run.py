"""A run directory's kept policy, evaluated: config and weights in, JSON and markdown out."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import torch
import yaml

from aegis import config
from aegis.build import make_ppo_modules, make_td3_actor
from aegis.config import DEFAULTS
from aegis.eval.rollouts import DRIVING, SIMILARITY, evaluate_policy

WEIGHTS = "best_actor.pt"


def load_config(run: Path) -> dict[str, Any]:
    """The run's resolved ``config.yaml``; says which file and why when it cannot."""
    path = Path(run) / "config.yaml"
    if not path.exists():
        raise FileNotFoundError(f"{str(path)!r} does not exist: is {str(run)!r} a run directory?")
    try:
        cfg = yaml.safe_load(path.read_text())
    except yaml.YAMLError as err:
        raise ValueError(f"{str(path)!r} is not valid YAML: {err}") from err
    if not isinstance(cfg, dict) or "algo" not in cfg or cfg["algo"] not in DEFAULTS:
        raise ValueError(f"{str(path)!r} is not a trainer's config (no algo td3/ppo)")
    # onto the defaults: a run from before a key was added loads as it ran (PRE_KEY_VALUES)
    return config.load_config(cfg["algo"], path=path, stored=True)


def load_actor(run: Path) -> tuple[dict[str, Any], torch.nn.Module, dict[str, Any]]:
    """``(cfg, actor, meta)``: the run's config, its kept actor (``best_actor.pt``, the best
    periodic train-town evaluation) and what it was kept at."""
    run = Path(run)
    cfg = load_config(run)
    path = run / WEIGHTS
    if not path.exists():
        raise FileNotFoundError(
            f"{str(path)!r} does not exist: the run has not reached its first evaluation"
        )
    try:
        state = torch.load(path, weights_only=True, map_location="cpu")
        if cfg["algo"] == "td3":
            actor = make_td3_actor(cfg)
        else:
            actor = make_ppo_modules(cfg, _action_spec())[0]
        actor.load_state_dict(state["actor"])
    except Exception as err:
        raise RuntimeError(f"{str(path)!r} is corrupt or does not fit {run}: {err}") from err
    meta = {"kept_at_frames": state.get("frames"), "kept_train_success": state.get("success")}
    return cfg, actor.eval(), meta


def _action_spec():
    from torchrl.data import Bounded

    return Bounded(-1.0, 1.0, (1,), dtype=torch.float32)


def evaluate_run(run: Path, *, town: str = "test", **setting) -> dict[str, Any]:
    """:func:`~aegis.eval.evaluate_policy` of the run's kept actor (``setting``: episodes,
    fixed action, attention, corruption), with the run's identity."""
    cfg, actor, meta = load_actor(run)
    res = evaluate_policy(cfg, actor, town=town, **setting)
    res["corruption"] = setting.get("corruption", 0.0)
    return report(cfg, res, run=run, town=town, fixed_action=setting.get("fixed_action"), kept=meta)


def report(
    cfg: dict[str, Any],
    res: dict[str, Any],
    *,
    run: Path,
    town: str,
    fixed_action: float | None,
    kept: dict[str, Any],
) -> dict[str, Any]:
    """:func:`~aegis.eval.evaluate_policy`'s result with what was evaluated, where."""
    return {
        "run_dir": str(run),
        "scenario": cfg["env"]["scenario"],
        "algo": cfg["algo"],
        "method": cfg["method"],
        "seed": cfg["seed"],
        "town": town,
        "fixed_action": fixed_action,
        **kept,
        **res,
    }


def output_tag(
    town: str, fixed_action: float | None = None, corruption: float = 0.0, sampled: bool = False
) -> str:
    """File stem of an evaluation: ``test``, ``test-fixed0p6``, ``train-corrupt0p2``,
    ``train-sampled`` …"""
    tag = town
    if fixed_action is not None:
        tag += "-fixed" + f"{fixed_action:g}".replace(".", "p")
    if corruption:
        tag += "-corrupt" + f"{corruption:g}".replace(".", "p")
    if sampled:
        tag += "-sampled"
    return tag


def to_markdown(res: dict[str, Any]) -> str:
    """A short human-readable report of :func:`evaluate_run`'s result."""
    m = res["mean"]
    setting = (
        "free action" if res["fixed_action"] is None else f"fixed action {res['fixed_action']}"
    )
    lines = [
        f"# {res['scenario']} · {res['algo']} · {res['method']} · seed {res['seed']}",
        "",
        f"{res['town']} town, {setting}, {res.get('policy', 'deterministic')} policy, "
        f"{len(res['episodes'])} episodes "
        f"({res['seconds']:.1f} s); actor kept at {res['kept_at_frames']} decisions "
        f"(train-town success {res['kept_train_success']}).",
        "",
        "| " + " | ".join(DRIVING) + " |",
        "|" + "---|" * len(DRIVING),
        "| " + " | ".join(f"{m[k]:.3f}" for k in DRIVING) + " |",
    ]
    if "cc" in m:
        keys = [*SIMILARITY, "entropy", "human_entropy"]
        lines += [
            "",
            "Machine attention vs the learned human attention:",
            "",
            "| " + " | ".join(keys) + " |",
            "|" + "---|" * len(keys),
            "| " + " | ".join(f"{m[k]:.3f}" for k in keys) + " |",
            "",
            "Focus categories (share of the attention ≥ 0.1 of its range): machine "
            + ", ".join(f"{k} {v:.1%}" for k, v in res["focus"].items())
            + "; learned human "
            + ", ".join(f"{k} {v:.1%}" for k, v in res["human_focus"].items())
            + ".",
        ]
    return "\n".join(lines) + "\n"


def write(res: dict[str, Any], out: Path) -> tuple[Path, Path]:
    """``out.json`` and ``out.md``."""
    out = Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    js, md = out.with_name(out.name + ".json"), out.with_name(out.name + ".md")
    js.write_text(json.dumps(res, indent=1))
    md.write_text(to_markdown(res))
    return js, md
