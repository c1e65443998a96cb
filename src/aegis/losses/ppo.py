"""Clipped PPO with attention guidance and TTC regression (on TorchRL's ClipPPOLoss)."""

from __future__ import annotations

import torch
from tensordict import TensorDictBase
from torchrl.objectives import ClipPPOLoss

from aegis.losses.guidance import AttentionGuidanceLoss, TTCLoss


class GuidedPPOLoss(ClipPPOLoss):
    """:class:`~torchrl.objectives.ClipPPOLoss` + ``loss_attention`` + ``loss_ttc``.

    The auxiliary terms re-run the actor's parameter module under the loss's functional
    actor parameters (``ClipPPOLoss`` keeps its actor outputs inside a private clone). That
    extra forward pass only happens while a term is active: after the 500-update guidance
    window, with β = 0 (the paper's PPO setting) the loss costs what ClipPPOLoss costs.

    Args:
        actor_network: probabilistic actor whose module also writes ``machine_attention`` and
            ``ttc_pred``.
        critic_network: value network.
        guidance: the attention term (``None`` = Vanilla).
        ttc: the TTC term (``None`` = off).
        **kwargs: :class:`ClipPPOLoss` keyword arguments.
    """

    def __init__(
        self,
        actor_network,
        critic_network,
        *,
        guidance: AttentionGuidanceLoss | None,
        ttc: TTCLoss | None,
        **kwargs,
    ) -> None:
        super().__init__(actor_network, critic_network, **kwargs)
        self.guidance = guidance
        self.ttc = ttc

    def forward(self, tensordict: TensorDictBase) -> TensorDictBase:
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
        }
        if g_on or t_on:
            keys = list(self.actor_network.in_keys)
            if g_on:
                keys.append(self.guidance.tensor_keys.human_attention)
            if t_on:
                keys.append(self.ttc.tensor_keys.ttc)
            td = tensordict.select(*keys, strict=False).clone(False)
            with self.actor_network_params.to_module(
                self.actor_network, preserve_module_state=False
            ):
                td = self.actor_network.get_dist_params(td)
            if g_on:
                terms.update(self.guidance(td).to_dict())
            if t_on:
                terms.update(self.ttc(td).to_dict())
        for k, v in terms.items():
            out.set(k, v)
        return out
