"""Replay warm-up from the scripted driver (demonstration-seeded exploration).

TD3's usual warm-up fills the replay buffer with uniformly random actions. In the driving
scenarios a uniform action in [−1, 1] is, on average, a brake (throttle ≤ 3 m/s², brake
≤ 8 m/s²): the random ego never leaves the start and the buffer holds no goal at all, so
the critic learns that standing still is the best the world offers. :class:`ExpertWarmup`
replaces the action by the scenario's scripted driver (``expert_action``, emitted by
``AegisEnv(expert=True)``) plus Gaussian noise for the first ``frames`` environment frames,
then passes the policy's own (noisy) action through untouched — the DDPGfD / "TD3 from
demonstrations" recipe. It marks each transition ``demo`` (True while warming up), so a
loss can tell the demonstrations from the policy's own data. Its frame counter is module
state, so ``--resume`` continues it.
"""

from __future__ import annotations

import torch
from tensordict import TensorDictBase
from tensordict.nn import TensorDictModuleBase
from torchrl.modules import AdditiveGaussianModule


class ExpertWarmup(TensorDictModuleBase):
    """Overwrite ``action`` with ``clip(expert_action + N(0, σ²), −1, 1)`` while warming up.

    Args:
        frames: number of warm-up frames (counted by :meth:`step`).
        sigma: noise std of the warm-up actions [action units].
        expert_key: key of the scripted driver's action.
        action_key: key of the action to overwrite.
        demo_key: key of the written flag: True where the action is a demonstration.
    """

    def __init__(
        self,
        *,
        frames: int,
        sigma: float = 0.5,
        expert_key: str = "expert_action",
        action_key: str = "action",
        demo_key: str = "demo",
    ) -> None:
        super().__init__()
        if frames < 0:
            raise ValueError(f"frames must be >= 0, got {frames!r}")
        if sigma < 0:
            raise ValueError(f"sigma must be >= 0, got {sigma!r}")
        self.in_keys = [expert_key, action_key]
        self.out_keys = [action_key, demo_key]
        self.expert_key, self.action_key, self.demo_key = expert_key, action_key, demo_key
        self.frames, self.sigma = int(frames), float(sigma)
        self.register_buffer("seen", torch.zeros((), dtype=torch.long))

    @property
    def active(self) -> bool:
        return int(self.seen) < self.frames

    def step(self, frames: int = 1) -> None:
        """Count ``frames`` collected frames."""
        self.seen += int(frames)

    def forward(self, tensordict: TensorDictBase) -> TensorDictBase:
        action = tensordict.get(self.action_key)
        flag = torch.full((*action.shape[:-1], 1), self.active, device=action.device)
        tensordict.set(self.demo_key, flag)
        if not self.active:
            return tensordict
        expert = tensordict.get(self.expert_key, None)
        if expert is None:
            raise KeyError(
                f"ExpertWarmup needs {self.expert_key!r} in the tensordict: build the env "
                f"with AegisEnv(..., expert=True); keys: {sorted(tensordict.keys())}"
            )
        noisy = expert + self.sigma * torch.randn_like(expert)
        tensordict.set(self.action_key, noisy.clamp(-1.0, 1.0))
        return tensordict


class ConstantWarmup(ExpertWarmup):
    """Overwrite ``action`` with ``clip(value + N(0, σ²), −1, 1)`` for the first ``frames``
    frames: a warm-up that reads no scripted driver (the authors' code drove its first
    episodes at a constant throttle of 0.5). Marks ``demo`` as :class:`ExpertWarmup` does.

    Args:
        frames: number of warm-up frames (counted by :meth:`step`).
        value: the constant action in [−1, 1].
        sigma: noise std [action units].
        action_key, demo_key: as :class:`ExpertWarmup`.
    """

    def __init__(
        self,
        *,
        frames: int,
        value: float,
        sigma: float = 0.0,
        action_key: str = "action",
        demo_key: str = "demo",
    ) -> None:
        if not -1.0 <= value <= 1.0:
            raise ValueError(f"value must be in [-1, 1], got {value!r}")
        super().__init__(frames=frames, sigma=sigma, action_key=action_key, demo_key=demo_key)
        self.in_keys = [action_key]
        self.value = float(value)

    def forward(self, tensordict: TensorDictBase) -> TensorDictBase:
        action = tensordict.get(self.action_key)
        flag = torch.full((*action.shape[:-1], 1), self.active, device=action.device)
        tensordict.set(self.demo_key, flag)
        if self.active:
            noisy = self.value + self.sigma * torch.randn_like(action)
            tensordict.set(self.action_key, noisy.clamp(-1.0, 1.0))
        return tensordict


class AccelerationGaussianModule(AdditiveGaussianModule):
    """TorchRL's annealed additive Gaussian exploration, with the noise added to the
    *acceleration* the action commands instead of to the action.

    The action maps to an acceleration asymmetrically — ``a · throttle`` for ``a ≥ 0``,
    ``a · brake`` below (3 and 8 m/s² here) — so N(0, σ²) noise on the action is, on
    average, a brake (σ = 0.5 around a = 0: −1 m/s²), and an exploring ego that should
    wander slows down and stops. Here ``a`` becomes its acceleration, N(0, (σ·throttle)²)
    is added, and the sum maps back (clipped to the action spec): mean-zero in
    acceleration, the same spread as action noise for throttle.

    Args:
        throttle, brake: the accelerations of ``a = +1`` and ``a = −1`` [m/s², positive].
        **kwargs: :class:`~torchrl.modules.AdditiveGaussianModule` arguments.
    """

    def __init__(self, *, throttle: float, brake: float, **kwargs) -> None:
        if not (throttle > 0 and brake > 0):
            raise ValueError(f"throttle and brake must be > 0, got {throttle!r}, {brake!r}")
        super().__init__(**kwargs)
        self.throttle, self.brake = float(throttle), float(brake)

    def _add_noise(self, action: torch.Tensor) -> torch.Tensor:
        if self._spec is None:
            raise RuntimeError("spec has not been set: pass spec= at construction")
        acc = torch.where(action >= 0, action * self.throttle, action * self.brake)
        acc = acc + torch.randn_like(acc) * self.sigma * self.throttle
        out = torch.where(acc >= 0, acc / self.throttle, acc / self.brake)
        return self.spec[self.action_key].project(out)
