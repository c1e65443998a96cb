"""TD3's exploration: the replay warm-up and the noise on the policy's actions.

Warm-ups: :class:`ExpertWarmup` (the scripted driver; imitation recipe and ``bc`` only) and
:class:`ConstantWarmup` (a held action, or a zero action that the exploration noise then
moves). Noise: :class:`AccelerationGaussianModule` (i.i.d., on the commanded acceleration)
and :class:`OUExploration` (Ornstein–Uhlenbeck, on the action or the acceleration).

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

import math

import torch
from tensordict import TensorDictBase
from tensordict.nn import TensorDictModuleBase
from torchrl.envs.utils import ExplorationType, exploration_type
from torchrl.modules import AdditiveGaussianModule, OrnsteinUhlenbeckProcessModule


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


def to_acceleration(action: torch.Tensor, *, throttle: float, brake: float) -> torch.Tensor:
    """The acceleration an action commands [m/s²]: ``a · throttle`` for ``a ≥ 0``, ``a ·
    brake`` below."""
    return torch.where(action >= 0, action * throttle, action * brake)


def from_acceleration(acc: torch.Tensor, *, throttle: float, brake: float) -> torch.Tensor:
    """The action that commands ``acc`` [m/s²] (inverse of :func:`to_acceleration`, not
    clipped)."""
    return torch.where(acc >= 0, acc / throttle, acc / brake)


def _check_limits(throttle: float, brake: float) -> None:
    if not (throttle > 0 and brake > 0):
        raise ValueError(f"throttle and brake must be > 0, got {throttle!r}, {brake!r}")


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
        _check_limits(throttle, brake)
        super().__init__(**kwargs)
        self.throttle, self.brake = float(throttle), float(brake)

    def _add_noise(self, action: torch.Tensor) -> torch.Tensor:
        if self._spec is None:
            raise RuntimeError("spec has not been set: pass spec= at construction")
        lim = {"throttle": self.throttle, "brake": self.brake}
        acc = to_acceleration(action, **lim) + torch.randn_like(action) * self.sigma * self.throttle
        return self.spec[self.action_key].project(from_acceleration(acc, **lim))


class OUExploration(OrnsteinUhlenbeckProcessModule):
    """TorchRL's Ornstein–Uhlenbeck exploration, parametrised per decision and reset at
    every episode start, optionally on the commanded acceleration.

    Per decision the noise follows ``x ← (1 − θ)·x + s·ε`` (ε ~ N(0, 1), x = 0 at an
    episode's first decision, recognised by ``step_count == 0`` from TorchRL's
    ``StepCounter``), with ``s`` chosen so that its stationary std is ``sigma_init``;
    TorchRL's ``eps`` scales it linearly down to ``sigma_end`` over ``annealing_num_steps``
    frames. Its correlation time is ~1/θ decisions: where i.i.d. noise averages out within
    a few decisions (an ego that jitters in place), correlated noise holds a throttle or a
    brake for seconds, so an exploring ego waits and then goes, as a driver at a junction
    does. With ``throttle`` and ``brake`` the noise is added in throttle units to the
    acceleration the action commands (as :class:`AccelerationGaussianModule`), mean-zero in
    acceleration; without them, to the action.

    Args:
        spec: the action spec (the result is projected onto it).
        sigma_init, sigma_end: stationary std at the start and after annealing [action or
            throttle units].
        annealing_num_steps: frames over which the std falls linearly.
        theta: mean reversion per decision, in (0, 1]; 1 = i.i.d. noise.
        throttle, brake: the accelerations of ``a = +1`` and ``a = −1`` [m/s², positive];
            both None = noise on the action.
        step_count_key: key of the episode's decision count.
    """

    def __init__(
        self,
        *,
        spec,
        sigma_init: float,
        sigma_end: float,
        annealing_num_steps: int,
        theta: float,
        throttle: float | None = None,
        brake: float | None = None,
        step_count_key: str = "step_count",
    ) -> None:
        if not 0 < theta <= 1:
            raise ValueError(f"theta must be in (0, 1], got {theta!r}")
        if not 0 <= sigma_end <= sigma_init or sigma_init <= 0:
            raise ValueError(
                f"need 0 <= sigma_end <= sigma_init, sigma_init > 0, got {sigma_init!r}, "
                f"{sigma_end!r}"
            )
        if (throttle is None) != (brake is None):
            raise ValueError(
                f"give both throttle and brake or neither, got {throttle!r}, {brake!r}"
            )
        if throttle is not None:
            _check_limits(throttle, brake)
        # stationary variance of the AR(1) x ← (1 − θ)x + sε is s² / (2θ − θ²)
        super().__init__(
            spec=spec,
            eps_init=1.0,
            eps_end=sigma_end / sigma_init,
            annealing_num_steps=annealing_num_steps,
            theta=theta,
            sigma=sigma_init * math.sqrt(2 * theta - theta**2),
            dt=1.0,
        )
        self.sigma_init = float(sigma_init)
        self.limits = None if throttle is None else {"throttle": throttle, "brake": brake}
        self.step_count_key = step_count_key

    @property
    def sigma(self) -> float:
        """The current stationary std of the noise."""
        return self.sigma_init * float(self.eps)

    def forward(self, tensordict: TensorDictBase) -> TensorDictBase:
        if exploration_type() not in (ExplorationType.RANDOM, None):
            return tensordict
        key = self.ou.key
        count = tensordict.get(self.step_count_key, None)
        is_init = tensordict.get(self.is_init_key, None) if count is None else count == 0
        # in throttle units: the noise's std is sigma in either space
        scale = 1.0 if self.limits is None else self.limits["throttle"]
        if self.limits is not None:
            tensordict.set(key, to_acceleration(tensordict.get(key), **self.limits) / scale)
        tensordict = self.ou.add_sample(tensordict, self.eps, is_init=is_init)
        out = tensordict.get(key)
        if self.limits is not None:
            out = from_acceleration(out * scale, **self.limits)
        tensordict.set(key, self.spec[key].project(out))
        return tensordict
