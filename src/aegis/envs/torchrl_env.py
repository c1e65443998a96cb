"""TorchRL interface: an :class:`~torchrl.envs.EnvBase` with complete specs.

Keys of every step: ``pixels`` (uint8 class ids, (n_cameras, 45, 80)), ``ttc`` [s],
``ego_speed`` [m/s], ``distance`` [m], ``travelled`` [m], ``collision``, ``goal``, and the
reward terms under ``("reward_terms", name)``; plus ``reward``, ``done``, ``terminated``,
``truncated``. ``attention_pixels`` (72×128) is added with ``attention=True``;
``expert_action`` — the scenario's scripted driver on the current state (privileged; for
replay warm-up and demonstrations) — with ``expert=True``; ``state`` — the privileged
low-dimensional state (:meth:`~aegis.envs.core.DrivingCore.state`, for a critic used only in
training) — with ``state=True``.
"""

from __future__ import annotations

from collections import OrderedDict
from collections.abc import Sequence
from typing import Any

import numpy as np
import torch
from tensordict import TensorDict, TensorDictBase
from torchrl.data import Bounded, Categorical, Composite, Unbounded
from torchrl.envs import EnvBase

from aegis.envs import classes as C
from aegis.envs.camera import ATTENTION_SIZE, POLICY_SIZE
from aegis.envs.core import (
    DISTANCE_MAX,
    STATE_SIZE,
    TTC_MAX,
    DrivingCore,
)
from aegis.envs.pixel_driver import PixelDriver
from aegis.envs.scenarios import make_scenario, scenario_class

REWARD_TERMS = ("goal", "collision", "idle", "gap", "speed", "timeout", "ttc")
#: towns whose scenario (parsed net, geometry) a multi-town env keeps for its next visit
SCENARIO_CACHE = 16
#: who labels ``expert_action`` (AegisEnv ``teacher``)
TEACHERS = ("scripted", "seen", "pixels")


class AegisEnv(EnvBase):
    """A scenario as a TorchRL environment (unbatched; one per process — use
    ``ParallelEnv`` or multi-process collectors for more).

    Args:
        scenario: scenario name.
        town: ``"train"``, ``"test"`` or an int seed of a drawn town — or a list of them:
            then every reset draws one of them (uniformly, from the env's seeded generator)
            and a town switch rebuilds the scenario and restarts libsumo on its net
            (:meth:`town_switches` counts them; docs/scenarios.md says what one costs).
        case: DOS case index or ``"train"`` / ``"eval"``.
        config: scenario config overrides.
        fixed_action: replace actions by this value (fixed-action evaluation).
        attention: also emit ``attention_pixels`` at 72×128.
        expert: also emit ``expert_action``, the teacher's action in [−1, 1].
        teacher: who labels ``expert_action``: ``"scripted"`` (the scenario's scripted
            driver, privileged simulator state: it sees through occluders), ``"seen"``
            (DOS only: the same driver counting only the actors the cameras showed in the
            last 3 observations, and slowing near the conflict point; see
            :meth:`~aegis.envs.scenarios.dos_common.DOSScenario.expert_action`) or ``"pixels"``
            (DOS only: :meth:`~aegis.envs.pixel_driver.PixelDriver.teach` on this step's
            camera frames and the true ego speed — what the policy itself observes).
        action_repeat: SUMO steps per action (see :class:`~aegis.envs.core.DrivingCore`).
        state: also emit ``state``, the privileged low-dimensional state
            (:data:`~aegis.envs.core.STATE_SIZE` values) a training-only critic reads.
        device: torch device of the emitted tensors.
    """

    def __init__(
        self,
        scenario: str = "left_turn",
        *,
        town: str | int | Sequence[str | int] = "train",
        case: int | str | None = None,
        config: dict[str, Any] | None = None,
        fixed_action: float | None = None,
        attention: bool = False,
        expert: bool = False,
        teacher: str = "scripted",
        action_repeat: int = 1,
        state: bool = False,
        device: str | torch.device = "cpu",
    ) -> None:
        if teacher not in TEACHERS:
            raise ValueError(f"teacher must be one of {TEACHERS}, got {teacher!r}")
        if teacher in ("pixels", "seen") and scenario_class(scenario).family != "dos":
            raise ValueError(f"the {teacher} teacher labels DOS scenarios only, got {scenario!r}")
        super().__init__(device=device, batch_size=torch.Size([]))
        self.scenario_name = scenario
        self.towns: list[str | int] = (
            list(town) if isinstance(town, (list, tuple, range)) else [town]
        )
        if not self.towns:
            raise ValueError("town must not be an empty list")
        self._scenario_args = {"case": case, "config": config}
        self._core_args = {
            "fixed_action": fixed_action,
            "attention_size": ATTENTION_SIZE if attention else None,
            "action_repeat": action_repeat,
            "instance": expert and teacher == "seen",
        }
        self._town = self.towns[0]
        self.scenario = make_scenario(scenario, town=self._town, **self._scenario_args)
        self.core = DrivingCore(self.scenario, **self._core_args)
        self.town_switches = 0
        #: scenarios of towns driven before (their nets parsed), most recent last
        self._scenarios: OrderedDict[str | int, Any] = OrderedDict()
        self._seen_teacher = expert and teacher == "seen"
        self.attention = attention
        self.expert = expert
        self.emit_state = bool(state)
        self._pixel_teacher = (
            PixelDriver(scenario, self.core.cameras) if teacher == "pixels" else None
        )
        n = len(self.core.cameras)
        f32 = torch.float32
        obs = {
            "pixels": Bounded(0, C.NUM_CLASSES - 1, (n, *POLICY_SIZE), dtype=torch.uint8),
            "ttc": Bounded(0.0, TTC_MAX, (1,), dtype=f32),
            "ego_speed": Unbounded((1,), dtype=f32),
            "distance": Bounded(0.0, DISTANCE_MAX, (1,), dtype=f32),
            "travelled": Unbounded((1,), dtype=f32),
            "collision": Categorical(2, (1,), dtype=torch.bool),
            "goal": Categorical(2, (1,), dtype=torch.bool),
            "reward_terms": Composite({k: Unbounded((1,), dtype=f32) for k in REWARD_TERMS}),
        }
        if attention:
            obs["attention_pixels"] = Bounded(
                0, C.NUM_CLASSES - 1, (n, *ATTENTION_SIZE), dtype=torch.uint8
            )
        if expert:
            obs["expert_action"] = Bounded(-1.0, 1.0, (1,), dtype=f32)
        if state:
            obs["state"] = Unbounded((STATE_SIZE,), dtype=f32)
        self.observation_spec = Composite(obs)
        self.action_spec = Bounded(-1.0, 1.0, (1,), dtype=f32)
        self.reward_spec = Unbounded((1,), dtype=f32)
        self.done_spec = Composite(
            done=Categorical(2, (1,), dtype=torch.bool),
            terminated=Categorical(2, (1,), dtype=torch.bool),
            truncated=Categorical(2, (1,), dtype=torch.bool),
        )
        self._rng = np.random.default_rng()

    _SCALARS = ("ttc", "ego_speed", "distance", "travelled")

    def _obs_td(self, obs: dict[str, np.ndarray], info: dict[str, Any]) -> dict[str, Any]:
        # one numpy vector → one tensor, then views: far cheaper than a tensor per scalar
        terms = info["reward_terms"]
        vec = torch.from_numpy(
            np.array(
                [
                    info["ttc"],
                    info["ego_speed"],
                    min(info["distance"], DISTANCE_MAX),
                    info["travelled"],
                    *(terms[k] for k in REWARD_TERMS),
                ],
                dtype=np.float32,
            )
        ).to(self.device)
        flags = torch.tensor(
            [[info["collision"]], [info["goal"]]], dtype=torch.bool, device=self.device
        )
        parts = vec.split(1)  # (1,) views, one call
        n = len(self._SCALARS)
        out: dict[str, Any] = dict(zip(self._SCALARS, parts[:n], strict=True))
        out["reward_terms"] = dict(zip(REWARD_TERMS, parts[n:], strict=True))
        out["pixels"] = torch.from_numpy(obs["pixels"]).to(self.device)
        out["collision"], out["goal"] = flags.unbind(0)
        if self.attention:
            out["attention_pixels"] = torch.from_numpy(obs["attention_pixels"]).to(self.device)
        if self.emit_state:
            out["state"] = torch.from_numpy(self.core.state()).to(self.device)
        if self.expert:
            if self._pixel_teacher is None:
                a = self.core.expert_action(seen_only=self._seen_teacher)
            else:
                a = self._pixel_teacher.teach(obs["pixels"], info["ego_speed"])
            out["expert_action"] = torch.tensor([a], dtype=torch.float32, device=self.device)
        return out

    @property
    def town(self) -> str | int:
        """The town the current episode drives in."""
        return self._town

    def set_town(self, town: str | int) -> None:
        """Drive every episode from now on in ``town`` (an evaluation's own town list)."""
        self.towns = [town]
        if town != self._town:
            self._switch_town(town)

    def _switch_town(self, town: str | int) -> None:
        """Drive in ``town`` from the next reset on: a new scenario on its net, and libsumo
        restarted on it (one simulation per process)."""
        render = self.core.render_attention
        self.core.close()
        self._scenarios[self._town] = self.scenario
        self._scenarios.move_to_end(self._town)
        while len(self._scenarios) > SCENARIO_CACHE:
            self._scenarios.popitem(last=False)
        cached = self._scenarios.pop(town, None)
        self.scenario = cached or make_scenario(
            self.scenario_name, town=town, **self._scenario_args
        )
        self.core = DrivingCore(self.scenario, **self._core_args)
        self.core.render_attention = render
        self._town = town
        self.town_switches += 1

    def _reset(self, tensordict: TensorDictBase | None = None, **kwargs) -> TensorDictBase:
        if len(self.towns) > 1:
            town = self.towns[int(self._rng.integers(len(self.towns)))]
            if town != self._town:
                self._switch_town(town)
        #: the core's seed of this episode: with the actions, it replays the episode exactly
        self.episode_seed = int(self._rng.integers(0, 2**31 - 1))
        obs, info = self.core.reset(self.episode_seed)
        d = self._obs_td(obs, info)
        false = torch.zeros(1, dtype=torch.bool, device=self.device)
        d.update(done=false, terminated=false.clone(), truncated=false.clone())
        return TensorDict(d, batch_size=[], device=self.device)

    def _step(self, tensordict: TensorDictBase) -> TensorDictBase:
        action = float(tensordict.get("action").reshape(-1)[0])
        obs, reward, terminated, truncated, info = self.core.step(action)
        d = self._obs_td(obs, info)
        dev = self.device
        d["reward"] = torch.tensor([reward], dtype=torch.float32, device=dev)
        flags = torch.tensor(
            [[terminated], [truncated], [terminated or truncated]], dtype=torch.bool, device=dev
        )
        d["terminated"], d["truncated"], d["done"] = flags.unbind(0)
        return TensorDict(d, batch_size=[], device=dev)

    def set_render_attention(self, on: bool) -> None:
        """Render the 72×128 human-attention frames (``attention_pixels``) or stop (zeros)."""
        self.core.render_attention = bool(on)

    def _set_seed(self, seed: int | None) -> None:
        self._rng = np.random.default_rng(seed)

    def close(self, *, raise_if_closed: bool = True) -> None:
        self.core.close()
        try:
            super().close(raise_if_closed=raise_if_closed)
        except TypeError:  # older signature
            super().close()
