from __future__ import annotations

import torch

from aegis.models import AttentionPolicy, PPOActorNet, QValueNet, grid_shape


def test_shapes_and_ranges():
    p = AttentionPolicy(hidden=32)
    a, ttc, att = p(torch.randint(0, 28, (5, 3, 45, 80), dtype=torch.uint8))
    assert a.shape == (5, 1) and ttc.shape == (5, 1) and att.shape == (5, 7, 16)
    assert (a.abs() <= 1).all() and (ttc >= 0).all() and (ttc <= 5).all()
    torch.testing.assert_close(att.sum((-1, -2)), torch.ones(5))


def test_multi_camera_grid_spans_cameras():
    assert grid_shape(45, 80, 3) == (7, 56)
    p = PPOActorNet(hidden=32, n_cameras=3)
    _loc, scale, _ttc, att = p(torch.randint(0, 28, (2, 9, 45, 80), dtype=torch.uint8))
    assert att.shape == (2, 7, 56) and (scale > 0).all()


def test_action_depends_on_attention_output():
    """Changing the attention weights (Q/K) must change the action: the MLP reads E = M·V."""
    torch.manual_seed(0)
    p = AttentionPolicy(hidden=32)
    x = torch.randint(0, 28, (3, 3, 45, 80), dtype=torch.uint8)
    a0, _, m0 = p(x)
    with torch.no_grad():
        p.encoder.q[0].weight.mul_(5.0)
    a1, _, m1 = p(x)
    assert not torch.allclose(m0, m1)
    assert not torch.allclose(a0, a1)


def test_critic_shape():
    q = QValueNet(hidden=32)
    assert q(torch.zeros(4, 3, 45, 80, dtype=torch.uint8), torch.zeros(4, 1)).shape == (4, 1)
