"""A replay buffer that stores each camera frame once and stacks frames at sample time.

The env's ``CatFrames`` gives the policy a stack of the last ``frames`` camera frames. Stored
as collected, every transition would hold that stack twice (``pixels`` and
``("next", "pixels")``), each frame six times over. :class:`FrameStackReplay` keeps a
TorchRL ``TensorDictReplayBuffer`` (uniform sampling, ``dumps``/``loads``) whose entries hold
the newest frame of each stack only — ``frame`` and ``("next", "frame")`` — and rebuilds both
stacks from neighbouring entries of the same episode when it samples:

- ``pixels`` of entry ``i`` (episode step ``s``) = ``frame`` of entries ``i − N + 1 … i``,
  each clamped to the episode's first entry — ``CatFrames``' ``"same"`` padding after a reset;
- ``("next", "pixels")`` of entry ``i`` whose target lies ``k`` decisions ahead (n-step:
  ``steps_to_next_obs``) = ``frame`` of entries ``i + k − N + 1 … i + k − 1`` (clamped the
  same way), then ``("next", "frame")`` of entry ``i``.

Entries are matched to their episode by ``step_count`` (TorchRL's ``StepCounter``); an entry
whose neighbour has been overwritten (the ring buffer wrapped) falls back to its own frame, as
at an episode start. Of everything else a transition carries, only the ``keep`` keys are
stored (all when ``keep`` is None): the 72×128 frames the human-attention network read at
collection, the collecting actor's outputs and the diagnostics are not needed by an update,
and every stored key costs a gather per sample.
"""

from __future__ import annotations

import json
import logging
from collections.abc import Callable
from pathlib import Path

import torch
from tensordict import TensorDictBase
from torchrl.data import LazyTensorStorage, TensorDictReplayBuffer

log = logging.getLogger(__name__)


class FrameStackReplay:
    """Uniform replay of frame-stacked transitions, each frame stored once.

    Args:
        size: capacity [transitions].
        batch_size: default sample size.
        frames: frames per stack (the env's ``CatFrames`` ``N``).
        cameras: camera frames per decision (channels of one frame).
        pixels_key: the stacked observation, ``(..., frames · cameras, H, W)``.
        keep: the other keys to store (nested keys as tuples; missing ones are skipped);
            None = all.
        with_next: also store and rebuild ``("next", pixels_key)``; False for states
            without transitions (PPO's aggregated demonstrations: one frame per entry).
        transform: applied to every sample once its stacks are rebuilt (as TorchRL's
            ``ReplayBuffer(transform=...)``, which runs before them), e.g.
            :class:`~aegis.models.augment.RandomShift`; None = none.
    """

    def __init__(
        self,
        *,
        size: int,
        batch_size: int,
        frames: int,
        cameras: int = 1,
        pixels_key: str = "pixels",
        keep: tuple | None = None,
        with_next: bool = True,
        transform: Callable[[TensorDictBase], TensorDictBase] | None = None,
    ) -> None:
        if frames < 1 or cameras < 1:
            raise ValueError(f"frames and cameras must be >= 1, got {frames!r}, {cameras!r}")
        self.rb = _buffer(size, batch_size)
        self.frames, self.cameras, self.key = int(frames), int(cameras), pixels_key
        self.keep = None if keep is None else (*keep, "step_count", "steps_to_next_obs")
        self.with_next = bool(with_next)
        self.transform = transform

    def __len__(self) -> int:
        return len(self.rb)

    @property
    def batch_size(self) -> int:
        return self.rb._batch_size

    def extend(self, batch: TensorDictBase) -> None:
        """Store a flat ``(T,)`` batch of consecutive transitions (needs ``step_count``)."""
        if "step_count" not in batch.keys():
            raise KeyError(
                "FrameStackReplay needs 'step_count' (TorchRL's StepCounter) in the batch"
            )
        c = self.cameras
        if self.keep is None:
            data = batch.exclude(self.key, ("next", self.key))
        else:
            data = batch.select(*self.keep, strict=False)
        data.set("frame", batch.get(self.key)[..., -c:, :, :])
        if self.with_next:
            data.set(("next", "frame"), batch.get(("next", self.key))[..., -c:, :, :])
        self.rb.extend(data)

    def sample(self, batch_size: int | None = None) -> TensorDictBase:
        """A uniform sample with both stacks (one without ``with_next``) rebuilt under
        ``pixels_key``."""
        s = self.rb.sample(batch_size) if batch_size else self.rb.sample()
        idx = s.get("index").reshape(-1)
        step = s.get("step_count").reshape(-1)
        n = self.frames
        past = torch.arange(-n + 1, 1, device=idx.device)  # -N+1 … 0
        if not self.with_next:
            got = self._frames(idx, step, past.expand(len(idx), n), s.get("frame"))
            s.set(self.key, got.flatten(1, 2))
            return self._transformed(s.exclude("frame"))
        ahead = s.get("steps_to_next_obs", None)
        k = torch.ones_like(step) if ahead is None else ahead.reshape(-1).to(step.dtype)
        # one gather for both stacks: the N frames up to this entry, then the N − 1 before
        # the one k decisions ahead (that one is this entry's ("next", "frame"))
        off = torch.cat([past.expand(len(idx), n), k[:, None] + past[None, :-1]], 1)
        got = self._frames(idx, step, off, s.get("frame"))
        obs, nxt = got[:, :n], torch.cat([got[:, n:], s.get(("next", "frame"))[:, None]], 1)
        s.set(self.key, obs.flatten(1, 2))
        s.set(("next", self.key), nxt.flatten(1, 2))
        return self._transformed(s.exclude("frame", ("next", "frame")))

    def _transformed(self, s: TensorDictBase) -> TensorDictBase:
        return s if self.transform is None else self.transform(s)

    def _frames(
        self, idx: torch.Tensor, step: torch.Tensor, off: torch.Tensor, own: torch.Tensor
    ) -> torch.Tensor:
        """``frame`` of the entries ``off`` decisions from ``idx`` in the same episode,
        clamped to its first decision; ``(B, len(off), cameras, H, W)``."""
        storage = self.rb.storage
        off = torch.maximum(off, -step[:, None])  # not before the episode's start
        # modulo the filled length: a buffer that is not full holds nothing past it (and one
        # loaded from a larger one may start mid-episode, its first entries' past is gone)
        j = (idx[:, None] + off) % len(storage)
        got = storage[j.reshape(-1)].reshape(j.shape)
        ok = got.get("step_count").reshape(j.shape) == step[:, None] + off
        frames = got.get("frame")
        # a neighbour overwritten by the ring buffer: the entry's own frame, as at a start
        return torch.where(ok[..., None, None, None], frames, own[:, None])

    def dumps(self, path: str | Path) -> None:
        self.rb.dumps(path)

    def loads(self, path: str | Path) -> None:
        """Load a :meth:`dumps` folder. A folder written by a buffer of another capacity (a
        run resumed with another ``total_frames``) is loaded into a buffer of its own
        capacity and its entries copied over oldest first, so the neighbours a frame stack
        is rebuilt from stay neighbours; a smaller buffer keeps the newest entries. A
        missing or damaged folder raises ``ValueError`` naming it."""
        path = Path(path)
        try:
            meta = json.loads((path / "storage" / "meta.json").read_text())
            capacity = int(meta["shape"][0])
        except (OSError, ValueError, KeyError, IndexError, TypeError) as err:
            raise ValueError(f"replay buffer {str(path)!r} is missing or damaged: {err}") from err
        own = self.rb.storage.max_size
        src = self.rb if capacity == own else _buffer(capacity, self.batch_size)
        try:
            src.loads(path)
        except Exception as err:
            raise ValueError(f"replay buffer {str(path)!r} is damaged: {err}") from err
        if src is self.rb:
            return
        n, cursor = len(src), int(src._writer._cursor)
        order = torch.arange(n) if n < capacity else torch.arange(cursor, cursor + n) % n
        order = order[-own:]  # the newest entries when the new buffer is smaller
        self.rb.extend(src.storage[order].exclude("index"))
        log.info(
            "replay buffer %s: %d entries of a %d-entry buffer loaded into %d entries",
            path.name,
            n,
            capacity,
            own,
        )


class ReservedTensorStorage(LazyTensorStorage):
    """A ``LazyTensorStorage`` that writes zeros over its whole capacity when it allocates
    (at the first ``extend``, or at ``loads``).

    ``LazyTensorStorage`` allocates with ``torch.empty``, whose pages the OS maps only when
    they are first written, so a run's resident memory grows while the buffer fills (a
    38,400-entry left-turn buffer is ~300 MB, filled over the first ~40 min of a run) and a
    machine short of memory fails hours in. Touched at allocation, the buffer's memory is
    resident from the first update on, and a growing RSS after that is a leak.
    """

    def _init(self, data) -> None:
        super()._init(data)
        self._storage.zero_()


def _buffer(size: int, batch_size: int) -> TensorDictReplayBuffer:
    return TensorDictReplayBuffer(storage=ReservedTensorStorage(size), batch_size=batch_size)
