"""Every shipped config loads and instantiates; every sweep names real config keys."""

from __future__ import annotations

import copy
from pathlib import Path

import pytest
import yaml
from torchrl.data import Bounded

from aegis.trainers.config import CONFIG_DIR, apply_override, load_config
from aegis.trainers.factories import (
    make_ppo_loss,
    make_ppo_modules,
    make_td3_loss,
    make_td3_modules,
)

CONFIGS = sorted(CONFIG_DIR.glob("*.yaml"))
SWEEPS = sorted((CONFIG_DIR / "sweeps").glob("*.yaml"))
SPEC = Bounded(-1.0, 1.0, (1,))


def test_configs_exist():
    names = {p.stem for p in CONFIGS}
    assert {
        "td3_left_turn",
        "td3_car_following",
        "ppo_dos1",
        "ppo_dos2",
        "ppo_dos3",
        "ppo_dos4",
    } <= names
    assert len(SWEEPS) >= 3


@pytest.mark.parametrize("path", CONFIGS, ids=lambda p: p.stem)
def test_config_instantiates(path: Path):
    algo = path.stem.split("_", 1)[0]
    cfg = load_config(algo, path=path)
    assert cfg["env"]["scenario"] in path.stem
    if algo == "td3":
        actor, critic, _explore = make_td3_modules(cfg, SPEC)
        loss = make_td3_loss(cfg, actor, critic, SPEC)
        assert loss.guidance is not None and loss.ttc is not None
    else:
        actor, critic = make_ppo_modules(cfg, SPEC)
        loss = make_ppo_loss(cfg, actor, critic)
        assert loss.guidance is not None and loss.ttc is None  # beta = 0 for PPO


@pytest.mark.parametrize("path", SWEEPS, ids=lambda p: p.stem)
def test_sweep_parameters_are_config_keys(path: Path):
    sweep = yaml.safe_load(path.read_text())
    algo = sweep["program"].rsplit(".", 1)[-1]
    assert sweep["command"][:3] == ["python", "-m", f"aegis.trainers.{algo}"]
    base = load_config(algo)
    for key, spec in sweep["parameters"].items():
        for value in spec.get("values", [spec.get("value")]):
            cfg = copy.deepcopy(base)
            apply_override(cfg, key, yaml.safe_dump(value).strip().removesuffix("..."))


def test_overrides_are_typed_and_validated():
    cfg = load_config("td3", scenario="left_turn", overrides=[("loss.alpha", "0.2"), ("seed", "3")])
    assert cfg["loss"]["alpha"] == 0.2 and cfg["seed"] == 3
    with pytest.raises(ValueError, match=r"unknown config key 'loss\.alpah'"):
        load_config("td3", overrides=[("loss.alpah", "0.1")])
    with pytest.raises(ValueError, match="expects float"):
        load_config("td3", overrides=[("loss.alpha", "high")])
    with pytest.raises(ValueError, match="valid scenarios"):
        load_config("td3", scenario="roundabout")
    with pytest.raises(ValueError, match="unknown method"):
        load_config("td3", overrides=[("method", "magic")])


def test_vanilla_forces_alpha_zero():
    assert load_config("td3", overrides=[("method", "vanilla")])["loss"]["alpha"] == 0.0
