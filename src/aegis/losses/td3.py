"""TD3 with attention guidance and TTC regression (paper Eq. 5 on top of TorchRL's TD3Loss)."""

from __future__ import annotations

import torch
from tensordict import TensorDict, TensorDictBase
from torchrl.objectives import TD3Loss

from aegis.losses.guidance import AttentionGuidanceLoss, TTCLoss


class GuidedTD3Loss(TD3Loss):
    """:class:`~torchrl.objectives.TD3Loss` + ``loss_attention`` + ``loss_ttc``.

    ``TD3Loss.actor_loss`` runs the actor on a local selection of the tensordict and drops
    its extra outputs; this class overrides it so the machine attention and the TTC
    prediction come from the *same* functional actor call as the action (so the guidance
    gradients reach exactly the parameters the policy loss trains).

    Args:
        actor_network: deterministic actor writing ``action``, ``ttc_pred`` and
            ``machine_attention``.
        qvalue_network: Q network.
        guidance: the attention term (``None`` = Vanilla).
        ttc: the TTC term (``None`` = off).
        **kwargs: :class:`TD3Loss` keyword arguments.
    """

    def __init__(
        self,
        actor_network,
        qvalue_network,
        *,
        guidance: AttentionGuidanceLoss | None,
        ttc: TTCLoss | None,
        **kwargs,
    ) -> None:
        super().__init__(actor_network, qvalue_network, **kwargs)
        self.guidance = guidance
        self.ttc = ttc

    @property
    def aux_active(self) -> bool:
        return (self.guidance is not None and self.guidance.active) or (
            self.ttc is not None and self.ttc.beta > 0
        )

    def actor_terms(self, tensordict: TensorDictBase) -> TensorDict:
        """``loss_actor``, ``loss_attention``, ``loss_ttc`` (+ detached diagnostics)."""
        keys = list(self.actor_network.in_keys)
        extra = []
        if self.guidance is not None and self.guidance.active:
            extra.append(self.guidance.tensor_keys.human_attention)
        if self.ttc is not None and self.ttc.beta > 0:
            extra.append(self.ttc.tensor_keys.ttc)
        td = tensordict.select(*keys, *extra, strict=False)
        with self.actor_network_params.to_module(self.actor_network, preserve_module_state=False):
            td = self.actor_network(td)
        q_in = td.select(*self.qvalue_network.in_keys, strict=False).expand(
            self.num_qvalue_nets, *td.batch_size
        )
        q = (
            self._vmap_qvalue_network00(q_in, self._cached_detach_qvalue_network_params)
            .get(self.tensor_keys.state_action_value)
            .squeeze(-1)
        )
        loss_actor = self._reduce_loss(
            -q[0], tensordict=tensordict, weights=self._maybe_get_priority_weight(tensordict)
        )
        zero = torch.zeros((), device=loss_actor.device)
        out = {"loss_actor": loss_actor, "state_action_value_actor": q.detach().mean()}
        if self.guidance is not None:
            out.update(self.guidance(td).to_dict())
        else:
            out.update(loss_attention=zero, kl_attention=zero.clone())
        if self.ttc is not None:
            out.update(self.ttc(td).to_dict())
        else:
            out.update(loss_ttc=zero.clone(), mse_ttc=zero.clone())
        return TensorDict(out, [])

    def actor_loss(self, tensordict: TensorDictBase) -> tuple[torch.Tensor, dict]:
        """The actor's whole objective ``L_π + α·L_kl + β·L_mse`` and detached parts."""
        t = self.actor_terms(tensordict)
        total = t["loss_actor"] + t["loss_attention"] + t["loss_ttc"]
        return total, {k: v.detach() for k, v in t.items()}

    def forward(self, tensordict: TensorDictBase) -> TensorDictBase:
        loss_qvalue, meta_v = self.value_loss(tensordict)
        t = self.actor_terms(tensordict)
        out = {k: v for k, v in t.items()}
        out["loss_qvalue"] = loss_qvalue
        out.update({k: v.detach().mean() for k, v in meta_v.items() if isinstance(v, torch.Tensor)})
        return TensorDict(out, [])
