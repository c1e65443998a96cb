"""``HumanAttention``: the frozen attention U-Net as a TorchRL transform.

Reads the 72×128 attention frames (``attention_pixels``, one per camera) and writes
``human_attention`` on the policy's token grid — each token's value is the map averaged over
the 4×4-pixel cell of the 45×80 frame that token is centred on (``token_cells``; area-pooling
the whole map instead shifted the edge tokens by up to 9 px) — batched and without
gradients. Multi-camera rigs are predicted per camera and placed side by side, as the policy
does. Switched off (``enabled = False``) it writes zeros, costs nothing, and tells the env to
stop rendering the 72×128 frames.
"""

from __future__ import annotations

import time

import torch
from torchrl.envs.batched_envs import BatchedEnvBase

from aegis.attention.model_io import load_human_attention
from aegis.attention.tokens import token_cells
from aegis.envs.transforms import AttentionMapTransform


class HumanAttention(AttentionMapTransform):
    """Attach learned human attention maps.

    Args:
        grid: the policy's token grid ``(h, w)`` (:func:`aegis.attention.tokens.token_cells`).
        weights: weights file (default: the shipped weights).
        in_key: the 72×128 frames ``(..., n_cameras, 72, 128)``.
        out_key: output key.
        frames: unused (kept for a uniform factory signature).
    """

    def __init__(
        self,
        *,
        grid: tuple[int, int],
        weights=None,
        in_key: str = "attention_pixels",
        out_key: str = "human_attention",
        frames: int = 3,
    ) -> None:
        super().__init__(grid=grid, in_key=in_key, out_key=out_key)
        self.net = load_human_attention(weights)
        self.seconds = 0.0
        self._enabled = True

    @property
    def enabled(self) -> bool:
        return getattr(self, "_enabled", True)

    @enabled.setter
    def enabled(self, value: bool) -> None:
        self._enabled = bool(value)
        try:
            env = self.parent.base_env
        except AttributeError:  # not attached to an env (yet)
            return
        if isinstance(env, BatchedEnvBase) and env.is_closed:
            return  # a ParallelEnv not started (or shut): its workers start rendering
        if not hasattr(env, "set_render_attention"):  # not an aegis env
            return
        env.set_render_attention(self._enabled)  # a ParallelEnv sends it to every worker

    def compute(self, frames: torch.Tensor) -> torch.Tensor:
        t0 = time.perf_counter()
        lead, (n, h, w) = frames.shape[:-3], frames.shape[-3:]
        x = frames.reshape(-1, h, w)
        maps = self.net(x).reshape(-1, n, h, w)
        maps = maps.permute(0, 2, 1, 3).reshape(-1, 1, h, n * w)  # cameras side by side
        out = token_cells(maps, self.grid)[:, 0]
        self.seconds += time.perf_counter() - t0
        return out.reshape(*lead, *self.grid)
