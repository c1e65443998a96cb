"""Every shipped config loads and instantiates; every sweep names real config keys."""

from __future__ import annotations

import copy
import json
from pathlib import Path
from typing import Any

import pytest
import yaml
from torchrl.data import Bounded

from aegis.build import (
    expert_labels,
    make_ppo_loss,
    make_ppo_modules,
    make_td3_loss,
    make_td3_modules,
)
from aegis.config import (
    CONFIG_DIR,
    DEFAULTS,
    _yaml_layers,
    apply_override,
    config_path,
    flat_defaults,
    load_config,
    main,
    reference,
    scripted_reads,
    training_towns,
)
from aegis.config_keys import MEANINGS
from aegis.models.policy import AttentionEncoder

CONFIGS = sorted([*CONFIG_DIR.glob("*.yaml"), *(CONFIG_DIR / "imitation").glob("*.yaml")])
SWEEPS = sorted((CONFIG_DIR / "sweeps").glob("*.yaml"))
SPEC = Bounded(-1.0, 1.0, (1,))
SHIPPED = [
    ("td3", "left_turn"),
    ("td3", "car_following"),
    *(("ppo", f"dos{i}") for i in range(1, 5)),
]


def test_configs_exist():
    for algo, scenario in SHIPPED:
        for recipe in ("reward", "imitation"):
            assert config_path(algo, scenario, recipe).exists(), (algo, scenario, recipe)
    assert len(SWEEPS) >= 3


@pytest.mark.parametrize("algo,scenario", SHIPPED)
def test_the_default_recipe_reads_no_scripted_driver(algo, scenario):
    """What ``python -m aegis.trainers.<algo> --scenario <scenario>`` runs learns from the
    reward alone, for every method but the BC baseline: no scripted warm-up, no clone, no
    demonstration labels — and the env is not even asked for the scripted driver's action."""
    for method in ("aegis", "vanilla", "cam", "random"):
        cfg = load_config(algo, scenario=scenario, overrides=[("method", method)])
        assert cfg["recipe"] == "reward" and scripted_reads(cfg) == [], method
        assert not expert_labels(cfg), method
    imitation = load_config(algo, scenario=scenario, recipe="imitation")
    assert imitation["recipe"] == "imitation" and scripted_reads(imitation)
    with pytest.raises(ValueError, match=r"loss\.demo_bc=0\.4 read the scripted driver"):
        load_config(algo, scenario=scenario, overrides=[("loss.demo_bc", "0.4")])


def test_bc_is_the_cloned_baseline_in_either_recipe():
    cfg = load_config("td3", scenario="left_turn", overrides=[("method", "bc")])
    assert cfg["bc"]["pretrain"] and cfg["collector"]["warmup"] == "expert"
    assert cfg["loss"]["demo_bc"] == 0.0  # cloned, then TD3 from the reward
    with pytest.raises(ValueError, match="unknown recipe 'dagger'"):
        load_config("td3", scenario="left_turn", recipe="dagger")


@pytest.mark.parametrize("path", CONFIGS, ids=lambda p: p.stem)
def test_config_instantiates(path: Path):
    algo = path.stem.split("_", 1)[0]
    cfg = load_config(algo, path=path)
    assert cfg["recipe"] == ("imitation" if path.parent.name == "imitation" else "reward")
    # a scenario's own YAML names it; a family's (ppo_dos) leaves it to --scenario
    assert path.stem.endswith(f"_{cfg['env']['scenario']}") or path.stem.endswith("_dos")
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
    with pytest.raises(ValueError, match="scale_schedule"):
        load_config("ppo", overrides=[("network.scale_schedule", "[0.5]")])
    warm = [("recipe", "imitation"), ("collector.init_random_frames", "2048")]
    with pytest.raises(ValueError, match="demo_replay > 0"):
        load_config("ppo", overrides=warm)
    with pytest.raises(ValueError, match="multiple of frames_per_batch"):
        load_config("ppo", overrides=[*warm[:1], ("collector.init_random_frames", "100")])
    with pytest.raises(ValueError, match="scripted driver's"):
        load_config("ppo", overrides=[*warm, ("collector.warmup", "random")])
    load_config("ppo", overrides=[*warm, ("loss.demo_replay", "4096")])
    with pytest.raises(ValueError, match="recipe 'reward' learns from the reward alone"):
        load_config("ppo", overrides=[*warm[1:], ("loss.demo_replay", "4096")])
    with pytest.raises(ValueError, match="target_kl"):
        load_config("ppo", overrides=[("optim.target_kl", "0")])
    assert load_config("ppo", overrides=[("optim.target_kl", "0.02")])["optim"]["target_kl"] == 0.02
    with pytest.raises(ValueError, match=r"optim.lr_end must be in \[0, optim.lr\].*0.01"):
        load_config("ppo", overrides=[("optim.lr_end", "0.01")])
    with pytest.raises(ValueError, match=r"collector.workers must be an integer >= 1, got 0"):
        load_config("ppo", overrides=[("collector.workers", "0")])
    with pytest.raises(ValueError, match=r"is for the PPO trainer.*'td3'"):
        load_config("td3", overrides=[("collector.workers", "2")])
    with pytest.raises(ValueError, match=r"multiple of collector.workers"):
        load_config("ppo", overrides=[("collector.workers", "3")])
    assert load_config("ppo", overrides=[("collector.workers", "2")])["collector"]["workers"] == 2
    cfg = load_config("td3", overrides=[("env.towns", "0..15")])
    assert training_towns(cfg) == list(range(16)) and cfg["env"]["towns"] == "0..15"
    assert training_towns(load_config("td3", overrides=[("env.towns", "[train, 3]")])) == [
        "train",
        3,
    ]
    with pytest.raises(ValueError, match="must not hold the unseen towns"):
        load_config("td3", overrides=[("env.towns", "[3, 1000000]")])
    with pytest.raises(ValueError, match="must not hold the unseen towns"):
        load_config("td3", overrides=[("env.towns", "[test]")])


def test_vanilla_forces_alpha_zero():
    assert load_config("td3", overrides=[("method", "vanilla")])["loss"]["alpha"] == 0.0


def _leaves(d: dict, prefix: str = ""):
    for k, v in d.items():
        if isinstance(v, dict) and k != "scenario_config":
            yield from _leaves(v, f"{prefix}{k}.")
        else:
            yield f"{prefix}{k}", v


def _grid_points(sweep: dict) -> list[list[str]]:
    """The command lines a wandb grid agent runs (``--key=value`` for each parameter)."""
    import itertools

    params = sweep["parameters"]
    keys = sorted(params)
    values = [params[k]["values"] if "values" in params[k] else [params[k]["value"]] for k in keys]
    return [
        [f"--{k}={v}" for k, v in zip(keys, combo, strict=True)]
        for combo in itertools.product(*values)
    ]


@pytest.mark.parametrize("path", SWEEPS, ids=lambda p: p.stem)
def test_sweep_runs_resolve_like_the_cli(path: Path):
    """A sweep agent's ``--env.scenario=X`` loads the scenario's YAML, exactly as
    ``--scenario X`` does: both resolve to the same config."""
    from aegis.trainers.common import parse_cli

    sweep = yaml.safe_load(path.read_text())
    algo = sweep["program"].rsplit(".", 1)[-1]
    for args in _grid_points(sweep):
        swept, _ = parse_cli(algo, args, "test")
        scenario = swept["env"]["scenario"]
        rest = [a for a in args if not a.startswith("--env.scenario=")]
        cli, _ = parse_cli(algo, ["--scenario", scenario, *rest], "test")
        assert swept == cli, args
        # and the scenario's YAML was read: each value it sets that the sweep does not
        yml = config_path(algo, scenario, swept["recipe"])
        if yml.exists():
            swept_keys = {a[2:].split("=", 1)[0] for a in args}
            if swept["method"] == "vanilla":
                swept_keys.add("loss.alpha")  # vanilla is α = 0 by definition
            if swept["method"] == "bc" and swept["algo"] == "td3":
                swept_keys.add("collector.warmup")  # bc is its scripted warm-up, cloned
            # the YAML's layers (its ``extends`` chain), later ones winning; _leaves keeps
            # env.scenario_config whole, so a later one replaces an earlier one whole
            leaves: dict[str, Any] = {}
            for layer in _yaml_layers(yml):
                leaves.update(_leaves(layer))
            for key, value in leaves.items():
                if key not in swept_keys:
                    node = swept
                    for part in key.split("."):
                        node = node[part]
                    assert node == value, (key, node, value)


def test_disagreeing_scenarios_are_refused():
    from aegis.trainers.common import parse_cli

    with pytest.raises(SystemExit):
        parse_cli("td3", ["--scenario", "left_turn", "--env.scenario=car_following"], "test")


def test_a_built_wheel_ships_the_configs(tmp_path: Path):
    """The YAMLs are package data: a wheel has them and a config loads from it alone."""
    import subprocess
    import sys
    import zipfile

    root = Path(__file__).resolve().parents[2]
    subprocess.run(
        [
            sys.executable,
            "-m",
            "pip",
            "wheel",
            "--no-deps",
            "--no-build-isolation",
            "-q",
            "-w",
            str(tmp_path),
            str(root),
        ],
        check=True,
        capture_output=True,
    )
    (wheel,) = tmp_path.glob("aegis-*.whl")
    names = zipfile.ZipFile(wheel).namelist()
    assert "aegis/configs/td3_left_turn.yaml" in names
    assert "aegis/configs/sweeps/td3_methods.yaml" in names
    site = tmp_path / "site"
    zipfile.ZipFile(wheel).extractall(site)
    code = (
        "import aegis, pathlib; from aegis.config import load_config;"
        f"assert pathlib.Path(aegis.__file__).is_relative_to(pathlib.Path(r'{site}'));"
        "c = load_config('td3', scenario='left_turn'); print(c['env']['action_repeat'])"
    )
    out = subprocess.run(
        [sys.executable, "-c", code],
        env={"PYTHONPATH": str(site), "PATH": "/usr/bin:/bin"},
        capture_output=True,
        text=True,
        cwd=tmp_path,
    )
    assert out.returncode == 0, out.stderr[-2000:]
    expect = load_config("td3", scenario="left_turn")["env"]["action_repeat"]
    assert out.stdout.strip() == str(expect)


def test_cam_resolves_and_an_unknown_method_is_refused_with_one_line(capsys):
    from aegis.trainers.common import parse_cli

    cfg, _ = parse_cli("td3", ["--scenario", "left_turn", "--method", "cam"], "test")
    assert cfg["method"] == "cam"
    with pytest.raises(SystemExit):
        parse_cli("td3", ["--scenario", "left_turn", "--method", "gradcam"], "test")
    err = capsys.readouterr().err.strip().splitlines()[-1]
    assert "unknown method 'gradcam'" in err and "cam" in err


def test_ppo_policy_and_value_share_one_trunk():
    cfg = load_config("ppo", scenario="dos1", recipe="imitation")
    assert cfg["network"]["critic"] == "pixels"
    actor, critic = make_ppo_modules(cfg, SPEC)
    assert actor.module[0] is critic.module[0]  # the same TensorDictModule (the trunk)
    loss = make_ppo_loss(cfg, actor, critic)
    n_trunk = sum(p.numel() for p in actor.module[0].parameters())
    n_loss = sum(p.numel() for p in loss.parameters())
    n_sep = sum(p.numel() for p in actor.parameters()) + sum(p.numel() for p in critic.parameters())
    assert n_loss < n_sep - n_trunk / 2  # optimised once, not twice


def test_class_encoding_groups_builds_a_one_hot_encoder_and_an_unknown_one_is_refused():
    cfg = load_config(
        "ppo", scenario="dos1", recipe="imitation", overrides=[("network.class_encoding", "groups")]
    )
    actor, _ = make_ppo_modules(cfg, SPEC)
    assert actor.module[0].module.encoder.class_table.shape[1] == 5
    actor, _ = make_ppo_modules(load_config("ppo", scenario="dos2"), SPEC)  # ppo_dos2: groups2d
    (encoder,) = (m for m in actor.modules() if isinstance(m, AttentionEncoder))
    assert encoder.class_table.shape[1] == 2 and encoder.conv[0].in_channels == 2 * 3
    with pytest.raises(ValueError, match=r"class_encoding must be one of \('id', 'groups', 'gr"):
        load_config("ppo", scenario="dos1", overrides=[("network.class_encoding", "onehot")])


def test_a_state_critic_reads_state_and_the_policy_pixels():
    """network.critic: state — an asymmetric actor-critic: the critic (TD3) or value (PPO)
    reads the privileged low-dimensional state, the policy only the camera frames."""
    from aegis.envs.core import STATE_SIZE

    cfg = load_config("td3", scenario="left_turn", overrides=[("network.critic", "state")])
    actor, critic, _ = make_td3_modules(cfg, SPEC)
    assert actor.in_keys == ["pixels"] and critic.in_keys == ["state", "action"]
    assert critic.module.heads[0][0].in_features == STATE_SIZE + 1
    cfg = load_config("ppo", scenario="dos1", overrides=[("network.critic", "state")])
    actor, value = make_ppo_modules(cfg, SPEC)
    assert "state" not in actor.in_keys and "pixels" in actor.in_keys
    assert value.in_keys == ["state"]
    with pytest.raises(ValueError, match=r"network\.critic must be one of"):
        load_config("td3", overrides=[("network.critic", "lidar")])


FROZEN = Path(__file__).resolve().parents[1] / "data" / "resolved_configs.json"


def test_every_shipped_recipe_resolves_as_the_frozen_copy():
    """The resolved config of every shipped (algo, scenario, recipe), as frozen before the
    YAMLs were trimmed to what differs from the defaults (tests/data/resolved_configs.json).
    A change that alters a resolved config must update the copy on purpose."""
    frozen = json.loads(FROZEN.read_text())
    assert sorted(frozen) == sorted(
        f"{a} {s} {r}" for a, s in SHIPPED for r in ("reward", "imitation")
    )
    for key, want in frozen.items():
        algo, scenario, recipe = key.split()
        assert load_config(algo, scenario=scenario, recipe=recipe) == want, key


def test_a_yaml_extends_another_beside_it(tmp_path: Path):
    """``extends`` applies the named YAML first, then the file's own keys (nested sections
    merge key by key); a cycle and a path outside the folder are refused."""
    (tmp_path / "base.yaml").write_text("total_frames: 4096\noptim: {epochs: 4, lr: 0.001}\n")
    (tmp_path / "mid.yaml").write_text("extends: base.yaml\noptim: {epochs: 2}\n")
    (tmp_path / "top.yaml").write_text("extends: mid.yaml\nseed: 7\n")
    cfg = load_config("ppo", path=tmp_path / "top.yaml")
    assert (cfg["total_frames"], cfg["seed"]) == (4096, 7)
    assert (cfg["optim"]["epochs"], cfg["optim"]["lr"]) == (2, 0.001)
    (tmp_path / "base.yaml").write_text("extends: top.yaml\n")
    with pytest.raises(ValueError, match=r"extends itself: top\.yaml -> mid\.yaml -> base"):
        load_config("ppo", path=tmp_path / "top.yaml")
    (tmp_path / "out.yaml").write_text("extends: ../base.yaml\n")
    with pytest.raises(ValueError, match="extends must name a YAML beside it"):
        load_config("ppo", path=tmp_path / "out.yaml")
    (tmp_path / "gone.yaml").write_text("extends: missing.yaml\n")
    with pytest.raises(ValueError, match=r"cannot read config .*missing\.yaml"):
        load_config("ppo", path=tmp_path / "gone.yaml")
    # the imitation recipe's DOS1 YAML is its family's plus the one-hot class groups
    family = load_config("ppo", scenario="dos3", recipe="imitation")
    dos1 = load_config("ppo", scenario="dos1", recipe="imitation")
    assert dos1["network"].pop("class_encoding") == "groups"
    family["network"].pop("class_encoding")
    family["env"]["scenario"] = "dos1"
    assert dos1 == family


def _restated(data: dict, default: dict, prefix: str = "") -> list[str]:
    """The keys of a YAML mapping equal to their defaults (a scenario's name and the recipe
    label excepted: they say what the file is)."""
    out = []
    for k, v in data.items():
        if isinstance(v, dict) and k != "scenario_config":
            out += _restated(v, default[k], f"{prefix}{k}.")
        elif k in default and default[k] == v and k not in ("recipe", "scenario"):
            out.append(prefix + k)
    return out


def test_every_yaml_key_differs_from_its_default():
    """A shipped YAML holds only what differs from the defaults (a restated default is how
    defaults drift apart)."""
    assert _restated({"optim": {"epochs": 10}}, DEFAULTS["ppo"]) == ["optim.epochs"]
    for path in sorted(CONFIG_DIR.rglob("*.yaml")):
        if "sweeps" in path.parts:
            continue
        algo = path.name.split("_")[0]
        data = yaml.safe_load(path.read_text())
        # an extending YAML holds only what differs from the one it extends
        parent = data.pop("extends", None)
        base = load_config(algo, path=path.parent / parent) if parent else DEFAULTS[algo]
        restated = _restated(data, base)
        assert not restated, f"{path.name} restates defaults (or what it extends): {restated}"


def test_every_config_key_has_a_meaning_and_docs_config_md_is_current():
    """aegis.config_keys names every key of both trainers' defaults (and nothing else), and
    docs/config.md is what ``python -m aegis.config --list --markdown`` prints."""
    keys = set(flat_defaults("td3")) | set(flat_defaults("ppo"))
    assert keys - set(MEANINGS) == set(), "keys without a meaning"
    assert set(MEANINGS) - keys == set(), "meanings of keys that do not exist"
    doc = Path(__file__).resolve().parents[2] / "docs" / "config.md"
    assert doc.read_text() == reference(), (
        "docs/config.md is stale: python -m aegis.config --list --markdown > docs/config.md"
    )
    for key in ("env.towns", "loss.alpha", "optim.utd_ratio"):
        assert f"| `{key}` |" in doc.read_text()


def test_config_list_prints_every_key(capsys):
    main(["--list"])
    out = capsys.readouterr().out
    assert "loss.alpha  (td3=0.05, ppo=0.05)" in out
    assert "replay_buffer.batch_size  (td3=16)" in out
