"""Each trainer entry point runs a few hundred frames in a subprocess and leaves a loadable
checkpoint; a TD3 run killed mid-way resumes from its last checkpoint."""

from __future__ import annotations

import json
import os
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
import torch
import yaml

FAST = [
    "--network.hidden=32",
    "--logger.backend=none",
    "--eval.episodes=1",
    "--eval.test_episodes=1",
    "--threads=1",
]
# the shipped TD3 recipe clones the scripted driver first: a few updates of it here
BC_UPDATES = 5
TD3_FAST = [
    *FAST,
    "--replay_buffer.batch_size=4",
    f"--bc.updates={BC_UPDATES}",
    f"--bc.critic_updates={BC_UPDATES}",
]


ENV = {**os.environ, "RL_WARNINGS": "False", "WANDB_MODE": "disabled"}


def _run(args, **kw):
    return subprocess.run(
        [sys.executable, "-m", *args], capture_output=True, text=True, env=ENV, timeout=600, **kw
    )


def _ckpt(run: Path) -> dict:
    return torch.load(run / "checkpoint.pt", weights_only=True)


@pytest.mark.parametrize(
    "method,recipe", [("random", "reward"), ("bc", "reward"), ("cam", "imitation")]
)
def test_td3_entry_point(tmp_path, method, recipe):
    run = tmp_path / "td3"
    cloned = method == "bc" or recipe == "imitation"
    r = _run(
        [
            "aegis.trainers.td3",
            "--scenario",
            "left_turn",
            "--recipe",
            recipe,
            "--method",
            method,
            "--total-frames",
            "200",
            "--run-dir",
            str(run),
            "--collector.init_random_frames=50",
            "--optim.utd_ratio=0.2",
            "--eval.every_frames=100",
            *TD3_FAST,
            # the sample augmentations: random shift (frames and attention targets), class noise
            *(
                ["--replay_buffer.shift=3", "--replay_buffer.class_noise=0.2"]
                if method == "random"
                else []
            ),
        ]
    )
    assert r.returncode == 0, r.stderr[-3000:]
    ck = _ckpt(run)
    assert ck["frames"] == 200 and ck["updates"] > 0
    # the imitation recipe and the bc baseline fit the actor to the scripted driver before
    # TD3 starts; the reward recipe does not. The guidance window counts actor updates only
    # (not the critic-only ones after cloning)
    assert ck["bc_done"]
    assert (run / "metrics" / "scalars" / "losses" / "bc_mse.csv").exists() == cloned
    assert (run / "metrics" / "scalars" / "losses" / "q_action_spread.csv").exists()
    if method == "random":
        assert int(ck["loss"]["guidance.updates"]) == ck["updates"]
        assert (run / "metrics" / "scalars" / "losses" / "loss_demo.csv").exists()
    cfg = yaml.safe_load((run / "config.yaml").read_text())
    assert cfg["method"] == method and cfg["env"]["scenario"] == "left_turn"
    assert cfg["recipe"] == recipe
    assert cfg["replay_buffer"]["shift"] == (3 if method == "random" else 0)
    assert cfg["replay_buffer"]["class_noise"] == (0.2 if method == "random" else 0.0)
    assert (run / "git.txt").read_text().strip()
    assert list(run.glob("replay-*"))
    summary = yaml.safe_load((run / "summary.yaml").read_text())
    # the actor kept by train-town success drove the unseen test town at the end
    test = summary["test"]
    assert test["kept_at_frames"] in (100, 200) and 0.0 <= test["success"] <= 1.0
    kept = torch.load(run / "best_actor.pt", weights_only=True)
    assert kept["frames"] == test["kept_at_frames"] and kept["actor"]
    assert (run / "metrics" / "scalars" / "test" / "success.csv").exists()
    # ... through aegis.eval, which also wrote what its machine attention looked at
    report = json.loads((run / "eval" / "test.json").read_text())
    assert report["mean"]["success"] == test["success"] and -1 <= report["mean"]["cc"] <= 1
    assert abs(sum(report["focus"].values()) - 1) < 0.05
    if method == "random":  # the CLI again: fixed action, noisier masks
        r = _run(
            [
                "aegis.eval",
                str(run),
                "--town",
                "train",
                "--episodes",
                "1",
                "--fixed-action",
                "0.6",
                "--corruption",
                "0.2",
            ]
        )
        assert r.returncode == 0, r.stderr[-3000:]
        fixed = json.loads((run / "eval" / "train-fixed0p6-corrupt0p2.json").read_text())
        assert fixed["fixed_action"] == 0.6 and len(fixed["episodes"]) == 1
        assert fixed["corruption"] == 0.2
        assert "| success |" in (run / "eval" / "train-fixed0p6-corrupt0p2.md").read_text()


def test_ppo_entry_point(tmp_path):
    run = tmp_path / "ppo"
    r = _run(
        [
            "aegis.trainers.ppo",
            "--scenario",
            "dos1",
            "--recipe",
            "imitation",
            "--method",
            "random",
            "--total-frames",
            "128",
            "--run-dir",
            str(run),
            "--collector.frames_per_batch=64",
            "--optim.epochs=1",
            "--optim.minibatch=32",
            "--eval.every_frames=1000",
            "--loss.demo_bc=0.5",  # the env labels every state with the scripted driver's action
            "--network.scale_schedule=[0.5, 0.1]",
            "--loss.demo_replay=100",  # the demonstration term on the aggregated states
            # the first batch driven by the scripted driver and cloned, not a PPO batch
            "--collector.init_random_frames=64",
            "--bc.updates=3",
            *FAST,
        ]
    )
    assert r.returncode == 0, r.stderr[-3000:]
    ck = _ckpt(run)
    assert ck["frames"] == 128 and ck["updates"] == 2  # PPO's: the second batch only
    # the collector's samples had the std the schedule set for each batch (0 and 64 frames)
    scale = (run / "metrics" / "scalars" / "train" / "policy_scale.csv").read_text().split()
    assert [float(row.split(",")[1]) for row in scale] == pytest.approx([0.5, 0.3])
    assert ck["replay_dir"] == "replay-128"  # the aggregated demonstrations, checkpointed
    scalars = run / "metrics" / "scalars"
    demo = (scalars / "losses" / "demo_mse.csv").read_text().split()
    assert len(demo) == 1 and float(demo[0].split(",")[1]) > 0
    assert len((scalars / "losses" / "bc_mse.csv").read_text().split()) == 1
    driven = (scalars / "train" / "expert_driven.csv").read_text().split()
    assert [float(row.split(",")[1]) for row in driven] == [1.0, 0.0]
    # DOS: the kept actor drove all 20 evaluation cases of the unseen town
    test = yaml.safe_load((run / "summary.yaml").read_text())["test"]
    assert test["kept_at_frames"] == 128
    report = json.loads((run / "eval" / "test.json").read_text())
    assert sorted(e["case"] for e in report["episodes"]) == list(range(5, 25))
    assert report["policy"] == "deterministic"
    # the stochastic policy PPO trained, through aegis.eval
    args = ["aegis.eval", run, "--town", "train", "--episodes", "1", "--sampled", "--no-attention"]
    r = _run(list(map(str, args)))
    assert r.returncode == 0, r.stderr[-3000:]
    sampled = json.loads((run / "eval" / "train-sampled.json").read_text())
    assert sampled["policy"] == "sampled" and len(sampled["episodes"]) == 1
    assert "sampled policy" in (run / "eval" / "train-sampled.md").read_text()


def test_ppo_reward_recipe_entry_point(tmp_path):
    """The shipped DOS recipe: PPO from the reward alone, its value on the privileged state."""
    run = tmp_path / "ppo"
    r = _run(
        [
            *("aegis.trainers.ppo", "--scenario", "dos2", "--method", "vanilla"),
            *("--total-frames", "128", "--run-dir", str(run)),
            *("--collector.frames_per_batch=64", "--optim.epochs=1", "--optim.minibatch=32"),
            *("--eval.every_frames=1000", "--eval.test_town=false", *FAST),
        ]
    )
    assert r.returncode == 0, r.stderr[-3000:]
    ck = _ckpt(run)
    assert ck["frames"] == 128 and ck["updates"] == 4  # two batches of two minibatches
    cfg = yaml.safe_load((run / "config.yaml").read_text())
    assert cfg["recipe"] == "reward" and cfg["network"]["critic"] == "state"
    assert not (run / "metrics" / "scalars" / "losses" / "bc_mse.csv").exists()


def test_unknown_scenario_exits_with_valid_list():
    r = _run(["aegis.trainers.td3", "--scenario", "roundabout"])
    assert r.returncode != 0 and "valid scenarios" in r.stderr


def test_killed_run_resumes(tmp_path):
    run = tmp_path / "resume"
    args = [
        "aegis.trainers.td3",
        "--scenario",
        "left_turn",
        "--method",
        "random",
        "--total-frames",
        "400",
        "--run-dir",
        str(run),
        "--collector.init_random_frames=50",
        "--optim.utd_ratio=0.2",
        "--checkpoint.every_frames=100",
        "--eval.every_frames=100000",
        *TD3_FAST,
    ]
    p = subprocess.Popen(
        [sys.executable, "-m", *args],
        env=ENV,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
        start_new_session=True,
    )
    try:
        t0 = time.time()
        while time.time() - t0 < 300:
            if (run / "checkpoint.pt").exists() and _ckpt(run)["frames"] >= 200:
                break
            if p.poll() is not None:
                pytest.fail("training finished before it could be killed")
            time.sleep(0.2)
        os.killpg(p.pid, signal.SIGKILL)
    finally:
        p.wait()
    killed = _ckpt(run)
    assert 200 <= killed["frames"] < 400
    r = _run(args)  # without --resume the killed run's checkpoint is not overwritten
    assert r.returncode != 0 and "already holds a checkpoint" in r.stderr
    assert _ckpt(run)["frames"] == killed["frames"]
    r = _run([*args, "--resume"])
    assert r.returncode == 0, r.stderr[-3000:]
    done = _ckpt(run)
    assert done["frames"] == 400
    assert done["updates"] > killed["updates"]
    assert int(done["loss"]["guidance.updates"]) == done["updates"]  # reward recipe: no clone
    assert done["episodes"] >= killed["episodes"]
    assert_one_row_per_step(run)
    # continued for longer: the replay sized for 400 frames moves into one for 500
    r = _run([*args, "--resume", "--total-frames", "500"])
    assert r.returncode == 0, r.stderr[-3000:]
    assert "400 entries of a 400-entry buffer loaded into 500 entries" in r.stderr
    longer = _ckpt(run)
    assert longer["frames"] == 500 and longer["updates"] > done["updates"]
    assert yaml.safe_load((run / "config.yaml").read_text())["total_frames"] == 500
    assert_one_row_per_step(run)


def assert_one_row_per_step(run: Path) -> None:
    """Every csv metric holds each step once (a resumed run's re-logged steps replaced the
    killed run's rows instead of doubling them)."""
    files = list((run / "metrics" / "scalars").rglob("*.csv"))
    assert files
    for f in files:
        steps = [int(row.split(",")[0]) for row in f.read_text().split()]
        assert len(steps) == len(set(steps)), f"{f}: a step twice"
        assert steps == sorted(steps), f"{f}: steps out of order"


@pytest.fixture(scope="module")
def finished_run(tmp_path_factory):
    """A tiny finished TD3 run to damage."""
    run = tmp_path_factory.mktemp("done") / "run"
    args = [
        *("aegis.trainers.td3", "--scenario", "left_turn", "--method", "vanilla"),
        *("--total-frames", "100", "--run-dir", str(run)),
        *("--collector.init_random_frames=50", "--optim.utd_ratio=0.2"),
        *("--eval.every_frames=50", "--eval.test_town=false", *TD3_FAST),
    ]
    r = _run(args)
    assert r.returncode == 0, r.stderr[-3000:]
    return run, args


@pytest.mark.parametrize("damaged", ["checkpoint.pt", "best_actor.pt", "replay", "config.yaml"])
def test_a_damaged_run_file_is_one_line_naming_it(tmp_path, finished_run, damaged):
    src, args = finished_run
    run = tmp_path / "run"
    shutil.copytree(src, run)
    if damaged == "replay":
        target = next(run.glob("replay-*")) / "storage" / "meta.json"
        name = target.parents[1].name
    else:
        target, name = run / damaged, damaged
    target.write_bytes(target.read_bytes()[: len(target.read_bytes()) // 3])
    args = [a if a != str(src) else str(run) for a in args]
    r = _run([*args, "--resume", "--total-frames", "150"])
    assert r.returncode == 2, r.stderr[-3000:]
    lines = [ln for ln in r.stderr.splitlines() if "ERROR" in ln or "error:" in ln]
    assert len(lines) == 1 and name in lines[0], r.stderr[-3000:]
    assert "Traceback" not in r.stderr


def test_td3_aegis_with_shipped_attention(tmp_path):
    from aegis.attention.model_io import WEIGHTS

    if not WEIGHTS.exists():
        pytest.skip("shipped human-attention weights not present")
    run = tmp_path / "aegis"
    r = _run(
        [
            "aegis.trainers.td3",
            "--scenario",
            "left_turn",
            "--method",
            "aegis",
            "--total-frames",
            "150",
            "--run-dir",
            str(run),
            "--collector.init_random_frames=50",
            "--optim.utd_ratio=0.2",
            "--loss.guidance_updates=10",
            "--loss.n_steps=3",
            "--loss.preact_l2=0.001",
            "--env.action_repeat=2",
            "--eval.every_frames=1000",
            *TD3_FAST,
        ]
    )
    assert r.returncode == 0, r.stderr[-3000:]
    ck = _ckpt(run)
    assert int(ck["loss"]["guidance.updates"]) == ck["updates"] >= 10
    assert (run / "metrics" / "scalars" / "losses" / "action_saturated.csv").exists()
    assert "attention targets switched off" in r.stderr
