"""HumanAttention transform: TorchRL's transform checklist (no env, Compose, env, ParallelEnv)."""

from __future__ import annotations

import functools

import pytest
import torch
from tensordict import TensorDict
from torchrl.envs import Compose, ParallelEnv, TransformedEnv
from torchrl.envs.utils import check_env_specs

from aegis.attention import AttentionUNet, HumanAttention, load_human_attention
from aegis.attention.model_io import WEIGHTS, save_model
from aegis.envs.torchrl_env import AegisEnv


@pytest.fixture(scope="module")
def weights(tmp_path_factory):
    torch.manual_seed(0)
    path = tmp_path_factory.mktemp("w") / "tiny.pt"
    save_model(AttentionUNet(width=4), path, {"test": True})
    return path


def _frames(*lead, n=1):
    return torch.randint(0, 28, (*lead, n, 72, 128), dtype=torch.uint8)


def test_no_env_batched_no_grad(weights):
    t = HumanAttention(grid=(7, 16), weights=weights)
    td = TensorDict({"attention_pixels": _frames(5)}, [5])
    out = t(td)["human_attention"]
    assert out.shape == (5, 7, 16) and not out.requires_grad
    assert (out >= 0).all() and (out <= 1).all()
    assert not any(p.requires_grad for p in t.net.parameters())


def test_multi_camera_side_by_side_and_keys(weights):
    t = HumanAttention(grid=(7, 56), weights=weights, in_key="att", out_key="target")
    out = t(TensorDict({"att": _frames(2, n=3)}, [2]))["target"]
    assert out.shape == (2, 7, 56)


def test_in_compose_and_switch_off(weights):
    t = HumanAttention(grid=(7, 16), weights=weights)
    c = Compose(t)
    td = c(TensorDict({"attention_pixels": _frames(3)}, [3]))
    assert td["human_attention"].abs().sum() > 0
    t.enabled = False
    td = c(TensorDict({"attention_pixels": _frames(3)}, [3]))
    assert (td["human_attention"] == 0).all()


def test_on_env_specs_and_render_switch(weights):
    env = TransformedEnv(
        AegisEnv("left_turn", attention=True), HumanAttention(grid=(7, 16), weights=weights)
    )
    try:
        check_env_specs(env)
        r = env.rollout(5)
        assert r["next", "human_attention"].shape == (5, 7, 16)
        env.transform.enabled = False
        assert env.base_env.core.render_attention is False
        r = env.rollout(3)
        assert (r["next", "human_attention"] == 0).all()
    finally:
        env.close()


def _make(weights):
    return TransformedEnv(
        AegisEnv("car_following", attention=True), HumanAttention(grid=(7, 16), weights=weights)
    )


def test_on_parallel_env(weights):
    env = ParallelEnv(2, functools.partial(_make, weights))
    try:
        r = env.rollout(4)
        assert r["next", "human_attention"].shape == (2, 4, 7, 16)
    finally:
        env.close()


@pytest.mark.skipif(not WEIGHTS.exists(), reason="shipped weights not trained yet")
def test_shipped_weights_load():
    net = load_human_attention()
    out = net(_frames(2)[:, 0])
    assert out.shape == (2, 72, 128) and float(out.min()) >= 0 and float(out.max()) <= 1


def test_corrupt_weights_named(tmp_path):
    bad = tmp_path / "bad.pt"
    bad.write_bytes(b"not a checkpoint")
    with pytest.raises(RuntimeError, match=r"bad\.pt"):
        load_human_attention(bad)
