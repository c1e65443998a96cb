"""Noisier segmentation masks for robustness evaluation: a seeded TorchRL transform.

The paper feeds its trained agents Segformer masks predicted from RGB frames; this simulator
renders no RGB, so :class:`MaskCorruption` degrades the simulator's masks the way a learned
segmenter does, at one ``level`` ∈ [0, 1]:

- **boundary jitter**: each pixel on a class boundary takes a random 4-neighbour's class with
  probability ``level`` (ragged, shifted edges);
- **class confusion**: a ``level / 2`` share of each frame's pixels of a confusable class is
  relabelled as its partner (car ↔ truck, pedestrian ↔ rider, road ↔ sidewalk, building ↔
  wall, vegetation ↔ terrain, road line → road), in blobs of 8×8 px;
- **dropout**: 8×8 px blocks covering a ``level / 4`` share of the frame become
  ``unlabeled``.

Applied to ``pixels`` (and ``attention_pixels``) of every step before frame stacking, with its
own generator, so an evaluation under corruption is reproducible.
"""

from __future__ import annotations

import numpy as np
import torch
from tensordict import TensorDictBase
from torchrl.envs.transforms import Transform

from aegis.envs import classes as C

CONFUSABLE = {
    C.CAR: C.TRUCK,
    C.TRUCK: C.CAR,
    C.PEDESTRIAN: C.RIDER,
    C.RIDER: C.PEDESTRIAN,
    C.ROAD: C.SIDEWALK,
    C.SIDEWALK: C.ROAD,
    C.BUILDING: C.WALL,
    C.WALL: C.BUILDING,
    C.VEGETATION: C.TERRAIN,
    C.TERRAIN: C.VEGETATION,
    C.ROAD_LINE: C.ROAD,
}
BLOCK = 8  # [px] blob size of confusion and dropout


def corrupt(frame: np.ndarray, level: float, rng: np.random.Generator) -> np.ndarray:
    """One ``(H, W)`` uint8 class-id frame, corrupted at ``level`` (a new array)."""
    out = frame.copy()
    h, w = frame.shape
    # boundary jitter: a pixel whose right or lower neighbour differs is on a boundary
    edge = np.zeros_like(frame, dtype=bool)
    edge[:, :-1] |= frame[:, :-1] != frame[:, 1:]
    edge[:-1, :] |= frame[:-1, :] != frame[1:, :]
    flip = edge & (rng.random((h, w)) < level)
    ys, xs = np.nonzero(flip)
    dy, dx = np.array([(-1, 0), (1, 0), (0, -1), (0, 1)])[rng.integers(0, 4, ys.size)].T
    out[ys, xs] = frame[np.clip(ys + dy, 0, h - 1), np.clip(xs + dx, 0, w - 1)]
    # class confusion and dropout in BLOCK × BLOCK blobs
    bh, bw = -(-h // BLOCK), -(-w // BLOCK)

    def blobs(share: float) -> np.ndarray:
        m = rng.random((bh, bw)) < share
        return np.kron(m, np.ones((BLOCK, BLOCK), dtype=bool))[:h, :w]

    confuse = blobs(level / 2)
    for src, dst in CONFUSABLE.items():
        sel = confuse & (frame == src)
        out[sel] = dst
    out[blobs(level / 4)] = C.UNLABELED
    return out


class MaskCorruption(Transform):
    """Corrupt the class-id frames of every step (see the module docstring).

    Args:
        level: corruption level in [0, 1] (0 = off).
        seed: seed of the transform's generator.
        in_keys: frame keys ``(..., n_cameras, H, W)`` uint8.
    """

    def __init__(
        self,
        *,
        level: float,
        seed: int = 0,
        in_keys: tuple[str, ...] = ("pixels", "attention_pixels"),
    ) -> None:
        if not 0.0 <= level <= 1.0:
            raise ValueError(f"level must lie in [0, 1], got {level!r}")
        super().__init__(in_keys=list(in_keys), out_keys=list(in_keys))
        self.level = float(level)
        self.rng = np.random.default_rng(seed)

    def _corrupt(self, td: TensorDictBase) -> TensorDictBase:
        if self.level == 0:
            return td
        for key in self.in_keys:
            x = td.get(key, None)
            if x is None:
                continue
            arr = x.cpu().numpy()
            flat = arr.reshape(-1, *arr.shape[-2:])
            out = np.stack([corrupt(f, self.level, self.rng) for f in flat]).reshape(arr.shape)
            td.set(key, torch.from_numpy(out).to(x.device))
        return td

    def _call(self, next_tensordict: TensorDictBase) -> TensorDictBase:
        return self._corrupt(next_tensordict)

    def _reset(self, tensordict: TensorDictBase, tensordict_reset: TensorDictBase):
        return self._corrupt(tensordict_reset)

    def forward(self, tensordict: TensorDictBase) -> TensorDictBase:
        return self._corrupt(tensordict)
