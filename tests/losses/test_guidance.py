"""Loss modules: values by hand, directions, the 500-update switch-off, keys, gradients."""

from __future__ import annotations

import copy
import io
import math

import pytest
import torch
from tensordict import TensorDict
from torchrl.data import Bounded

from aegis.build import make_td3_loss, make_td3_modules
from aegis.losses import (
    AttentionGuidanceLoss,
    CAMTarget,
    TTCLoss,
    attention_kl,
    to_distribution,
)


def _td(human, machine):
    return TensorDict({"human_attention": human, "machine_attention": machine}, [human.shape[0]])


def test_kl_by_hand_on_tiny_maps():
    human = torch.tensor([[[1.0, 3.0]]])  # → p = [0.25, 0.75]
    machine = torch.tensor([[[0.5, 0.5]]])  # → q = [0.5, 0.5]
    p, q = [0.25, 0.75], [0.5, 0.5]
    fwd = sum(pi * math.log(pi / qi) for pi, qi in zip(p, q, strict=True))
    rev = sum(qi * math.log(qi / pi) for pi, qi in zip(p, q, strict=True))
    assert attention_kl(human, machine).item() == pytest.approx(fwd, rel=1e-5)
    assert attention_kl(human, machine, "machine_human").item() == pytest.approx(rev, rel=1e-5)
    assert fwd != pytest.approx(rev)


def test_kl_zero_for_equal_maps_and_positive_otherwise():
    m = torch.rand(4, 7, 16)
    assert torch.allclose(attention_kl(m, m), torch.zeros(4), atol=1e-6)
    assert (attention_kl(torch.rand(4, 7, 16), m) > 0).all()


def test_maps_resampled_to_the_machine_grid():
    human = torch.zeros(1, 72, 128)
    human[0, :36, :64] = 1.0  # top-left quadrant
    p = to_distribution(human, (2, 2))
    assert torch.allclose(p, torch.tensor([[1.0, 0.0, 0.0, 0.0]]), atol=1e-6)


def test_guidance_value_is_alpha_times_kl():
    loss = AttentionGuidanceLoss(alpha=0.05, active_updates=3)
    h, m = torch.rand(2, 72, 128), torch.rand(2, 7, 16)
    out = loss(_td(h, m))
    assert out["loss_attention"].item() == pytest.approx(
        0.05 * attention_kl(h, m).mean().item(), rel=1e-5
    )
    assert not out["kl_attention"].requires_grad


def test_switch_off_after_window_and_no_graph():
    loss = AttentionGuidanceLoss(alpha=0.05, active_updates=2)
    m = torch.rand(2, 7, 16, requires_grad=True)
    td = _td(torch.rand(2, 72, 128), m)
    assert loss(td)["loss_attention"].requires_grad
    loss.step()
    loss.step()
    out = loss(td)
    assert out["loss_attention"].item() == 0.0
    assert not out["loss_attention"].requires_grad
    assert out["loss_attention"].grad_fn is None


def test_counter_survives_save_and_load():
    a = AttentionGuidanceLoss(alpha=0.05, active_updates=500)
    for _ in range(499):
        a.step()
    buf = io.BytesIO()
    torch.save(a.state_dict(), buf)
    buf.seek(0)
    b = AttentionGuidanceLoss(alpha=0.05, active_updates=500)
    b.load_state_dict(torch.load(buf, weights_only=True))
    assert int(b.updates) == 499 and b.active
    b.step()
    assert not b.active


def test_unknown_keys_and_set_keys():
    loss = AttentionGuidanceLoss()
    with pytest.raises(ValueError, match="not an accepted tensordict key"):
        loss.set_keys(attention="foo")
    loss.set_keys(human_attention="cam_map")
    td = TensorDict(
        {"cam_map": torch.rand(1, 7, 16), "machine_attention": torch.rand(1, 7, 16)}, [1]
    )
    assert loss(td)["loss_attention"] > 0
    t = TTCLoss(beta=0.1)
    t.set_keys(ttc="ttc_true")
    td = TensorDict({"ttc_pred": torch.ones(3, 1), "ttc_true": torch.zeros(3, 1)}, [3])
    assert t(td)["loss_ttc"].item() == pytest.approx(0.1)


def test_bad_hyperparameters_raise():
    with pytest.raises(ValueError, match="alpha"):
        AttentionGuidanceLoss(alpha=-1.0)
    with pytest.raises(ValueError, match="direction"):
        AttentionGuidanceLoss(direction="both")
    with pytest.raises(ValueError, match="beta"):
        TTCLoss(beta=-0.1)


def test_ttc_mse_by_hand_and_zero_weight():
    td = TensorDict(
        {"ttc_pred": torch.tensor([[1.0], [3.0]]), "ttc": torch.tensor([[2.0], [5.0]])}, [2]
    )
    assert TTCLoss(beta=0.1)(td)["loss_ttc"].item() == pytest.approx(0.1 * (1 + 4) / 2)
    off = TTCLoss(beta=0.0)(td)["loss_ttc"]
    assert off.item() == 0.0 and off.grad_fn is None


def _td3_cfg() -> dict:
    """The TD3 defaults (the paper's networks: pixel critics, two of them), small and with
    a 2-update guidance window."""
    from aegis.config import TD3_DEFAULTS

    cfg = copy.deepcopy(TD3_DEFAULTS)
    cfg["network"].update(hidden=64, critic="pixels", shared_critic_encoder=False)
    cfg["collector"]["init_random_frames"] = 0
    cfg["exploration"]["annealing_frames"] = 100
    cfg["loss"].update(guidance_updates=2, preact_l2=0.0)
    return cfg


CFG = _td3_cfg()


def _ppo_cfg(**loss) -> dict:
    """The PPO defaults (pixel value on a shared trunk), small, with ``loss`` overrides."""
    from aegis.config import PPO_DEFAULTS

    cfg = copy.deepcopy(PPO_DEFAULTS)
    cfg["env"]["scenario"] = "left_turn"
    cfg["env"]["case"] = None
    cfg["network"].update(hidden=64, critic="pixels")
    cfg["loss"].update(guidance_updates=2, **loss)
    return cfg


def _batch(b=4):
    return TensorDict(
        {
            "pixels": torch.randint(0, 28, (b, 3, 45, 80), dtype=torch.uint8),
            "action": torch.rand(b, 1) * 2 - 1,
            "ttc": torch.rand(b, 1) * 5,
            "human_attention": torch.rand(b, 72, 128),
            "next": {
                "pixels": torch.randint(0, 28, (b, 3, 45, 80), dtype=torch.uint8),
                "reward": torch.randn(b, 1),
                "done": torch.zeros(b, 1, dtype=torch.bool),
                "terminated": torch.zeros(b, 1, dtype=torch.bool),
            },
        },
        [b],
    )


def test_guided_td3_output_keys_and_gradient_window():
    spec = Bounded(-1.0, 1.0, (1,))
    actor, critic, _ = make_td3_modules(CFG, spec)
    loss = make_td3_loss(CFG, actor, critic, spec)
    out = loss(_batch())
    assert {"loss_actor", "loss_qvalue", "loss_attention", "loss_ttc"} <= set(out.keys())
    for k in out.keys():
        if not k.startswith("loss_"):
            assert not out[k].requires_grad, k
    # the guidance gradient reaches the attention's query/key parameters while the window is open
    td = _batch()
    params = loss.actor_network_params.flatten_keys(".")
    qk = [params[k] for k in params.keys() if ".qkv." in f".{k}."]
    assert qk
    terms = loss.actor_terms(td)
    grads = torch.autograd.grad(terms["loss_attention"], qk, allow_unused=True)
    assert all(g is not None and g.abs().sum() > 0 for g in grads)
    loss.guidance.step()
    loss.guidance.step()
    terms = loss.actor_terms(td)
    assert terms["loss_attention"].item() == 0.0 and not terms["loss_attention"].requires_grad
    total, meta = loss.actor_loss(td)
    assert total.requires_grad and "loss_ttc" in meta


def test_vanilla_td3_has_zero_attention_term():
    cfg = {**CFG, "method": "vanilla"}
    spec = Bounded(-1.0, 1.0, (1,))
    actor, critic, _ = make_td3_modules(cfg, spec)
    loss = make_td3_loss(cfg, actor, critic, spec)
    assert loss.guidance is None
    out = loss(_batch())
    assert out["loss_attention"].item() == 0.0


def test_guided_actor_loss_equals_torchrl_td3_actor_loss():
    from torchrl.objectives import TD3Loss

    torch.manual_seed(0)
    spec = Bounded(-1.0, 1.0, (1,))
    cfg = _twin_cfg(False)  # TorchRL's own layout: two critics under vmap
    actor, critic, _ = make_td3_modules(cfg, spec)
    loss = make_td3_loss(cfg, actor, critic, spec)
    td = _batch()
    ours = loss.actor_terms(td)["loss_actor"]
    theirs, _ = TD3Loss.actor_loss(loss, td)
    torch.testing.assert_close(ours, theirs)


def _twin_cfg(shared: bool) -> dict:
    return {**CFG, "network": {**CFG["network"], "shared_critic_encoder": shared}}


def _twin_loss(shared: bool = True):
    """Actor, critic and guided TD3 loss (seeded) with or without the shared twin encoder."""
    torch.manual_seed(0)
    cfg = _twin_cfg(shared)
    spec = Bounded(-1.0, 1.0, (1,))
    actor, critic, _ = make_td3_modules(cfg, spec)
    return actor, critic, make_td3_loss(cfg, actor, critic, spec)


def test_twin_head_critic_value_loss_by_hand():
    """One encoder, two heads: target r + γ·min(Q1', Q2')(s', π'(s')+ε), loss Σ_heads MSE."""
    actor, critic, loss = _twin_loss()
    assert loss.twin_heads and loss.num_qvalue_nets == 1
    td = _batch()
    td["next", "done"][0] = True
    td["next", "terminated"][0] = True
    torch.manual_seed(1)
    lq, meta = loss.value_loss(td)
    torch.manual_seed(1)
    noise = (torch.randn_like(td["action"]) * 0.2).clamp(-0.5, 0.5)
    # the loss owns (re-initialised) functional copies of the critic's parameters
    with torch.no_grad():
        with loss.target_actor_network_params.to_module(actor):
            a_next = (actor.module(td["next", "pixels"])[0] + noise).clamp(-1, 1)
        with loss.target_qvalue_network_params[0].to_module(critic):
            q_next = critic.module(td["next", "pixels"], a_next).min(-1, keepdim=True)[0]
        not_done = (~td["next", "terminated"]).float()
        target = td["next", "reward"] + CFG["loss"]["gamma"] * not_done * q_next
    with loss.qvalue_network_params[0].to_module(critic):
        q = critic.module(td["pixels"], td["action"])
    expected = ((q - target) ** 2).sum(-1).mean()
    torch.testing.assert_close(lq, expected)
    assert meta["pred_value"].shape == (2, 4)
    # gradients reach the shared encoder and both heads
    params = [p for p in loss.qvalue_network_params.values(True, True) if p.requires_grad]
    grads = torch.autograd.grad(lq, params)
    assert all(g.abs().sum() > 0 for g in grads)


def test_twin_head_actor_loss_is_minus_q1():
    actor, critic, loss = _twin_loss()
    td = _batch()
    ours = loss.actor_terms(td)["loss_actor"]
    with torch.no_grad():
        with loss.actor_network_params.to_module(actor):
            a = actor.module(td["pixels"])[0]
        with loss.qvalue_network_params[0].to_module(critic):
            q = critic.module(td["pixels"], a)
    torch.testing.assert_close(ours, -q[:, 0].mean())
    assert not torch.allclose(ours, -q[:, 1].mean())


def test_twin_heads_reject_two_nets():
    spec = Bounded(-1.0, 1.0, (1,))
    actor, critic, _ = make_td3_modules(_twin_cfg(True), spec)
    from aegis.losses import GuidedTD3Loss

    with pytest.raises(ValueError, match="num_qvalue_nets=1"):
        GuidedTD3Loss(
            actor,
            critic,
            guidance=None,
            ttc=None,
            twin_heads=True,
            num_qvalue_nets=2,
            action_spec=spec,
        )


def _demo_loss(weight: float):
    spec = Bounded(-1.0, 1.0, (1,))
    cfg = {**CFG, "method": "vanilla", "loss": {**CFG["loss"], "demo_bc": weight}}
    actor, critic, _ = make_td3_modules(cfg, spec)
    return make_td3_loss(cfg, actor, critic, spec)


def test_demo_bc_by_hand_q_filter_and_gradients():
    torch.manual_seed(0)
    loss = _demo_loss(0.4)
    td = _batch(8)
    td["expert_action"] = torch.rand(8, 1) * 2 - 1
    td["demo"] = torch.tensor([True, False] * 4).reshape(8, 1)
    terms = loss.actor_terms(td)
    # by hand: Q1 of the actor's action and of the demonstrated one, the filter, the scale
    with torch.no_grad():
        pi = loss.actor_network(td.select("pixels"))["action"]
        q_pi = loss._q(td.select("pixels").set("action", pi), loss.qvalue_network_params)[:, 0]
        q_demo = loss._q(
            td.select("pixels", "expert_action").rename_key_("expert_action", "action"),
            loss.qvalue_network_params,
        )[:, 0]
    keep = td["demo"][:, 0] & (q_demo > q_pi)
    err = (pi - td["expert_action"]).pow(2)[:, 0]
    want = 0.4 * q_pi.abs().mean() * (err * keep).mean()
    torch.testing.assert_close(terms["loss_demo"], want)
    assert terms["demo_filtered"].item() == pytest.approx(float(keep.float().mean()))
    # the term trains the actor only: the critic's weights get no gradient from it
    if keep.any():
        actor_p = [p for p in loss.actor_network_params.values(True, True) if p.requires_grad]
        assert any(
            g is not None and g.abs().sum() > 0
            for g in torch.autograd.grad(
                terms["loss_demo"], actor_p, retain_graph=True, allow_unused=True
            )
        )
        critic_p = [p for p in loss.qvalue_network_params.values(True, True) if p.requires_grad]
        assert all(
            g is None for g in torch.autograd.grad(terms["loss_demo"], critic_p, allow_unused=True)
        )
    # no demonstration in the sample, or the term off: zero
    td["demo"] = torch.zeros(8, 1, dtype=torch.bool)
    assert loss.actor_terms(td)["loss_demo"].item() == 0.0
    off = _demo_loss(0.0).actor_terms(td)["loss_demo"]
    assert off.item() == 0.0 and not off.requires_grad
    with pytest.raises(ValueError, match="demo_bc"):
        _demo_loss(-1.0)


def test_q_action_spread_by_hand():
    from aegis.trainers.td3 import q_action_spread

    torch.manual_seed(0)
    loss = _demo_loss(0.0)
    td = _batch(6)
    with torch.no_grad():
        qs = torch.stack(
            [
                loss._q(
                    td.select("pixels").set("action", torch.full((6, 1), v)),
                    loss.qvalue_network_params,
                )[:, 0]
                for v in (-1.0, 0.0, 1.0)
            ]
        )
    want = float((qs.max(0).values - qs.min(0).values).mean())
    assert q_action_spread(loss, td) == pytest.approx(want, rel=1e-5) and want > 0


def test_demo_all_labels_every_transition():
    torch.manual_seed(0)
    loss = _demo_loss(0.4)
    loss.demo_q_filter, loss.demo_all = False, True
    td = _batch(8)
    td["expert_action"] = torch.rand(8, 1) * 2 - 1
    td["demo"] = torch.zeros(8, 1, dtype=torch.bool)  # no warm-up transition in the sample
    terms = loss.actor_terms(td)
    assert terms["demo_filtered"].item() == 1.0 and terms["loss_demo"].item() > 0


def test_cam_target_is_grad_cam_of_the_actor_encoder():
    cfg = {**CFG, "method": "cam", "algo": "td3"}
    spec = Bounded(-1.0, 1.0, (1,))
    actor, critic, _ = make_td3_modules(cfg, spec)
    loss = make_td3_loss(cfg, actor, critic, spec)
    source = loss.guidance.source
    assert isinstance(source, CAMTarget)
    td = _batch(3).exclude("human_attention")  # CAM needs no attached map
    terms = loss.actor_terms(td)
    assert terms["loss_attention"].requires_grad
    # by hand: features of the last conv, weights = spatial mean of ∂ preact / ∂ features
    enc = actor.module.encoder
    feats = []
    h = enc.conv.register_forward_hook(lambda m, i, o: feats.append(o))
    out = actor(td.select("pixels").clone())
    h.remove()
    pre = out["action_preact"]
    (g,) = torch.autograd.grad((pre.detach().sign() * pre).sum(), feats[0], retain_graph=True)
    want = torch.relu((g.mean((-2, -1), keepdim=True) * feats[0]).sum(1))
    got = source(out)
    assert got.shape == (3, *enc.grid) and not got.requires_grad
    torch.testing.assert_close(got, want.detach())
    assert (got.flatten(1).sum(1) > 0).any()  # at least one sample has a target to follow
    # each sample's map explains its own action only (no mixing across the batch)
    (g1,) = torch.autograd.grad(out["action_preact"][1].sum(), feats[0], retain_graph=True)
    assert g1[0].abs().sum() == 0 and g1[1].abs().sum() > 0


def test_cam_method_runs_for_ppo():
    from aegis.build import make_ppo_loss, make_ppo_modules

    cfg = {**_ppo_cfg(), "method": "cam"}
    actor, critic = make_ppo_modules(cfg, Bounded(-1.0, 1.0, (1,)))
    loss = make_ppo_loss(cfg, actor, critic)
    assert isinstance(loss.guidance.source, CAMTarget) and loss.guidance.source.out_key == "loc"


def _ppo_demo_cfg(weight: float, form: str = "mean") -> dict:
    cfg = _ppo_cfg(alpha=0.0, beta=0.0, demo_bc=weight, demo_form=form)
    return {**cfg, "method": "vanilla"}


def _ppo_demo_loss(weight: float, form: str = "mean"):
    from aegis.build import make_gae, make_ppo_loss, make_ppo_modules

    cfg = _ppo_demo_cfg(weight, form)
    actor, critic = make_ppo_modules(cfg, Bounded(-1.0, 1.0, (1,)))
    loss = make_ppo_loss(cfg, actor, critic)
    loss.gae = make_gae(cfg, critic)  # kept beside the loss for the tests' batches
    return actor, critic, loss


def _ppo_batch(actor, loss, b=6):
    td = _batch(b)
    td.set("expert_action", torch.rand(b, 1) * 2 - 1)
    with torch.no_grad():
        actor(td)  # action + its log-probability, as the collector writes them
        loss.gae(td)
    return td


def test_ppo_demo_term_by_hand_and_gradients():
    from torchrl.envs.utils import ExplorationType, set_exploration_type

    torch.manual_seed(0)
    actor, _, loss = _ppo_demo_loss(2.0)
    td = _ppo_batch(actor, loss)
    out = loss(td)
    with torch.no_grad(), set_exploration_type(ExplorationType.DETERMINISTIC):
        mu = actor(td.select("pixels").clone())["action"]
    want = 2.0 * (mu - td["expert_action"]).pow(2).sum(-1).mean()
    assert torch.allclose(out["loss_demo"], want, atol=1e-6)
    assert torch.allclose(out["demo_mse"], want / 2, atol=1e-6)
    # the term trains the policy (head and shared trunk), never the value head
    loss.zero_grad()
    out["loss_demo"].backward()
    heads = dict(loss.named_parameters())
    pol = [p for k, p in heads.items() if "actor" in k and p.grad is not None]
    assert pol and any(p.grad.abs().sum() > 0 for p in pol)
    val = [p for k, p in heads.items() if "critic" in k and "module.1" in k]
    assert all(p.grad is None or p.grad.abs().sum() == 0 for p in val)


def test_ppo_demo_term_on_aggregated_states():
    """A nested ``demo`` tensordict (DAgger's aggregated states): the term is computed on its
    states and labels, not on the minibatch's own."""
    from torchrl.envs.utils import ExplorationType, set_exploration_type

    torch.manual_seed(0)
    actor, _, loss = _ppo_demo_loss(2.0)
    td = _ppo_batch(actor, loss)
    demo = _batch(6).select("pixels")
    demo.set("expert_action", torch.rand(6, 1) * 2 - 1)
    td.set("demo", demo)
    out = loss(td)
    with torch.no_grad(), set_exploration_type(ExplorationType.DETERMINISTIC):
        mu = actor(demo.select("pixels").clone())["action"]
        own = actor(td.select("pixels").clone())["action"]
    want = (mu - demo["expert_action"]).pow(2).sum(-1).mean()
    assert torch.allclose(out["demo_mse"], want, atol=1e-6)
    assert not torch.allclose(want, (own - td["expert_action"]).pow(2).sum(-1).mean())
    # the PPO terms are those of the minibatch alone
    plain = loss(td.exclude("demo"))
    torch.testing.assert_close(out["loss_objective"], plain["loss_objective"])
    out["loss_demo"].backward()
    assert any(p.grad is not None and p.grad.abs().sum() > 0 for p in loss.parameters())


def test_ppo_demo_brake_weight_is_a_weighted_mean_over_hard_brakes():
    from torchrl.envs.utils import ExplorationType, set_exploration_type

    torch.manual_seed(0)
    actor, _, loss = _ppo_demo_loss(1.0)
    loss.demo_brake_weight = 4.0
    demo = _batch(6).select("pixels")
    expert = torch.tensor([[-1.0], [-0.9], [0.3], [0.0], [-0.2], [0.8]])  # 2 hard brakes
    demo.set("expert_action", expert)
    term, mse = loss.imitation(demo)
    with torch.no_grad(), set_exploration_type(ExplorationType.DETERMINISTIC):
        se = (actor(demo.select("pixels").clone())["action"] - expert).pow(2).sum(-1)
    w = torch.tensor([4.0, 4.0, 1.0, 1.0, 1.0, 1.0])
    torch.testing.assert_close(term, (w * se).sum() / w.sum())
    torch.testing.assert_close(mse, se.mean())  # the diagnostic stays the plain mean
    with pytest.raises(ValueError, match="demo_brake_weight"):
        cfg = _ppo_demo_cfg(1.0)
        cfg["loss"]["demo_brake_weight"] = 0.0
        from aegis.build import make_ppo_loss, make_ppo_modules

        make_ppo_loss(cfg, *make_ppo_modules(cfg, Bounded(-1.0, 1.0, (1,))))


def test_ppo_demo_term_off_and_missing_labels():
    torch.manual_seed(0)
    actor, _, loss = _ppo_demo_loss(0.0)
    td = _ppo_batch(actor, loss)
    out = loss(td.exclude("expert_action"))
    assert out["loss_demo"] == 0
    actor, _, loss = _ppo_demo_loss(1.0)
    td = _ppo_batch(actor, loss)
    with pytest.raises(KeyError, match="expert_action"):
        loss(td.exclude("expert_action"))
    with pytest.raises(ValueError, match="demo_bc"):
        _ppo_demo_loss(-1.0)


def test_ppo_loss_runs_the_shared_trunk_once_and_matches_the_full_value_operator():
    torch.manual_seed(0)
    actor, critic, loss = _ppo_demo_loss(1.0)
    td = _ppo_batch(actor, loss)
    trunk = actor.module[0]
    calls = []
    hook = trunk.register_forward_hook(lambda *a: calls.append(1))
    out = loss(td.exclude("features"))  # whatever the collector left there is not read
    hook.remove()
    assert len(calls) == 1
    # the value term is the one the whole value operator (trunk + head) gives
    with torch.no_grad():
        v = critic(td.select("pixels").clone())["state_value"]
    want = 0.5 * torch.nn.functional.smooth_l1_loss(v, td["value_target"])  # TorchRL's default
    assert torch.allclose(out["loss_critic"], want, rtol=1e-5)


def test_gae_sees_the_loss_parameters_after_a_step():
    """The GAE module runs the value operator's own parameters: they must be the tensors the
    optimiser steps through the loss (else advantages come from the initial network)."""
    torch.manual_seed(0)
    actor, critic, loss = _ppo_demo_loss(1.0)
    td = _ppo_batch(actor, loss)
    before = critic(td.select("pixels").clone())["state_value"].detach()
    opt = torch.optim.SGD(loss.parameters(), lr=0.5)
    out = loss(td)
    (out["loss_critic"] + out["loss_objective"] + out["loss_demo"]).backward()
    opt.step()
    after = critic(td.select("pixels").clone())["state_value"].detach()
    assert not torch.allclose(before, after)
    with torch.no_grad():
        again = loss(td.exclude("features"))
    want = 0.5 * torch.nn.functional.smooth_l1_loss(after, td["value_target"])
    assert torch.allclose(again["loss_critic"], want, rtol=1e-5)


def test_ppo_demo_term_as_negative_log_likelihood():
    torch.manual_seed(0)
    actor, _, loss = _ppo_demo_loss(0.5, form="nll")
    td = _ppo_batch(actor, loss)
    td["expert_action"][0] = 1.0  # at the bound: clipped, stays finite
    out = loss(td)
    with torch.no_grad():
        dist = actor.get_dist(td.select("pixels").clone())
        want = -0.5 * dist.log_prob(td["expert_action"].clamp(-0.999, 0.999)).mean()
    assert torch.isfinite(out["loss_demo"]) and torch.allclose(out["loss_demo"], want, atol=1e-5)
    # the spread is trained too: the gradient reaches the scale output
    loss.zero_grad()
    out["loss_demo"].backward()
    head = dict(loss.named_parameters())["actor_network_params.module.1.module.head.4.weight"]
    assert head.grad[1].abs().sum() > 0  # row 1 of the last layer is the scale's


def test_ppo_demo_term_on_a_sample_fits_the_mean_and_shrinks_the_spread():
    """demo_form="sample": the expected squared error of the sampled driver; its gradient
    lowers the policy's scale (a wide spread only adds error), and an unknown form is
    refused."""
    from torchrl.envs.utils import ExplorationType, set_exploration_type

    torch.manual_seed(0)
    actor, _, loss = _ppo_demo_loss(1.0, form="sample")
    td = _ppo_batch(actor, loss, b=64)
    torch.manual_seed(1)
    out = loss(td)
    with torch.no_grad(), set_exploration_type(ExplorationType.DETERMINISTIC):
        mu = actor(td.select("pixels").clone())["action"]
    assert torch.allclose(out["demo_mse"], (mu - td["expert_action"]).pow(2).sum(-1).mean())
    assert not torch.allclose(out["loss_demo"], out["demo_mse"])  # a sample, not the mean
    loss.zero_grad()
    out["loss_demo"].backward()
    head = dict(loss.named_parameters())["actor_network_params.module.1.module.head.4.bias"]
    assert head.grad[1] > 0  # gradient descent lowers the scale's pre-activation
    with pytest.raises(ValueError, match="demo_form"):
        _ppo_demo_loss(1.0, form="median")


def test_ppo_demo_weight_decays_to_zero_and_is_checkpointed():
    from aegis.build import make_gae, make_ppo_loss, make_ppo_modules

    torch.manual_seed(0)
    _, _, loss = _ppo_demo_loss(2.0)
    assert loss.demo_weight == 2.0  # demo_updates None: constant
    cfg = _ppo_demo_cfg(2.0)
    cfg["loss"]["demo_updates"] = 4
    actor, critic = make_ppo_modules(cfg, Bounded(-1.0, 1.0, (1,)))
    decaying = make_ppo_loss(cfg, actor, critic)
    decaying.gae = make_gae(cfg, critic)
    td = _ppo_batch(actor, decaying)
    weights = []
    for _ in range(5):
        out = decaying(td)
        weights.append(decaying.demo_weight)
        assert torch.allclose(out["loss_demo"], weights[-1] * out["demo_mse"], atol=1e-6)
        decaying.step()
    assert weights == [2.0, 1.5, 1.0, 0.5, 0.0]
    assert int(decaying.state_dict()["demo_updates_done"]) == 5
    with pytest.raises(ValueError, match="demo_updates"):
        make_ppo_loss({**cfg, "loss": {**cfg["loss"], "demo_updates": 0}}, actor, critic)
