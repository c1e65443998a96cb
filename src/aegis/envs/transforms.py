"""TorchRL transforms that attach an attention target map (``human_attention``) to each step.

:class:`AttentionMapTransform` is the base: a map per frame on a configurable grid, and a
switch. The guidance term needs target maps only for the frames the first 500 updates sample
(and evaluation only for its own frames), so trainers turn the transform off after that; a
switched-off transform writes zeros and costs nothing. Subclasses: :class:`RandomAttention`
(the Random-guided baseline) here, and the learned human attention in ``aegis.attention``.
"""

from __future__ import annotations

import torch
from tensordict import TensorDictBase
from torchrl.data import Bounded, Composite
from torchrl.envs.transforms import Transform


class AttentionMapTransform(Transform):
    """Writes ``out_key`` maps of shape ``grid`` computed from ``in_key`` frames.

    Args:
        grid: output map size ``(h, w)``.
        in_key: the observation the map is computed from.
        out_key: where the map is written.
    """

    def __init__(
        self, *, grid: tuple[int, int], in_key: str = "pixels", out_key: str = "human_attention"
    ) -> None:
        super().__init__(in_keys=[in_key], out_keys=[out_key])
        if len(grid) != 2 or min(grid) < 1:
            raise ValueError(f"grid must be (h, w) with positive sizes, got {grid!r}")
        self.grid = (int(grid[0]), int(grid[1]))
        self.enabled = True

    def compute(self, frames: torch.Tensor) -> torch.Tensor:
        """Maps ``(*batch, h, w)`` in [0, 1] for observations ``frames`` ``(*batch, C, H, W)``."""
        raise NotImplementedError

    def _write(self, td: TensorDictBase) -> TensorDictBase:
        frames = td.get(self.in_keys[0])
        lead = frames.shape[:-3]
        if self.enabled:
            with torch.no_grad():
                maps = self.compute(frames).to(torch.float32)
        else:
            maps = torch.zeros(*lead, *self.grid, dtype=torch.float32, device=frames.device)
        td.set(self.out_keys[0], maps)
        return td

    def _call(self, next_tensordict: TensorDictBase) -> TensorDictBase:
        return self._write(next_tensordict)

    def _reset(self, tensordict: TensorDictBase, tensordict_reset: TensorDictBase):
        return self._write(tensordict_reset)

    def forward(self, tensordict: TensorDictBase) -> TensorDictBase:
        return self._write(tensordict)

    def transform_observation_spec(self, observation_spec: Composite) -> Composite:
        src = observation_spec[self.in_keys[0]]
        shape = (*src.shape[:-3], *self.grid)
        observation_spec[self.out_keys[0]] = Bounded(
            0.0, 1.0, shape, dtype=torch.float32, device=src.device
        )
        return observation_spec


class RandomAttention(AttentionMapTransform):
    """Random-guided baseline: each frame gets a map of 1–3 random Gaussian blobs.

    Args:
        seed: seed of the transform's own generator (reproducible maps).
        **kwargs: :class:`AttentionMapTransform` arguments.
    """

    def __init__(self, *, seed: int = 0, **kwargs) -> None:
        super().__init__(**kwargs)
        self._gen = torch.Generator().manual_seed(int(seed))
        h, w = self.grid
        ys, xs = torch.meshgrid(
            torch.arange(h, dtype=torch.float32),
            torch.arange(w, dtype=torch.float32),
            indexing="ij",
        )
        self.register_buffer("_ys", ys)
        self.register_buffer("_xs", xs)

    def compute(self, frames: torch.Tensor) -> torch.Tensor:
        lead = frames.shape[:-3]
        n = int(torch.tensor(lead).prod()) if lead else 1
        h, w = self.grid
        k = 3
        cy = torch.rand(n, k, generator=self._gen) * h
        cx = torch.rand(n, k, generator=self._gen) * w
        sig = 0.5 + torch.rand(n, k, generator=self._gen) * max(h, w) / 6
        on = torch.rand(n, k, generator=self._gen) < 0.6
        on[:, 0] = True
        d2 = (self._ys[None, None] - cy[..., None, None]) ** 2 + (
            self._xs[None, None] - cx[..., None, None]
        ) ** 2
        maps = (torch.exp(-d2 / (2 * sig[..., None, None] ** 2)) * on[..., None, None]).sum(1)
        maps = maps / maps.amax(dim=(-1, -2), keepdim=True).clamp_min(1e-8)
        return maps.reshape(*lead, h, w).to(frames.device)
