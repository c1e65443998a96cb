"""Clipped PPO with attention guidance and TTC regression (on TorchRL's ClipPPOLoss)."""

from __future__ import annotations

import contextlib

import torch
from tensordict import TensorDictBase
from torchrl.objectives import ClipPPOLoss

from aegis.losses.guidance import AttentionGuidanceLoss, TTCLoss

DEMO_FORMS = ("mean", "sample", "nll")


class GuidedPPOLoss(ClipPPOLoss):
    """:class:`~torchrl.objectives.ClipPPOLoss` + ``loss_attention`` + ``loss_ttc`` +
    ``loss_demo``.

    One trunk pass per minibatch: the auxiliary terms read what the objective's own actor
    pass wrote (``machine_attention``, ``ttc_pred``, the distribution), kept by the
    :meth:`_get_cur_log_prob` hook TorchRL offers for this; and with a ``critic_network``
    that is only the value head (reading ``features``), the value term reads the features of
    that same pass. The advantages then come from a GAE module over the whole value
    operator, outside the loss (TorchRL's sota PPO layout; ``make_ppo_loss`` /
    ``make_gae``).

    Args:
        actor_network: probabilistic actor whose module also writes ``machine_attention`` and
            ``ttc_pred``.
        critic_network: value network; the value head alone (in key ``features``) when the
            policy and value share a trunk.
        guidance: the attention term (``None`` = Vanilla).
        ttc: the TTC term (``None`` = off).
        demo_bc: weight of ``loss_demo``: the squared distance between the policy's
            deterministic action (the distribution's ``deterministic_sample``, tanh of the
            mean) and ``expert_action``, the scripted driver's action on the same state,
            averaged over the minibatch. The collector's states are the learner's own, so this
            is DAgger-style imitation beside the PPO objective (the TD3 loss's ``demo_all``);
            0 = off (the paper's PPO).
        demo_form: what ``loss_demo`` measures against ``expert_action``:

            - ``"mean"``: the squared distance of the deterministic action (above);
            - ``"sample"``: the squared distance of a reparametrised sample of the policy
              (``rsample``): the expected squared error of the driver PPO collects with. It
              fits the mean and shrinks the spread that does not help, so the sampled driver
              and the evaluated deterministic one stay close;
            - ``"nll"``: the negative log-likelihood of ``expert_action`` (clipped to
              ±(1 − 1e-3)) under the policy's distribution.

            ``demo_mse`` is the deterministic action's squared distance whatever the form.

            With a nested ``"demo"`` tensordict in the minibatch (``pixels``, ``ego_speed``,
            ``expert_action`` of as many states, drawn from all the states collected so
            far: DAgger's aggregated data set), the term is computed on those states (one
            more actor pass) instead of on the minibatch's own.
        demo_updates: ``None``: the demonstration term keeps its weight; a number: its weight
            falls linearly from ``demo_bc`` to 0 over that many updates (:meth:`step`), so the
            scripted driver starts the policy and PPO alone finishes it. The scripted driver
            sees through occluders; a camera policy that copies its mean is pinned to a
            cruise it cannot justify, and PPO then buys caution with spread instead.
        demo_brake_weight: weight of the states where the scripted driver brakes hard
            (``expert_action`` < −0.5) in the demonstration term's average, relative to the
            others' 1 (a weighted mean; 1 = plain). An MSE student under-brakes where the
            teacher's full brake is a sharp function of what it sees.
        **kwargs: :class:`ClipPPOLoss` keyword arguments.
    """

    def __init__(
        self,
        actor_network,
        critic_network,
        *,
        guidance: AttentionGuidanceLoss | None,
        ttc: TTCLoss | None,
        demo_bc: float = 0.0,
        demo_form: str = "mean",
        demo_updates: int | None = None,
        demo_brake_weight: float = 1.0,
        **kwargs,
    ) -> None:
        if demo_bc < 0:
            raise ValueError(f"demo_bc must be >= 0, got {demo_bc!r}")
        if demo_form not in DEMO_FORMS:
            raise ValueError(f"demo_form must be one of {DEMO_FORMS}, got {demo_form!r}")
        if demo_updates is not None and demo_updates <= 0:
            raise ValueError(f"demo_updates must be > 0 or None, got {demo_updates!r}")
        if not demo_brake_weight > 0:
            raise ValueError(f"demo_brake_weight must be > 0, got {demo_brake_weight!r}")
        super().__init__(actor_network, critic_network, **kwargs)
        self.demo_brake_weight = float(demo_brake_weight)
        self.guidance = guidance
        self.ttc = ttc
        self.demo_bc = float(demo_bc)
        self.demo_form = demo_form
        self.demo_updates = demo_updates
        self.register_buffer("demo_updates_done", torch.zeros((), dtype=torch.long))
        self._actor_pass: tuple[TensorDictBase, torch.distributions.Distribution] | None = None

    def _get_cur_log_prob(self, tensordict: TensorDictBase, params=None):
        """ClipPPOLoss's actor pass; the current policy's (``params`` None, not a proximal
        one) outputs and distribution are kept for the auxiliary terms."""
        log_prob, dist, is_composite = super()._get_cur_log_prob(tensordict, params=params)
        if params is None:
            self._actor_pass = (tensordict, dist)
        return log_prob, dist, is_composite

    @property
    def demo_weight(self) -> float:
        """The demonstration term's weight now."""
        if self.demo_updates is None:
            return self.demo_bc
        return self.demo_bc * max(0.0, 1.0 - int(self.demo_updates_done) / self.demo_updates)

    def step(self) -> None:
        """One gradient update done: advances the guidance window and the demonstration
        decay (their counters are buffers: checkpointed with the loss)."""
        if self.guidance is not None:
            self.guidance.step()
        self.demo_updates_done += 1

    def imitation(self, states: TensorDictBase) -> tuple[torch.Tensor, torch.Tensor]:
        """The demonstration term before its weight ``demo_bc`` (the ``demo_form`` measure,
        averaged with ``demo_brake_weight``) and the deterministic action's plain mean squared
        distance, on ``states`` holding the actor's inputs and ``expert_action`` (one actor
        pass with the loss's parameters)."""
        td = states.copy()
        with (
            self.actor_network_params.to_module(self.actor_network, preserve_module_state=False)
            if self.functional
            else contextlib.nullcontext()
        ):
            dist = self.actor_network.get_dist(td)
        return self._imitation(td, dist)

    def _imitation(self, td: TensorDictBase, dist) -> tuple[torch.Tensor, torch.Tensor]:
        expert = td.get("expert_action")
        se = (dist.deterministic_sample - expert).pow(2).sum(-1)
        if self.demo_form == "nll":
            per_state = -dist.log_prob(expert.clamp(-1 + 1e-3, 1 - 1e-3))
        elif self.demo_form == "sample":
            per_state = (dist.rsample() - expert).pow(2).sum(-1)
        else:
            per_state = se
        hard = (expert < -0.5).any(-1)
        w = torch.where(hard, self.demo_brake_weight, 1.0).to(se.dtype)
        return (w * per_state).sum() / w.sum(), se.mean()

    def forward(self, tensordict: TensorDictBase) -> TensorDictBase:
        weight = self.demo_weight
        d_on = weight > 0
        if d_on and "expert_action" not in tensordict.keys():
            raise KeyError("demo_bc > 0 needs 'expert_action' in the batch (env expert=True)")
        self._actor_pass = None
        out = super().forward(tensordict)
        device = out["loss_objective"].device
        zero = torch.zeros((), device=device)
        g_on = self.guidance is not None and self.guidance.active
        t_on = self.ttc is not None and self.ttc.beta > 0
        terms = {
            "loss_attention": zero,
            "kl_attention": zero.clone(),
            "loss_ttc": zero.clone(),
            "mse_ttc": zero.clone(),
            "loss_demo": zero.clone(),
            "demo_mse": zero.clone(),
        }
        td, dist = self._actor_pass
        self._actor_pass = None
        if g_on:
            terms.update(self.guidance(td).to_dict())
        if t_on:
            terms.update(self.ttc(td).to_dict())
        if d_on:
            if "demo" in tensordict.keys():  # aggregated states: one more actor pass
                demo, mse = self.imitation(tensordict.get("demo"))
            else:
                demo, mse = self._imitation(td, dist)
            terms.update(loss_demo=weight * demo, demo_mse=mse.detach())
        for k, v in terms.items():
            out.set(k, v)
        return out
