"""TD3 with attention guidance and TTC regression (paper Eq. 5 on top of TorchRL's TD3Loss)."""

from __future__ import annotations

import torch
from tensordict import TensorDict, TensorDictBase
from torchrl.envs.utils import step_mdp
from torchrl.objectives import TD3Loss
from torchrl.objectives.utils import distance_loss

from aegis.losses.guidance import AttentionGuidanceLoss, TTCLoss


class GuidedTD3Loss(TD3Loss):
    """:class:`~torchrl.objectives.TD3Loss` + ``loss_attention`` + ``loss_ttc``.

    ``TD3Loss.actor_loss`` runs the actor on a local selection of the tensordict and drops
    its extra outputs; this class overrides it so the machine attention and the TTC
    prediction come from the *same* functional actor call as the action (so the guidance
    gradients reach exactly the parameters the policy loss trains).

    *Twin heads.* TorchRL's TD3 keeps two independent critics (``num_qvalue_nets=2``, run
    under ``vmap``). With ``twin_heads=True`` the critic is one network whose
    ``state_action_value`` has two columns (``TwinQValueNet``: one shared encoder, two Q
    heads — the authors' critic), so each critic pass runs the encoder once. The TD3 math is
    unchanged: target ``r + γ(1−d)·min(Q1', Q2')(s', clip(π'(s') + ε))``, critic loss the
    sum of both heads' squared errors, actor loss ``−Q1(s, π(s))``.

    Args:
        actor_network: deterministic actor writing ``action``, ``ttc_pred`` and
            ``machine_attention``.
        qvalue_network: Q network (two output columns with ``twin_heads``).
        guidance: the attention term (``None`` = Vanilla).
        ttc: the TTC term (``None`` = off).
        twin_heads: the critic carries both twins as output columns.
        preact_l2: weight of ``loss_preact = mean(action_preact²)`` on the actor — keeps its
            tanh out of saturation (a saturated tanh passes no critic gradient, so an actor
            pushed to full brake by Adam's sign-like steps never comes back); 0 = off.
        demo_bc: weight of ``loss_demo``, behaviour cloning on the demonstrations in the
            sample (``demo`` True; label ``expert_action``) where the critic rates the
            demonstrated action above the actor's (the Q-filter of Nair et al. 2018,
            "Overcoming exploration in RL with demonstrations"). Scaled by the batch's
            mean |Q| as in TD3+BC (Fujimoto & Gu 2021), so the weight is free of the reward
            scale: ``demo_bc · mean|Q| · Σ_demo,filtered (π(s) − a_demo)² / B``; 0 = off.
        demo_q_filter: apply the Q-filter (else every demonstration in the sample counts).
        demo_all: label every transition with the scripted driver's action on the learner's
            own state (``expert_action``), not only the warm-up ones — DAgger-style
            (Ross et al. 2011) imitation beside the RL objective; a different method class.
        **kwargs: :class:`TD3Loss` keyword arguments.
    """

    def __init__(
        self,
        actor_network,
        qvalue_network,
        *,
        guidance: AttentionGuidanceLoss | None,
        ttc: TTCLoss | None,
        twin_heads: bool = False,
        preact_l2: float = 0.0,
        demo_bc: float = 0.0,
        demo_q_filter: bool = True,
        demo_all: bool = False,
        **kwargs,
    ) -> None:
        if preact_l2 < 0:
            raise ValueError(f"preact_l2 must be >= 0, got {preact_l2!r}")
        if demo_bc < 0:
            raise ValueError(f"demo_bc must be >= 0, got {demo_bc!r}")
        if twin_heads:
            if kwargs.setdefault("num_qvalue_nets", 1) != 1:
                raise ValueError(
                    f"twin_heads needs num_qvalue_nets=1, got {kwargs['num_qvalue_nets']!r}"
                )
        super().__init__(actor_network, qvalue_network, **kwargs)
        self.twin_heads = twin_heads
        self.preact_l2 = float(preact_l2)
        self.demo_bc = float(demo_bc)
        self.demo_q_filter = bool(demo_q_filter)
        self.demo_all = bool(demo_all)
        self.guidance = guidance
        self.ttc = ttc

    def _q(self, td: TensorDictBase, params: TensorDictBase) -> torch.Tensor:
        """Critic values ``(..., n_twins)`` of ``td`` under ``params`` (first net's copy)."""
        td = td.select(*self.qvalue_network.in_keys, strict=False)
        with params[0].to_module(self.qvalue_network, preserve_module_state=False):
            return self.qvalue_network(td).get(self.tensor_keys.state_action_value)

    def _q_actions(
        self, td: TensorDictBase, actions: torch.Tensor, params: TensorDictBase
    ) -> torch.Tensor:
        """Critic values ``(K, ..., n_twins)`` of ``K`` actions ``(K, ..., 1)`` in each state
        of ``td``: the critic's ``values`` runs its encoder once for all K (the actor step
        rates π(s) and the demonstrated action; the diagnostics rate a grid of actions)."""
        obs = td.get(self.qvalue_network.in_keys[0])
        with params[0].to_module(self.qvalue_network, preserve_module_state=False):
            return self.qvalue_network.module.values(obs, actions)

    @property
    def _critic_obs_keys(self) -> list:
        """What the critic reads besides the action (``pixels``, or an asymmetric critic's
        ``state``)."""
        return [k for k in self.qvalue_network.in_keys if k != self.tensor_keys.action]

    def value_loss(self, tensordict: TensorDictBase) -> tuple[torch.Tensor, dict]:
        if not self.twin_heads:
            return super().value_loss(tensordict)
        weights = self._maybe_get_priority_weight(tensordict)
        tensordict = tensordict.clone(False)
        act = tensordict.get(self.tensor_keys.action)
        noise = (torch.randn_like(act) * self.policy_noise).clamp(-self.noise_clip, self.noise_clip)
        with torch.no_grad():
            nxt = step_mdp(tensordict).select(
                *self.actor_network.in_keys, *self._critic_obs_keys, strict=False
            )
            with self.target_actor_network_params.to_module(
                self.actor_network, preserve_module_state=False
            ):
                nxt = self.actor_network(nxt)
            nxt.set(
                self.tensor_keys.action,
                (nxt.get(self.tensor_keys.action) + noise).clamp(self.min_action, self.max_action),
            )
            next_q = self._q(nxt, self.target_qvalue_network_params).min(-1, keepdim=True)[0]
        tensordict.set(("next", self.tensor_keys.state_action_value), next_q)
        q = self._q(tensordict, self.qvalue_network_params)  # (B, 2)
        target = self.value_estimator.value_estimate(tensordict)  # (B, 1)
        per_sample = distance_loss(q, target.expand_as(q), loss_function=self.loss_function)
        loss_qval = self._reduce_loss(per_sample.sum(-1), tensordict=tensordict, weights=weights)
        meta = {
            "td_error": (q - target).pow(2).detach().movedim(-1, 0),
            "next_state_value": next_q.squeeze(-1).detach(),
            "pred_value": q.detach().movedim(-1, 0),
            "target_value": target.squeeze(-1).detach(),
        }
        return loss_qval, meta

    @property
    def aux_active(self) -> bool:
        return (self.guidance is not None and self.guidance.active) or (
            self.ttc is not None and self.ttc.beta > 0
        )

    def actor_terms(self, tensordict: TensorDictBase) -> TensorDict:
        """``loss_actor``, ``loss_demo``, ``loss_attention``, ``loss_ttc`` (+ detached
        diagnostics); the actor's objective is their sum (:meth:`actor_loss`)."""
        keys = list(self.actor_network.in_keys)
        extra = []
        if self.guidance is not None and self.guidance.active:
            extra.append(self.guidance.tensor_keys.human_attention)
        if self.ttc is not None and self.ttc.beta > 0:
            extra.append(self.ttc.tensor_keys.ttc)
        td = tensordict.select(*keys, *extra, *self._critic_obs_keys, strict=False)
        with self.actor_network_params.to_module(self.actor_network, preserve_module_state=False):
            td = self.actor_network(td)
        # TD3's actor maximises Q1 only: run just the first critic (or head) on π(s)
        demo = self._demo_active(tensordict)
        if not demo:
            q1 = self._q(td, self._cached_detach_qvalue_network_params)[..., 0]
        else:  # Q1 of π(s) and of the demonstrated action, one critic encoder pass
            acts = torch.stack([td.get(self.tensor_keys.action), tensordict.get("expert_action")])
            q1, q_demo = self._q_actions(td, acts, self._cached_detach_qvalue_network_params)[
                ..., 0
            ].unbind(0)
        loss_actor = self._reduce_loss(
            -q1, tensordict=tensordict, weights=self._maybe_get_priority_weight(tensordict)
        )
        zero = torch.zeros((), device=loss_actor.device)
        out = {"loss_actor": loss_actor, "state_action_value_actor": q1.detach().mean()}
        pre = td.get("action_preact", None)
        if self.preact_l2 > 0 and pre is not None:
            loss_actor = loss_actor + self.preact_l2 * pre.pow(2).mean()
            out["loss_actor"] = loss_actor
        if pre is not None:
            out["action_saturated"] = (pre.detach().abs() > 3.0).float().mean()
        if demo:
            out.update(self._demo_terms(tensordict, td, q1, q_demo))
        else:
            out.update(loss_demo=zero.clone())
        if self.guidance is not None:
            out.update(self.guidance(td).to_dict())
        else:
            out.update(loss_attention=zero, kl_attention=zero.clone())
        if self.ttc is not None:
            out.update(self.ttc(td).to_dict())
        else:
            out.update(loss_ttc=zero.clone(), mse_ttc=zero.clone())
        return TensorDict(out, [])

    def _demo_active(self, tensordict: TensorDictBase) -> bool:
        """Whether the demonstration term runs on this sample (weight > 0, demo flags in it)."""
        return self.demo_bc > 0 and "demo" in tensordict.keys()

    def _demo_terms(self, tensordict, td, q1, q_demo) -> dict[str, torch.Tensor]:
        keep = tensordict.get("demo").reshape(q1.shape)
        if self.demo_all:  # every transition carries the scripted driver's label
            keep = torch.ones_like(keep)
        if self.demo_q_filter:
            keep = keep & (q_demo.detach() > q1.detach())
        err = (td.get(self.tensor_keys.action) - tensordict.get("expert_action")).pow(2).sum(-1)
        scale = q1.detach().abs().mean()
        return {
            "loss_demo": self.demo_bc * scale * (err * keep).mean(),
            "demo_filtered": keep.float().mean().detach(),
            "demo_mse": (err * keep).sum().detach() / keep.sum().clamp_min(1),
        }

    def actor_loss(self, tensordict: TensorDictBase) -> tuple[torch.Tensor, dict]:
        """The actor's whole objective ``L_π + L_demo + α·L_kl + β·L_mse`` and detached parts."""
        t = self.actor_terms(tensordict)
        total = sum(v for k, v in t.items() if k.startswith("loss_"))
        return total, {k: v.detach() for k, v in t.items()}

    def forward(self, tensordict: TensorDictBase) -> TensorDictBase:
        loss_qvalue, meta_v = self.value_loss(tensordict)
        t = self.actor_terms(tensordict)
        out = {k: v for k, v in t.items()}
        out["loss_qvalue"] = loss_qvalue
        out.update({k: v.detach().mean() for k, v in meta_v.items() if isinstance(v, torch.Tensor)})
        return TensorDict(out, [])
