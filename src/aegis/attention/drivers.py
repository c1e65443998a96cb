"""Human-like drivers for the synthetic participants (the behaviour-cloning demonstrations).

Each wraps the scenario's scripted driver (IDM following, gap acceptance, cautious occlusion
handling) with the participant's reaction delay, action noise and caution.
"""

from __future__ import annotations

import collections

import numpy as np

from aegis.attention.observers import Participant
from aegis.envs.core import DrivingCore


class HumanDriver:
    """Delayed, noisy, more or less cautious version of the scripted driver.

    Args:
        participant: parameters (``reaction`` [s], ``action_noise``, ``caution``).
        step_length: control period [s].
        seed: seed of the driver's noise.
    """

    def __init__(
        self, participant: Participant, *, step_length: float = 0.1, seed: int = 0
    ) -> None:
        self.p = participant
        self.delay = max(0, round(participant.reaction / step_length))
        self.rng = np.random.default_rng(seed)
        self.reset()

    def reset(self) -> None:
        self._queue: collections.deque[float] = collections.deque([0.0] * self.delay)

    def act(self, core: DrivingCore) -> float:
        a = core.expert_action()
        if a > 0:
            a *= self.p.caution
        self._queue.append(a)
        out = self._queue.popleft() + self.rng.normal(0.0, self.p.action_noise)
        return float(np.clip(out, -1.0, 1.0))
