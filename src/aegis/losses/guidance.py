"""Attention guidance (α·KL between human and machine attention) and TTC regression (β·MSE).

Paper Eq. 5: ``L = L_π + α·L_kl + β·L_mse``; the KL term supervises the machine attention
only during the first 500 gradient updates (after which the agent refines its own attention).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

import torch
import torch.nn.functional as F
from tensordict import TensorDict, TensorDictBase
from tensordict.utils import NestedKey
from torchrl.objectives import LossModule

from aegis.attention.metrics import EPS  # MATLAB eps, as the MIT saliency benchmark


def to_distribution(maps: torch.Tensor, grid: tuple[int, int]) -> torch.Tensor:
    """Resample maps ``(..., H, W)`` to ``grid`` by area averaging and normalise each to sum 1."""
    lead = maps.shape[:-2]
    x = maps.reshape(-1, 1, *maps.shape[-2:]).float()
    if tuple(x.shape[-2:]) != tuple(grid):
        x = F.adaptive_avg_pool2d(x, grid)
    x = x.clamp_min(0).flatten(1)
    x = x / (x.sum(dim=1, keepdim=True) + EPS)
    return x.reshape(*lead, grid[0] * grid[1])


def attention_kl(
    human: torch.Tensor,
    machine: torch.Tensor,
    direction: Literal["human_machine", "machine_human"] = "human_machine",
) -> torch.Tensor:
    """Per-sample KL divergence between attention maps on the machine's grid.

    Args:
        human: human attention ``(..., H, W)`` (any non-negative map).
        machine: machine attention ``(..., h, w)``.
        direction: ``"human_machine"`` = KL(human ‖ machine) (default, the evaluation metric's
            direction); ``"machine_human"`` = KL(machine ‖ human), as the authors' code.

    Returns:
        ``(...)`` KL [nats].
    """
    grid = tuple(machine.shape[-2:])
    p_h = to_distribution(human, grid)
    p_m = to_distribution(machine, grid)
    p, q = (p_h, p_m) if direction == "human_machine" else (p_m, p_h)
    return (p * torch.log(EPS + p / (q + EPS))).sum(-1)


class CAMTarget:
    """Guidance source of the CAM-guided baseline: class activation maps of the policy's own
    encoder, computed from the actor's forward pass inside the loss.

    Zhou et al. 2016's CAM needs a global-average-pooled linear head, which the attention
    policy does not have, so this is its generalisation Grad-CAM (Selvaraju et al. 2017):
    the last convolution's feature maps ``F_k`` weighted by the spatial mean of
    ``∂ |out| / ∂ F_k`` and rectified, ``ReLU(Σ_k w_k F_k)`` on the token grid — one extra
    backward pass through the actor per update. The action is continuous, so the "class"
    explained is the direction the actor chose (throttle or brake: the gradient of ``|out|``);
    a sample whose map is all zero gets no guidance. The map is detached: it is a target.

    Args:
        encoder: the actor's :class:`~aegis.models.policy.AttentionEncoder` (a forward hook
            on its ``conv`` keeps the features of the latest forward pass).
        out_key: the actor output explained (``action_preact`` for TD3, ``loc`` for PPO: the
            pre-tanh action, which a saturated tanh does not flatten).
    """

    def __init__(self, encoder: torch.nn.Module, *, out_key: NestedKey = "action_preact") -> None:
        self.out_key = out_key
        self._features: torch.Tensor | None = None
        encoder.conv.register_forward_hook(self._keep)

    def _keep(self, module, inputs, output: torch.Tensor) -> None:
        self._features = output

    def __call__(self, tensordict: TensorDictBase) -> torch.Tensor:
        """CAM maps ``(*batch, gh, gw)`` for the actor outputs in ``tensordict``."""
        feat, out = self._features, tensordict.get(self.out_key)
        if feat is None or not feat.requires_grad:
            raise RuntimeError("CAMTarget needs the features of a forward pass with gradients")
        (grad,) = torch.autograd.grad((out.detach().sign() * out).sum(), feat, retain_graph=True)
        cam = F.relu((grad.mean((-2, -1), keepdim=True) * feat).sum(1)).detach()
        lead = out.shape[:-1]
        return cam.reshape(*lead, *cam.shape[-2:])


class AttentionGuidanceLoss(LossModule):
    """α·KL between a target attention map and the machine attention, for the first
    ``active_updates`` updates.

    The target comes from the guidance source: by default the map a transform attached to
    each step (``human_attention``: learned human attention for AEGIS, random blobs for the
    random-guided baseline), or a callable ``source(tensordict) → maps`` evaluated on the
    actor's output (:class:`CAMTarget` for the CAM-guided baseline).

    The update counter is a buffer (saved in ``state_dict``); call :meth:`step` once per
    gradient update. Once the window is over the term is exactly zero and builds no graph.

    Args:
        alpha: weight α (paper: 0.05).
        active_updates: number of gradient updates the guidance is active (paper: 500).
        direction: see :func:`attention_kl`.
        source: callable target source (``None``: read ``human_attention``).
    """

    @dataclass
    class _AcceptedKeys:
        """Keys read from the input tensordict.

        Attributes:
            machine_attention: the policy's attention map (B, h, w).
            human_attention: the target map (B, H, W), human (AEGIS), CAM or random.
        """

        machine_attention: NestedKey = "machine_attention"
        human_attention: NestedKey = "human_attention"

    default_keys = _AcceptedKeys
    tensor_keys: _AcceptedKeys

    def __init__(
        self,
        *,
        alpha: float = 0.05,
        active_updates: int = 500,
        direction: Literal["human_machine", "machine_human"] = "human_machine",
        source: CAMTarget | None = None,
    ) -> None:
        super().__init__()
        if alpha < 0:
            raise ValueError(f"alpha must be >= 0, got {alpha!r}")
        if active_updates < 0:
            raise ValueError(f"active_updates must be >= 0, got {active_updates!r}")
        if direction not in ("human_machine", "machine_human"):
            raise ValueError(
                f"direction must be 'human_machine' or 'machine_human', got {direction!r}"
            )
        self.alpha = float(alpha)
        self.active_updates = int(active_updates)
        self.direction = direction
        self.source = source
        self.register_buffer("updates", torch.zeros((), dtype=torch.long))

    @property
    def active(self) -> bool:
        """True while the guidance window is open (and α > 0)."""
        return self.alpha > 0 and int(self.updates) < self.active_updates

    def step(self) -> None:
        """Count one gradient update."""
        self.updates += 1

    def forward(self, tensordict: TensorDictBase) -> TensorDictBase:
        machine = tensordict.get(self.tensor_keys.machine_attention)
        if not self.active:
            zero = torch.zeros((), device=machine.device)
            return TensorDict({"loss_attention": zero, "kl_attention": zero.clone()}, [])
        if self.source is not None:
            human = self.source(tensordict)
        else:
            human = tensordict.get(self.tensor_keys.human_attention)
        kl = attention_kl(human, machine, self.direction).mean()
        return TensorDict({"loss_attention": self.alpha * kl, "kl_attention": kl.detach()}, [])


class TTCLoss(LossModule):
    """β·MSE between the predicted and the measured time-to-collision.

    Args:
        beta: weight β (paper: 0.1 for TD3, 0 for PPO). With β = 0 the term is exactly zero.
    """

    @dataclass
    class _AcceptedKeys:
        """Keys read from the input tensordict.

        Attributes:
            ttc_pred: the TTC head's prediction [s].
            ttc: the environment's TTC [s].
        """

        ttc_pred: NestedKey = "ttc_pred"
        ttc: NestedKey = "ttc"

    default_keys = _AcceptedKeys
    tensor_keys: _AcceptedKeys

    def __init__(self, *, beta: float = 0.1) -> None:
        super().__init__()
        if beta < 0:
            raise ValueError(f"beta must be >= 0, got {beta!r}")
        self.beta = float(beta)

    def forward(self, tensordict: TensorDictBase) -> TensorDictBase:
        pred = tensordict.get(self.tensor_keys.ttc_pred)
        if self.beta == 0:
            zero = torch.zeros((), device=pred.device)
            return TensorDict({"loss_ttc": zero, "mse_ttc": zero.clone()}, [])
        target = tensordict.get(self.tensor_keys.ttc).to(pred.dtype)
        mse = F.mse_loss(pred, target.reshape(pred.shape))
        return TensorDict({"loss_ttc": self.beta * mse, "mse_ttc": mse.detach()}, [])
