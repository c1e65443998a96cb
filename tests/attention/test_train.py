"""Attention-network training, including distillation from a teacher network."""

from __future__ import annotations

import pytest
import torch

from aegis.attention.dataset import load_dataset, write_card
from aegis.attention.model_io import load_human_attention
from aegis.attention.record import record
from aegis.attention.train import spatial_kl, split_index, train


@pytest.fixture(scope="module")
def data_dir(tmp_path_factory):
    root = tmp_path_factory.mktemp("gaze_train")
    record(
        root,
        scenarios=["car_following"],
        towns=["train"],
        participant_ids=[0, 14],  # one training and one validation participant
        episodes=1,
        max_steps=40,
    )
    write_card(root, synthetic=True, command="test")
    return root


KW = dict(epochs=3, frames_per_epoch=32, batch_size=8, lr=5e-3, patience=5, seed=0, val_frames=16)


def test_student_distilled_from_teacher_moves_towards_it(data_dir, tmp_path):
    torch.set_num_threads(1)
    teacher = tmp_path / "teacher.pt"
    train(data_dir, teacher, width=6, **KW)
    res = {}
    for lam in (0.0, 1.0):
        out = tmp_path / f"student{lam}.pt"
        info = train(data_dir, out, width=3, teacher=teacher, distill=lam, **KW)
        assert info["teacher"] == str(teacher)
        res[lam] = load_human_attention(out)
    assert torch.load(tmp_path / "student1.0.pt", weights_only=True)["meta"]["distill"] == 1.0
    data = load_dataset(data_dir)
    x = data["frame"][split_index(data, "val")][:16]
    with torch.no_grad():
        t = load_human_attention(teacher)(x)
        gap = {lam: float((m(x) - t).abs().mean()) for lam, m in res.items()}
    assert gap[1.0] < gap[0.0], gap


def test_distill_weight_is_checked(data_dir, tmp_path):
    with pytest.raises(ValueError, match="distill"):
        train(data_dir, tmp_path / "x.pt", width=3, distill=1.5, **KW)
    with pytest.raises(ValueError, match="distill_kl"):
        train(data_dir, tmp_path / "x.pt", width=3, distill_kl=-1.0, **KW)
    with pytest.raises(ValueError, match="lr_schedule"):
        train(data_dir, tmp_path / "x.pt", width=3, lr_schedule="step", **KW)


def test_spatial_kl_compares_normalised_maps():
    g = torch.Generator().manual_seed(0)
    logits = torch.randn(3, 9, 16, generator=g)
    same = torch.sigmoid(logits)
    # the teacher map's scale does not matter: both are normalised to distributions
    assert float(spatial_kl(logits, 0.5 * same)) == pytest.approx(0.0, abs=1e-6)
    other = torch.rand(3, 9, 16, generator=g)
    kl = float(spatial_kl(logits, other))
    p = other.flatten(1) / other.flatten(1).sum(1, keepdim=True)
    q = same.flatten(1) / same.flatten(1).sum(1, keepdim=True)
    assert kl == pytest.approx(float((p * (p / q).log()).sum(1).mean()), rel=1e-5)
    assert kl > 0.01


def test_cosine_schedule_and_kl_term_train(data_dir, tmp_path):
    torch.set_num_threads(1)
    teacher = tmp_path / "teacher.pt"
    train(data_dir, teacher, width=4, **KW)
    out = tmp_path / "student.pt"
    info = train(
        data_dir,
        out,
        width=3,
        teacher=teacher,
        distill=0.8,
        distill_kl=0.05,
        lr_schedule="cosine",
        **KW,
    )
    assert info["lr_schedule"] == "cosine" and info["distill_kl"] == 0.05
    assert torch.load(out, weights_only=True)["meta"]["distill_kl"] == 0.05
    assert info["history"][-1]["train_bce"] < info["history"][0]["train_bce"]


def test_batchnorm_folding_is_exact():
    from aegis.attention.unet import AttentionUNet

    torch.manual_seed(0)
    net = AttentionUNet(width=4)
    net.train()
    x = torch.randint(0, 28, (4, 72, 128), dtype=torch.uint8)
    for _ in range(3):  # move the running statistics away from their init
        net(x)
    net.eval()
    with torch.no_grad():
        ref = net(x)
        fused = net.fuse_batchnorm()
        assert not any(isinstance(m, torch.nn.BatchNorm2d) for m in fused.modules())
        torch.testing.assert_close(fused(x), ref, atol=1e-5, rtol=1e-4)
