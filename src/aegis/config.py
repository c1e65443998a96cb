"""Run configuration: defaults in code, a YAML per algorithm × scenario, ``--key=value``.

Every key is overridable on the command line as ``--section.key=value`` (how wandb sweep
agents pass parameters); values are parsed as YAML and must match the default's type.
Unknown keys raise with the list of valid ones.
"""

from __future__ import annotations

import argparse
import copy
import sys
from pathlib import Path
from typing import Any

import yaml

from aegis.config_keys import MEANINGS
from aegis.envs.scenarios import SCENARIOS
from aegis.envs.town_draw import HELD_OUT_FROM, parse_towns

_COMMON: dict[str, Any] = {
    # reward: learns from the reward alone (the paper's method class; nothing reads a
    # scripted driver); imitation: learns from a privileged scripted driver's labels beside
    # the RL objective (configs/imitation/, docs/training.md)
    "recipe": "reward",
    "method": "aegis",  # aegis | vanilla | random | cam | bc
    "seed": 0,
    "total_frames": 100_000,
    "run_dir": None,  # default: runs/{scenario}__{algo}__{method}__{seed}__{time}
    "threads": 2,  # torch intra-op threads
    "env": {
        "scenario": "left_turn",
        "town": "train",
        # train on many towns: a list of towns / int seeds, "0..15" (ends included) or
        # {range: [0, 16]}; every reset draws one (aegis.envs.town_draw). None: env.town.
        # Seeds >= 1,000,000 are the unseen towns and are refused here.
        "towns": None,
        "case": None,
        "frames": 3,
        "action_repeat": 1,  # SUMO steps (0.1 s) per policy decision
        "scenario_config": {},
        # who labels expert_action: scripted (privileged) | seen (DOS: the scripted driver
        # counting only what the cameras showed) | pixels (DOS: the pixel driver)
        "teacher": "scripted",
    },
    # class_encoding: id = each frame one channel, class id / (N - 1) (the original single
    # channel); groups = one 0/1 channel per class group (aegis.envs.classes.CLASS_GROUPS);
    # groups2d = the same groups as points on a circle, two channels per frame
    # critic: pixels = the critic reads the camera frames (the paper's); state = the
    # simulator's low-dimensional state, in training only (asymmetric actor-critic; the
    # policy still drives from pixels; aegis.models.state_critic)
    "network": {
        "channels": [6, 16],
        "d": 12,
        "hidden": 256,
        "class_encoding": "id",
        "critic": "pixels",
    },
    "attention": {"grid": None, "switch_off": True},  # maps on the machine grid; off after window
    # periodic train-town evaluations keep the best actor; at the end it drives the unseen
    # test town (test_episodes seeds; DOS: the 20 evaluation cases)
    "eval": {"every_frames": 10_000, "episodes": 5, "test_town": True, "test_episodes": 10},
    "logger": {"backend": "wandb", "project": "aegis", "mode": "auto", "csv": True},
    # a checkpoint every every_frames frames or every_minutes of wall-clock, whichever comes
    # first (TD3 also after its warm-up and its clone; PPO after every batch)
    "checkpoint": {"every_frames": 5_000, "every_minutes": 10.0, "replay": True},
}

TD3_DEFAULTS: dict[str, Any] = copy.deepcopy(_COMMON) | {
    "algo": "td3",
    # warm-up: the first init_random_frames are uniform random actions ("random", TorchRL's
    # default), a constant action + N(0, warmup_noise²) ("constant"), the exploration noise
    # around a zero action ("noise"), or — imitation recipe and the bc baseline — the
    # scripted driver + N(0, warmup_noise²) ("expert"); see
    # aegis.models.exploration
    "collector": {
        "workers": 1,  # env processes: 1 only (the frame-stack replay stores one stream)
        "frames_per_batch": 50,
        "init_random_frames": 1_500,
        "warmup": "random",
        "warmup_noise": 0.5,
        "warmup_action": 0.5,  # warmup: constant — the action held (+ noise) [−1, 1]
    },
    # shift: random-shift augmentation of each sampled frame stack, ±shift px per axis (DrQ;
    # aegis.models.augment.RandomShift); class_noise: segmentation noise on each sampled frame
    # at this MaskCorruption level (aegis.models.augment.ClassNoise); 0 = off
    "replay_buffer": {"size": 38_400, "batch_size": 16, "shift": 0, "class_noise": 0.0},
    # TD3 critic: one encoder shared by the two Q heads (the authors'), else two critics
    "network": {**_COMMON["network"], "shared_critic_encoder": True},
    "optim": {
        "lr_actor": 5e-4,
        "lr_critic": 2e-4,
        "lr_decay": 0.995,
        "utd_ratio": 1.0,
        # TD3 paper's τ; the authors' code uses 0.001, which needs ~1/τ updates per Bellman
        # backup through the target critic — too slow for ~100-step episodes in 30 minutes
        "tau": 0.005,
    },
    # space: action = N(0, σ²) added to the action (TorchRL's AdditiveGaussianModule);
    # acceleration = added to the acceleration it commands, in throttle units (mean zero in
    # acceleration: aegis.models.exploration.AccelerationGaussianModule). process: gaussian
    # = i.i.d. per decision; ou = Ornstein–Uhlenbeck, mean reversion theta per decision,
    # sigma its stationary std (aegis.models.exploration.OUExploration)
    "exploration": {
        "sigma_init": 0.5,
        "sigma_end": 0.05,
        "annealing_frames": 20_000,
        "space": "action",
        "process": "gaussian",
        "theta": 0.15,
    },
    # behaviour-cloning start: the actor is fitted (MSE) to the scripted driver's actions on
    # the warm-up frames, the critic then fitted to it (critic_updates, counted as updates).
    # --method bc always does it and then runs plain TD3 (the paper's BC baseline, no
    # demonstration term); bc.pretrain gives every other method the same start
    "bc": {
        "pretrain": False,
        "updates": 3_000,
        "lr": 1e-3,
        "batch_size": 64,
        "critic_updates": 2_000,
    },
    "loss": {
        "alpha": 0.05,
        "beta": 0.1,
        "guidance_updates": 500,
        "kl_direction": "human_machine",
        "gamma": 0.95,
        "policy_noise": 0.2,
        "noise_clip": 0.5,
        "policy_delay": 1,
        "n_steps": 3,  # n-step TD targets (TorchRL MultiStep); 1 = the paper's TD(0)
        "preact_l2": 1e-3,  # actor penalty on the pre-tanh action (anti-saturation); 0 = off
        # Q-filtered behaviour cloning on the warm-up demonstrations (GuidedTD3Loss); 0 = off
        "demo_bc": 0.0,
        "demo_q_filter": True,
        # label every transition with the scripted driver's action (DAgger-style), not only
        # the warm-up ones; a different method class (docs/training.md)
        "demo_all": False,
        # potential-based progress shaping of the learning reward [reward / m]; 0 = off
        "progress_shaping": 0.0,
    },
}

# TD3 decides every 4 SUMO steps (0.4 s): one 0.1 s action barely changes the outcome, so
# the critic's ∂Q/∂a is noise and the actor drifts into a saturated full brake
TD3_DEFAULTS["env"] = {**TD3_DEFAULTS["env"], "action_repeat": 4}

PPO_DEFAULTS: dict[str, Any] = copy.deepcopy(_COMMON) | {
    "algo": "ppo",
    # warm-up (warmup: expert, init_random_frames > 0, a multiple of frames_per_batch): the
    # first init_random_frames are driven by the scripted driver + N(0, warmup_noise²); PPO
    # does not learn from them: they go to the aggregated demonstrations (loss.demo_replay)
    # and the policy is cloned on them (bc: updates per warm-up batch, Adam lr, batch size)
    # workers: env processes collecting side by side (TorchRL ParallelEnv; 1 = in-process)
    "collector": {
        "workers": 1,
        "frames_per_batch": 2048,
        "init_random_frames": 0,
        "warmup": "expert",
        "warmup_noise": 0.5,
    },
    "bc": {"updates": 500, "lr": 1e-3, "batch_size": 64},
    # target_kl: stop a batch's updates once a minibatch's approximate KL from the collecting
    # policy exceeds 1.5 × target_kl (Stable-Baselines3); None = every epoch. lr_end: the
    # learning rate at total_frames, linear from lr in the collected frames (CleanRL's
    # anneal_lr with lr_end 0); None = constant
    "optim": {
        "lr": 3e-4,
        "lr_end": None,
        "epochs": 10,
        "minibatch": 64,
        "max_grad_norm": 0.5,
        "target_kl": None,
    },
    "loss": {
        "alpha": 0.05,
        "beta": 0.0,
        "guidance_updates": 500,
        "kl_direction": "human_machine",
        "gamma": 0.99,
        "gae_lambda": 0.95,
        "clip": 0.2,
        "value_coef": 0.5,
        "entropy_coef": 0.0,
        # DAgger-style imitation of the scripted driver on the collected states beside the
        # PPO objective (GuidedPPOLoss.demo_bc); 0 = off (the paper's PPO); demo_form: mean
        # (deterministic action) | sample (a policy sample: shrinks the spread) | nll
        "demo_bc": 0.0,
        "demo_form": "mean",
        # updates over which the demonstration weight falls linearly to 0 (None = constant)
        "demo_updates": None,
        # 0: the demonstration term on each PPO minibatch's own states; N: on states drawn
        # from the last N collected (DAgger's aggregated data set; checkpointed)
        "demo_replay": 0,
        # weight of the states where the scripted driver brakes hard (expert_action < -0.5)
        # in the demonstration term's mean (1 = plain)
        "demo_brake_weight": 1.0,
        # potential-based progress shaping of the reward GAE reads [reward / m]; 0 = off
        "progress_shaping": 0.0,
    },
}
# timing_curriculum [start, frames]: DOS only — the hidden actor's timing (aegis.envs.scenarios.
# dos_common) is scaled by start at frame 0, rising linearly to 1 (the scenario's own) at
# `frames` collected frames; every evaluation drives the scenario's own timing. None = off.
# timing_draw [lo, hi]: DOS only — each training reset draws that scale uniformly from
# [lo, hi] instead (a mix of early and on-time hidden actors in every batch). None = off
PPO_DEFAULTS["env"] = {
    **PPO_DEFAULTS["env"],
    "scenario": "dos1",
    "case": "train",
    "timing_curriculum": None,
    "timing_draw": None,
}
# PPO trunk: trunk_features > 0 = Linear → LayerNorm → tanh after the encoder (0 = the raw
# encoder output); speed_input appends the ego speed to the features (PPOTrunk); max_scale
# bounds the policy's pre-tanh std (None = unbounded; PPOPolicyHead); state_scale: false =
# one learned std for all states (SB3 / TorchRL sota) instead of one per state;
# scale_schedule [start, end] = a std that is not learned, linear in the collected frames from
# start to end [pre-tanh units] (None = learned); loc_offset is added to the policy's pre-tanh
# mean: where the policy starts (0 = action 0; PPOPolicyHead)
PPO_DEFAULTS["network"] = {
    **PPO_DEFAULTS["network"],
    "trunk_features": 0,
    "speed_input": False,
    "max_scale": None,
    "state_scale": True,
    "scale_schedule": None,
    "loc_offset": 0.0,
}

DEFAULTS = {"td3": TD3_DEFAULTS, "ppo": PPO_DEFAULTS}
#: keys added to the resolved config since the two recipes (2026-12-18), per algorithm, with
#: the value that does what a run made before the key did (each was added with the earlier
#: behaviour as its default). A run's stored ``config.yaml`` that lacks one of them loads with
#: this value (``load_config(..., stored=True)``); one that lacks any other key is cut short,
#: or predates the recipes (it has no ``recipe``).
PRE_KEY_VALUES: dict[str, dict[str, Any]] = {
    "td3": {
        "env.towns": None,  # one named town
        "collector.workers": 1,  # one env process
        "replay_buffer.shift": 0,  # no random-shift augmentation
        "replay_buffer.class_noise": 0.0,
        "exploration.space": "action",  # Gaussian noise added to the action
        "exploration.process": "gaussian",  # independent noise every decision
        "exploration.theta": 0.15,  # read by the OU process only
    },
    "ppo": {
        "env.towns": None,
        "env.timing_curriculum": None,  # the scenario's own timing throughout
        "env.timing_draw": None,  # no drawn timing
        "collector.workers": 1,
        "network.loc_offset": 0.0,  # no offset on the policy's mean
        "loss.progress_shaping": 0.0,  # the printed reward
        "optim.lr_end": None,  # a constant learning rate
    },
}
#: the methods (paper Table 1 and baselines)
METHODS = ("aegis", "vanilla", "cam", "random", "bc")
#: network.class_encoding values (aegis.build.class_groups)
CLASS_ENCODINGS = ("id", "groups", "groups2d")
RECIPES = ("reward", "imitation")
#: exploration.space values (TD3's exploration noise)
NOISE_SPACES = ("action", "acceleration")
#: exploration.process values (TD3's exploration noise)
NOISE_PROCESSES = ("gaussian", "ou")
#: network.critic values: what the critic (TD3) or the value head (PPO) reads
CRITIC_INPUTS = ("pixels", "state")
#: the shipped YAMLs (package data: a wheel install has them too)
CONFIG_DIR = Path(__file__).resolve().parent / "configs"


def _pre_key_defaults(algo: str) -> dict[str, Any]:
    """The defaults, with :data:`PRE_KEY_VALUES` in place of today's for the added keys."""
    cfg = copy.deepcopy(DEFAULTS[algo])
    for dotted, value in PRE_KEY_VALUES[algo].items():
        *sections, key = dotted.split(".")
        node = cfg
        for part in sections:
            node = node[part]
        node[key] = copy.deepcopy(value)
    return cfg


def _merge(base: dict, over: dict, path: str = "") -> dict:
    out = copy.deepcopy(base)
    for k, v in over.items():
        if k not in out:
            raise ValueError(f"unknown config key {path + k!r}; valid: {sorted(out)}")
        if isinstance(out[k], dict) and isinstance(v, dict) and k != "scenario_config":
            out[k] = _merge(out[k], v, f"{path}{k}.")
        else:
            out[k] = v
    return out


def _coerce(key: str, default: Any, value: Any) -> Any:
    if default is None or value is None or key.endswith("scenario_config"):
        return value
    if isinstance(default, bool):
        if not isinstance(value, bool):
            raise ValueError(f"config key {key!r} must be a bool, got {value!r}")
        return value
    if isinstance(default, float) and isinstance(value, int | float):
        return float(value)
    if isinstance(default, int) and isinstance(value, int):
        return value
    if isinstance(default, str) and isinstance(value, str):
        return value
    if isinstance(default, list) and isinstance(value, list):
        return value
    raise ValueError(f"config key {key!r} expects {type(default).__name__}, got {value!r}")


def apply_override(cfg: dict, dotted: str, raw: str) -> None:
    """Set ``cfg[a][b] = yaml(raw)`` for ``dotted = "a.b"`` (strictly typed)."""
    parts = dotted.split(".")
    node = cfg
    for i, p in enumerate(parts[:-1]):
        if not isinstance(node.get(p), dict):
            raise ValueError(
                f"unknown config key {'.'.join(parts[: i + 1])!r}; valid: {sorted(node)}"
            )
        node = node[p]
    leaf = parts[-1]
    if leaf not in node:
        raise ValueError(f"unknown config key {dotted!r}; valid: {sorted(node)}")
    node[leaf] = _coerce(dotted, node[leaf], yaml.safe_load(raw))


def _yaml_layers(path: Path, below: tuple[Path, ...] = ()) -> list[dict[str, Any]]:
    """A YAML's mappings in the order they apply: a top-level ``extends: NAME.yaml`` (a file
    in the same folder) puts that file's layers first, so a scenario's YAML holds only what
    differs from its family's. Layers merge section by section, except ``env.scenario_config``,
    which a later layer replaces whole (as an override does)."""
    here = path.resolve()
    if here in below:
        chain = " -> ".join(q.name for q in (*below, here))
        raise ValueError(f"config {str(path)!r} extends itself: {chain}")
    try:
        data = yaml.safe_load(path.read_text()) or {}
    except (OSError, yaml.YAMLError) as err:
        raise ValueError(f"cannot read config {str(path)!r}: {err}") from err
    if not isinstance(data, dict):
        raise ValueError(f"config {str(path)!r} must be a mapping, got {type(data).__name__}")
    parent = data.pop("extends", None)
    if parent is None:
        return [data]
    if not isinstance(parent, str) or Path(parent).name != parent:
        raise ValueError(
            f"config {str(path)!r}: extends must name a YAML beside it, got {parent!r}"
        )
    return [*_yaml_layers(path.parent / parent, (*below, here)), data]


def config_path(algo: str, scenario: str, recipe: str = "reward") -> Path:
    """The shipped YAML of a recipe: ``configs/{algo}_{scenario}.yaml`` (reward) or
    ``configs/{recipe}/{algo}_{scenario}.yaml``; where a scenario has none of its own, its
    family's (``configs/ppo_dos.yaml`` for DOS)."""
    folder = CONFIG_DIR if recipe == "reward" else CONFIG_DIR / recipe
    own = folder / f"{algo}_{scenario}.yaml"
    if own.exists() or scenario not in SCENARIOS:
        return own
    family = folder / f"{algo}_{SCENARIOS[scenario].family}.yaml"
    return family if family.exists() else own


def load_config(
    algo: str,
    *,
    scenario: str | None = None,
    path: str | Path | None = None,
    overrides: list[tuple[str, str]] = (),
    recipe: str | None = None,
    stored: bool = False,
) -> dict[str, Any]:
    """Defaults ← YAML (``path``, or the scenario's YAML of ``recipe`` — default the reward
    recipe — if shipped) ← overrides. ``stored``: ``path`` is a run's resolved config; a key
    it lacks that :data:`PRE_KEY_VALUES` names takes the value that does what the run did,
    not today's default."""
    if algo not in DEFAULTS:
        raise ValueError(f"unknown algorithm {algo!r}; valid: {sorted(DEFAULTS)}")
    if scenario is not None and scenario not in SCENARIOS:
        raise ValueError(f"unknown scenario {scenario!r}; valid scenarios: {sorted(SCENARIOS)}")
    if recipe is not None and recipe not in RECIPES:
        raise ValueError(f"unknown recipe {recipe!r}; valid: {list(RECIPES)}")
    cfg = _pre_key_defaults(algo) if stored else copy.deepcopy(DEFAULTS[algo])
    if path is None and scenario is not None:
        shipped = config_path(algo, scenario, recipe or "reward")
        if shipped.exists():
            path = shipped
        elif recipe not in (None, "reward"):
            have = sorted(q.stem for q in shipped.parent.glob(f"{algo}_*.yaml"))
            raise ValueError(f"no {recipe} recipe for {algo} {scenario!r}; shipped: {have}")
    if path is not None:
        for data in _yaml_layers(Path(path)):
            cfg = _merge(cfg, data)
    if scenario is not None:
        cfg["env"]["scenario"] = scenario
    for k, v in overrides:
        apply_override(cfg, k, v)
    if recipe is not None and cfg["recipe"] != recipe:
        raise ValueError(f"config {str(path)!r} is recipe {cfg['recipe']!r}, not {recipe!r}")
    validate(cfg)
    return cfg


def scripted_reads(cfg: dict[str, Any]) -> list[str]:
    """The config's settings that make training read the scenario's scripted driver (its
    warm-up, a clone of it, its labels on the learner's states), as ``key=value``."""
    c, lc = cfg["collector"], cfg["loss"]
    out = []
    if c["warmup"] == "expert" and c["init_random_frames"] > 0:
        out.append(f"collector.warmup='expert' (init_random_frames {c['init_random_frames']})")
    if cfg["bc"].get("pretrain"):
        out.append("bc.pretrain=True")
    if lc["demo_bc"] > 0:
        out.append(f"loss.demo_bc={lc['demo_bc']!r}")
    if lc.get("demo_replay", 0) > 0:
        out.append(f"loss.demo_replay={lc['demo_replay']!r}")
    return out


def validate_exploration(x: dict[str, Any]) -> None:
    """Refuse an unknown ``exploration.space`` or ``exploration.process``."""
    space, process = x.get("space", "action"), x.get("process", "gaussian")
    if space not in NOISE_SPACES:
        raise ValueError(f"exploration.space must be one of {NOISE_SPACES}, got {space!r}")
    if process not in NOISE_PROCESSES:
        raise ValueError(f"exploration.process must be one of {NOISE_PROCESSES}, got {process!r}")


def _validate_workers(cfg: dict[str, Any]) -> None:
    workers = cfg["collector"]["workers"]
    if not isinstance(workers, int) or isinstance(workers, bool) or workers < 1:
        raise ValueError(f"collector.workers must be an integer >= 1, got {workers!r}")
    if workers > 1 and cfg["algo"] != "ppo":
        raise ValueError(
            f"collector.workers > 1 is for the PPO trainer (TD3's frame-stack replay stores "
            f"one env's stream of decisions), got collector.workers={workers!r} for "
            f"{cfg['algo']!r}"
        )
    if workers > 1 and cfg["collector"]["frames_per_batch"] % workers:
        raise ValueError(
            f"collector.frames_per_batch must be a multiple of collector.workers ({workers}), "
            f"got {cfg['collector']['frames_per_batch']!r}"
        )


def training_towns(cfg: dict[str, Any]) -> list[str | int]:
    """The towns a run trains on (``env.towns``, else ``env.town``); never the paper's test
    town nor a held-out seed (``aegis.envs.town_draw.HELD_OUT_FROM``)."""
    e = cfg["env"]
    towns = parse_towns(e["town"] if e["towns"] is None else e["towns"])
    bad = [t for t in towns if t == "test" or (isinstance(t, int) and t >= HELD_OUT_FROM)]
    if bad:
        raise ValueError(
            f"env.towns must not hold the unseen towns ('test', seeds >= {HELD_OUT_FROM:,}), "
            f"got {bad[:5]!r}"
        )
    return towns


def validate_timing_curriculum(cfg: dict[str, Any]) -> None:
    """``env.timing_curriculum`` is None or [start in (0, 1], frames > 0] and
    ``env.timing_draw`` None or [lo, hi] with 0 < lo <= hi <= 1; either (not both) on a DOS
    scenario collected in-process (the trainer sets the scale on its own env)."""
    cur, draw = cfg["env"].get("timing_curriculum"), cfg["env"].get("timing_draw")
    if cur is None and draw is None:
        return
    if cur is not None and (
        not isinstance(cur, list | tuple) or len(cur) != 2 or not 0.0 < cur[0] <= 1.0 or cur[1] <= 0
    ):
        raise ValueError(
            f"env.timing_curriculum must be [start in (0, 1], frames > 0] or null, got {cur!r}"
        )
    if draw is not None and (
        not isinstance(draw, list | tuple) or len(draw) != 2 or not 0.0 < draw[0] <= draw[1] <= 1.0
    ):
        raise ValueError(
            f"env.timing_draw must be [lo, hi] with 0 < lo <= hi <= 1, or null, got {draw!r}"
        )
    if cur is not None and draw is not None:
        raise ValueError(
            f"env.timing_curriculum and env.timing_draw both set the hidden actor's timing; "
            f"set one, got {cur!r} and {draw!r}"
        )
    key = "env.timing_curriculum" if cur is not None else "env.timing_draw"
    if SCENARIOS[cfg["env"]["scenario"]].n_cases == 0:
        dos = sorted(k for k, v in SCENARIOS.items() if v.n_cases > 0)
        raise ValueError(
            f"{key} times a DOS scenario's hidden actor ({dos}), "
            f"got scenario {cfg['env']['scenario']!r}"
        )
    if cfg["collector"]["workers"] != 1:
        raise ValueError(
            f"{key} needs collector.workers: 1 (the trainer scales its own "
            f"env's timing), got {cfg['collector']['workers']!r}"
        )


def validate(cfg: dict[str, Any]) -> None:
    if cfg["method"] not in METHODS:
        raise ValueError(f"unknown method {cfg['method']!r}; valid: {list(METHODS)}")
    if cfg["env"]["scenario"] not in SCENARIOS:
        raise ValueError(
            f"unknown scenario {cfg['env']['scenario']!r}; valid scenarios: {sorted(SCENARIOS)}"
        )
    if not isinstance(cfg["env"]["scenario_config"], dict):
        raise ValueError(
            "env.scenario_config is a mapping of scenario config overrides, "
            f"got {cfg['env']['scenario_config']!r}"
        )
    if cfg["total_frames"] <= 0:
        raise ValueError(f"total_frames must be > 0, got {cfg['total_frames']!r}")
    sched = cfg["network"].get("scale_schedule")
    if sched is not None and (len(sched) != 2 or not all(v > 0 for v in sched)):
        raise ValueError(f"network.scale_schedule must be [start, end] > 0, got {sched!r}")
    validate_timing_curriculum(cfg)
    if cfg["algo"] == "ppo" and cfg["collector"]["init_random_frames"] > 0:
        c, fpb = cfg["collector"], cfg["collector"]["frames_per_batch"]
        if c["warmup"] != "expert":
            raise ValueError(f"PPO's warm-up is the scripted driver's, got {c['warmup']!r}")
        if c["init_random_frames"] % fpb:
            raise ValueError(
                f"PPO's collector.init_random_frames must be a multiple of frames_per_batch "
                f"({fpb}), got {c['init_random_frames']!r}"
            )
        if cfg["loss"]["demo_replay"] <= 0:
            raise ValueError(
                "PPO's scripted warm-up fills the aggregated demonstrations: it needs "
                f"loss.demo_replay > 0, got {cfg['loss']['demo_replay']!r}"
            )
    validate_exploration(cfg.get("exploration", {}))
    if cfg["network"]["critic"] not in CRITIC_INPUTS:
        raise ValueError(
            f"network.critic must be one of {CRITIC_INPUTS}, got {cfg['network']['critic']!r}"
        )
    enc = cfg["network"].get("class_encoding", "id")
    if enc not in CLASS_ENCODINGS:
        raise ValueError(f"network.class_encoding must be one of {CLASS_ENCODINGS}, got {enc!r}")
    _validate_workers(cfg)
    training_towns(cfg)
    kl = cfg["optim"].get("target_kl")
    if kl is not None and not kl > 0:
        raise ValueError(f"optim.target_kl must be > 0 or None, got {kl!r}")
    lr_end = cfg["optim"].get("lr_end")
    if lr_end is not None and not 0 <= lr_end <= cfg["optim"]["lr"]:
        raise ValueError(f"optim.lr_end must be in [0, optim.lr] or None, got {lr_end!r}")
    if cfg["method"] == "vanilla":
        cfg["loss"]["alpha"] = 0.0
    _check_recipe(cfg)


def _check_recipe(cfg: dict[str, Any]) -> None:
    """The recipe's promise: ``reward`` reads no scripted driver (except ``bc``, the paper's
    BC baseline, which is defined by its cloned start)."""
    if cfg["recipe"] not in RECIPES:
        raise ValueError(f"unknown recipe {cfg['recipe']!r}; valid: {list(RECIPES)}")
    if cfg["method"] == "bc" and cfg["algo"] == "td3":
        # the paper's BC baseline: cloned from the scripted warm-up, then TD3 from the reward
        # (no demonstration term) — in either recipe
        c = cfg["collector"]
        c["warmup"], c["init_random_frames"] = "expert", c["init_random_frames"] or 1_500
        cfg["bc"]["pretrain"] = True
        cfg["loss"]["demo_bc"] = 0.0
    reads = scripted_reads(cfg)
    if cfg["recipe"] == "reward" and cfg["method"] != "bc" and reads:
        raise ValueError(
            "recipe 'reward' learns from the reward alone, but "
            f"{', '.join(reads)} read the scripted driver; use --recipe imitation"
        )


def flat_defaults(algo: str) -> dict[str, Any]:
    """``{dotted key: default}`` of ``algo``'s config (``env.scenario_config`` is one key)."""
    out: dict[str, Any] = {}

    def walk(d: dict, prefix: str) -> None:
        for k, v in d.items():
            if isinstance(v, dict) and k != "scenario_config":
                walk(v, f"{prefix}{k}.")
            else:
                out[prefix + k] = v

    walk(DEFAULTS[algo], "")
    return out


def _shown(defaults: dict[str, Any], key: str) -> str:
    """A default as YAML would write it (``null``, ``[6, 16]``), or — where it has none."""
    if key not in defaults:
        return "—"
    text = yaml.safe_dump(defaults[key], default_flow_style=True).strip()
    return f"`{text.removesuffix('...').strip()}`"


def reference() -> str:
    """Every config key, its TD3 and PPO default and its meaning, as a markdown table (the
    text of docs/config.md)."""
    td3, ppo = flat_defaults("td3"), flat_defaults("ppo")
    keys = sorted(set(td3) | set(ppo), key=lambda k: (k.count("."), k.split(".")[0], k))
    lines = [
        "# Config reference",
        "",
        "Generated by `python -m aegis.config --list --markdown` (a test keeps it in sync).",
        "Defaults are the paper's hyperparameters and the deviations listed in",
        "[training.md](training.md); a shipped YAML (`src/aegis/configs/`) holds only what its",
        "recipe changes; one that names `extends: NAME.yaml` (a YAML beside it) holds only what",
        "differs from that one. Any key can be set on the command line: `--section.key=value`.",
        "",
        "| key | TD3 default | PPO default | meaning |",
        "|---|---|---|---|",
    ]
    lines += [
        f"| `{k}` | {_shown(td3, k)} | {_shown(ppo, k)} | {MEANINGS[k].replace('|', '&#124;')} |"
        for k in keys
    ]
    return "\n".join(lines) + "\n"


def main(argv: list[str] | None = None) -> None:
    """``python -m aegis.config --list [--markdown]``: every config key, its defaults and its
    meaning."""
    p = argparse.ArgumentParser(prog="python -m aegis.config", description=main.__doc__)
    p.add_argument("--list", action="store_true", help="every key, its defaults, its meaning")
    p.add_argument("--markdown", action="store_true", help="as docs/config.md's table")
    args = p.parse_args(argv)
    if not args.list:
        p.error("nothing to do: --list")
    if args.markdown:
        sys.stdout.write(reference())
        return
    td3, ppo = flat_defaults("td3"), flat_defaults("ppo")
    for k in sorted(set(td3) | set(ppo)):
        shown = [f"{a}={d[k]!r}" for a, d in (("td3", td3), ("ppo", ppo)) if k in d]
        sys.stdout.write(f"{k}  ({', '.join(shown)})\n    {MEANINGS[k]}\n")


if __name__ == "__main__":
    main()
