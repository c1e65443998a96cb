from __future__ import annotations

import math

import pytest
import torch

from aegis.models import AttentionPolicy, PPOPolicyHead, PPOTrunk, QValueNet, grid_shape


def test_shapes_and_ranges():
    p = AttentionPolicy(hidden=32)
    a, ttc, att, pre = p(torch.randint(0, 28, (5, 3, 45, 80), dtype=torch.uint8))
    torch.testing.assert_close(a, torch.tanh(pre))
    assert a.shape == (5, 1) and ttc.shape == (5, 1) and att.shape == (5, 7, 16)
    assert (a.abs() <= 1).all() and (ttc >= 0).all() and (ttc <= 5).all()
    torch.testing.assert_close(att.sum((-1, -2)), torch.ones(5))


def test_multi_camera_grid_spans_cameras():
    assert grid_shape(45, 80, 3) == (7, 56)
    trunk = PPOTrunk(n_cameras=3)
    feat, att = trunk(torch.randint(0, 28, (2, 9, 45, 80), dtype=torch.uint8))
    _loc, scale, _ttc = PPOPolicyHead(trunk.out_features, hidden=32)(feat)
    assert att.shape == (2, 7, 56) and (scale > 0).all()


def test_action_depends_on_attention_output():
    """Changing the attention weights (Q/K) must change the action: the MLP reads E = M·V."""
    torch.manual_seed(0)
    p = AttentionPolicy(hidden=32)
    x = torch.randint(0, 28, (3, 3, 45, 80), dtype=torch.uint8)
    a0, _, m0, _ = p(x)
    with torch.no_grad():
        p.encoder.qkv.weight[:12].mul_(5.0)  # the query projection
    a1, _, m1, _ = p(x)
    assert not torch.allclose(m0, m1)
    assert not torch.allclose(a0, a1)


def test_critic_shape():
    q = QValueNet(hidden=32)
    assert q(torch.zeros(4, 3, 45, 80, dtype=torch.uint8), torch.zeros(4, 1)).shape == (4, 1)


def test_fused_qkv_equals_three_linear_layernorm():
    """Q, K, V from one (f → 3d) matmul + sliced LayerNorm = three Linear + LayerNorm."""
    torch.manual_seed(0)
    enc = AttentionPolicy(hidden=16).encoder
    with torch.no_grad():
        enc.norm_weight.uniform_(0.5, 1.5)
        enc.norm_bias.uniform_(-0.2, 0.2)
    tok = torch.randn(2, 112, 18)
    fused = enc.qkv(tok).unflatten(-1, (3, 12))
    fused = torch.nn.functional.layer_norm(fused, (12,)) * enc.norm_weight + enc.norm_bias
    for i in range(3):
        lin = torch.nn.Linear(18, 12)
        ln = torch.nn.LayerNorm(12)
        with torch.no_grad():
            lin.weight.copy_(enc.qkv.weight[12 * i : 12 * (i + 1)])
            lin.bias.copy_(enc.qkv.bias[12 * i : 12 * (i + 1)])
            ln.weight.copy_(enc.norm_weight[i])
            ln.bias.copy_(enc.norm_bias[i])
        torch.testing.assert_close(fused[:, :, i], ln(lin(tok)))


def test_twin_critic_shape_and_independent_heads():
    from aegis.models import TwinQValueNet

    q = TwinQValueNet(hidden=32)
    out = q(torch.randint(0, 28, (4, 3, 45, 80), dtype=torch.uint8), torch.rand(4, 1))
    assert out.shape == (4, 2) and not torch.allclose(out[:, 0], out[:, 1])


@pytest.mark.parametrize("twin", [False, True])
def test_critic_values_of_several_actions_equal_one_forward_each(twin):
    """``values`` (one encoder pass for K actions per state) = ``forward`` on each action,
    with leading batch dims, and the gradient reaches the actions."""
    from aegis.models import TwinQValueNet

    torch.manual_seed(0)
    q = (TwinQValueNet if twin else QValueNet)(hidden=32)
    px = torch.randint(0, 28, (2, 3, 3, 45, 80), dtype=torch.uint8)
    acts = (torch.rand(4, 2, 3, 1) * 2 - 1).requires_grad_()
    got = q.values(px, acts)
    assert got.shape == (4, 2, 3, 2 if twin else 1)
    for k in range(4):
        torch.testing.assert_close(got[k], q(px, acts[k]), rtol=1e-5, atol=1e-6)
    (g,) = torch.autograd.grad(got[..., 0].sum(), acts)
    assert g.abs().min() > 0


@pytest.mark.parametrize("cameras", [1, 3])
def test_token_cells_sit_on_the_tokens_receptive_fields(cameras):
    from aegis.attention.tokens import token_cells
    from aegis.models.policy import AttentionEncoder

    torch.manual_seed(0)
    enc = AttentionEncoder(frames=1, n_cameras=cameras)
    gh, gw = enc.grid
    x = torch.rand(32, 1, 45, 80 * cameras, requires_grad=True)
    feat = enc.conv(x)
    for i, j in [(0, 0), (gh - 1, gw - 1), (3, gw // 2)]:
        (g,) = torch.autograd.grad(feat[:, :, i, j].sum(), x, retain_graph=True)
        # the token's receptive field: the input pixels it can depend on, centred on 4i + 9
        rows = g.abs().sum((0, 1, 3)).nonzero()[:, 0]
        cols = g.abs().sum((0, 1, 2)).nonzero()[:, 0]
        assert (int(rows.min()) + int(rows.max())) / 2 == 4 * i + 9
        assert (int(cols.min()) + int(cols.max())) / 2 == 4 * j + 9
        # a map that is one hot pixel at that centre, at the attention network's 72×128 scale
        m = torch.zeros(1, 1, 72, 128 * cameras)
        m[0, 0, round((4 * i + 9.5) * 1.6 - 0.5), round((4 * j + 9.5) * 1.6 - 0.5)] = 1.0
        cells = token_cells(m, (gh, gw))[0, 0]
        assert cells.shape == (gh, gw) and int(cells.argmax()) == i * gw + j


def test_ppo_trunk_speed_input_and_projection():
    torch.manual_seed(0)
    px = torch.randint(0, 28, (4, 9, 45, 80), dtype=torch.uint8)
    raw = PPOTrunk(frames=3, n_cameras=3)
    f, att = raw(px)
    assert f.shape == (4, raw.out_features) and att.shape == (4, 7, 56)
    trunk = PPOTrunk(frames=3, n_cameras=3, features=32, speed=True)
    assert trunk.out_features == 33
    slow, _ = trunk(px, torch.full((4, 1), 2.0))
    fast, _ = trunk(px, torch.full((4, 1), 9.0))
    assert slow.shape == (4, 33) and slow[:, :32].abs().max() <= 1  # LayerNorm → tanh
    assert torch.equal(slow[:, :32], fast[:, :32])  # the image part ignores the speed
    assert torch.allclose(fast[:, 32] - slow[:, 32], torch.full((4,), 0.7))  # speed / 10
    with pytest.raises(ValueError, match="ego_speed"):
        trunk(px)
    with pytest.raises(ValueError, match="features"):
        PPOTrunk(frames=3, n_cameras=3, features=-1)


def test_ppo_head_bounded_scale():
    torch.manual_seed(0)
    f = torch.randn(64, 10) * 50  # large inputs: the raw std output saturates either way
    _, s_free, _ = PPOPolicyHead(10, hidden=8)(f)
    _, s_cap, _ = PPOPolicyHead(10, hidden=8, max_scale=0.6)(f)
    assert s_free.min() >= 1e-3 and s_cap.min() >= 1e-3 and s_cap.max() <= 0.6
    with pytest.raises(ValueError, match="max_scale"):
        PPOPolicyHead(10, max_scale=1e-4)


def test_ppo_head_with_one_learned_std_for_all_states():
    torch.manual_seed(0)
    head = PPOPolicyHead(10, hidden=8, state_scale=False)
    loc, scale, _ = head(torch.randn(5, 10))
    assert loc.shape == scale.shape == (5, 1)
    assert torch.allclose(scale, scale[0].expand_as(scale))  # the same for every state
    assert scale[0].item() == pytest.approx(0.6941, abs=1e-3)  # as the per-state head starts
    scale.sum().backward()
    assert head.shared_scale.state_independent_scale.grad is not None
    with pytest.raises(ValueError, match="state_scale"):
        PPOPolicyHead(10, max_scale=0.6, state_scale=False)


def test_ppo_head_with_a_fixed_std_that_is_not_learned():
    torch.manual_seed(0)
    head = PPOPolicyHead(10, hidden=8, fixed_scale=0.4)
    loc, scale, _ = head(torch.randn(5, 10))
    assert loc.shape == scale.shape == (5, 1) and torch.all(scale == 0.4)
    assert head.head[-1].out_features == 1  # the head outputs the mean only
    assert not any("scale" in n for n, _ in head.named_parameters())
    head.set_scale(0.1)
    assert torch.all(head(torch.randn(3, 10))[1] == 0.1)
    assert "scale_now" in head.state_dict()  # checkpointed with the policy
    with pytest.raises(ValueError, match="min_scale"):
        head.set_scale(0.0)
    with pytest.raises(ValueError, match="fixed_scale"):
        PPOPolicyHead(10, hidden=8).set_scale(0.2)
    with pytest.raises(ValueError, match="fixed_scale"):
        PPOPolicyHead(10, fixed_scale=0.4, max_scale=0.6)


@pytest.mark.parametrize("kw", [{}, {"state_scale": False}, {"fixed_scale": 0.4}])
def test_ppo_head_loc_offset_moves_where_the_policy_starts(kw):
    """The offset is added to the pre-tanh mean of every head layout, and nothing else
    changes; 0 is the plain head."""
    torch.manual_seed(0)
    plain = PPOPolicyHead(10, hidden=8, **kw)
    moved = PPOPolicyHead(10, hidden=8, loc_offset=0.3, **kw)
    moved.load_state_dict(plain.state_dict())
    f = torch.randn(5, 10)
    (l0, s0, t0), (l1, s1, t1) = plain(f), moved(f)
    assert torch.allclose(l1, l0 + 0.3) and torch.equal(s0, s1) and torch.equal(t0, t1)
    l1.sum().backward()  # the offset is a constant: the head's weights still learn the mean
    assert moved.head[-1].bias.grad is not None
    with pytest.raises(ValueError, match="loc_offset"):
        PPOPolicyHead(10, loc_offset=float("nan"))


def test_class_ids_as_one_scalar_channel_or_one_hot_groups():
    """Default: one channel per frame, id / (N − 1), cameras side by side. Groups: one 0/1
    channel per group and frame, 1 exactly where the pixel's class is in the group (sky in
    none), so a pedestrian is its own channel and not a value near sky's and car's."""
    from aegis.envs.classes import CAR, CLASS_GROUPS, NUM_CLASSES, PEDESTRIAN, ROAD, SKY
    from aegis.models.policy import _side_by_side

    px = torch.full((1, 6, 45, 80), ROAD, dtype=torch.uint8)  # 2 frames × 3 cameras
    px[0, 4, 10, 20] = PEDESTRIAN  # frame 1, camera 1
    px[0, 5, 30, 5] = CAR  # frame 1, camera 2
    px[0, 0, 0, 0] = SKY  # frame 0, camera 0
    ids, _ = _side_by_side(px, 2, 3)
    assert ids.shape == (1, 2, 45, 240)
    assert ids[0, 1, 10, 80 + 20] == PEDESTRIAN / (NUM_CLASSES - 1)
    assert ids[0, 1, 30, 160 + 5] == CAR / (NUM_CLASSES - 1)

    groups = list(CLASS_GROUPS)
    enc = PPOTrunk(n_cameras=3, frames=2, class_groups=list(CLASS_GROUPS.values())).encoder
    x, _ = _side_by_side(px, 2, 3, enc.class_table)
    k = len(groups)
    assert x.shape == (1, 2 * k, 45, 240) and set(x.unique().tolist()) == {0.0, 1.0}
    person = x[0, k + groups.index("person")]  # frame 1's person channel
    assert person.sum() == 1 and person[10, 80 + 20] == 1
    assert x[0, k + groups.index("vehicle"), 30, 160 + 5] == 1
    assert x[0, :k, 0, 0].sum() == 0  # sky: no group
    assert x[0, groups.index("drivable")].sum() == 45 * 240 - 1
    assert enc.conv[0].in_channels == 2 * k
    feat, att = PPOTrunk(n_cameras=3, frames=2, class_groups=list(CLASS_GROUPS.values()))(px)
    assert feat.shape == (1, 56 * 7 * 12) and att.shape == (1, 7, 56)
    with pytest.raises(ValueError, match="at least one group"):
        PPOTrunk(n_cameras=3, class_groups=[])

    # in the plane: two channels a frame; groups on the unit circle, pairwise apart; sky at 0
    plane = PPOTrunk(
        n_cameras=3, frames=2, class_groups=list(CLASS_GROUPS.values()), groups_in_plane=True
    ).encoder
    x, _ = _side_by_side(px, 2, 3, plane.class_table)
    assert x.shape == (1, 4, 45, 240) and plane.conv[0].in_channels == 4
    points = {name: plane.class_table[ids[0]] for name, ids in CLASS_GROUPS.items()}
    assert all(torch.linalg.norm(p).item() == pytest.approx(1.0) for p in points.values())
    gap = min(
        torch.linalg.norm(points[a] - points[b]).item() for a in points for b in points if a < b
    )
    assert gap == pytest.approx(2 * math.sin(math.pi / k))
    assert torch.equal(x[0, 2:, 10, 80 + 20], points["person"])  # frame 1, camera 1
    assert torch.equal(x[0, 2:, 30, 160 + 5], points["vehicle"])
    assert torch.equal(x[0, :2, 0, 0], torch.zeros(2))  # sky: the origin
    with pytest.raises(ValueError, match="groups_in_plane needs class_groups"):
        PPOTrunk(n_cameras=3, groups_in_plane=True)
