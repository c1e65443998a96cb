"""n-step TD targets for the TD3 trainer: TorchRL's ``MultiStep`` with terminal flags that
follow the shifted observation.

``torchrl.data.postprocs.MultiStep`` (0.14) moves ``("next", obs)`` up to ``n`` steps ahead and
writes the discounted reward sum and ``steps_to_next_obs`` (which TD(0) turns into
``γ^steps``), but leaves ``("next", "terminated" | "truncated" | "done")`` at the first step of
the window. A window that *ends* in a collision then bootstraps from the terminal
observation's value. :class:`MultiStepReturns` takes those flags from the window's last
step instead, so the target is ``Σ γ^k r_k`` with no bootstrap after a terminal state.
"""

from __future__ import annotations

import torch
from tensordict import TensorDictBase
from torchrl.data.postprocs import MultiStep

DONE_KEYS = ("done", "terminated", "truncated")


class MultiStepReturns(MultiStep):
    """``MultiStep`` for collector batches shaped ``(T,)`` or ``(B, T)``.

    Args:
        gamma: discount per step.
        n_steps: look-ahead steps (1 = one-step targets).
    """

    def forward(self, tensordict: TensorDictBase) -> TensorDictBase:
        flags = {
            k: tensordict.get(("next", k)).clone()
            for k in DONE_KEYS
            if ("next", k) in tensordict.keys(True)
        }
        out = super().forward(tensordict)
        steps = out.get("steps_to_next_obs")  # (*B, T)
        t = torch.arange(steps.shape[-1], device=steps.device).expand_as(steps)
        last = (t + steps.to(t.dtype) - 1).clamp_max(steps.shape[-1] - 1)
        for k, v in flags.items():
            idx = last.reshape(*last.shape, *([1] * (v.dim() - last.dim()))).expand_as(v)
            out.set(("next", k), torch.gather(v, last.dim() - 1, idx))
        return out
