"""Simulated gaze observers — SYNTHETIC stand-ins for the paper's 20 VR participants.

Each observer picks a fixation target every 0.2–0.6 s from what is visible in its cameras,
using privileged simulator state (instance ids, distances, TTC) that the attention network
never sees: task-relevant objects (the lead / in-path vehicle, oncoming and crossing
traffic, pedestrians) by priority × urgency, a default fixation on the road ahead, and a
personal bias (e.g. watching the roadside fence). It follows a moving target while fixating
(smooth pursuit), jumps between targets (saccades) and adds headset tracker noise of
0.5–1.1° (the HTC VIVE Pro Eye's accuracy). Everything it produces is labelled synthetic.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

import numpy as np

from aegis.envs import classes as C
from aegis.envs.camera import CameraSpec

ROADSIDE = (C.FENCE, C.VEGETATION, C.BUILDING, C.WALL, C.GUARD_RAIL, C.POLE)


@dataclass(frozen=True)
class Participant:
    """One synthetic participant's parameters (units in brackets).

    Attributes:
        pid: participant index 0..19.
        w_vehicle, w_pedestrian: priority of visible vehicles / pedestrians.
        w_lead: extra priority of the in-path (lead / closest) actor.
        w_road: priority of the default fixation on the road ahead.
        w_roadside: personal bias toward roadside objects (fences, trees, buildings).
        urgency: how strongly closeness raises a target's priority.
        fixation: mean fixation duration [s] (drawn in [0.2, 0.6]).
        noise_deg: tracker noise standard deviation [deg] (0.5–1.1).
        temperature: randomness of target choice (softmax temperature).
        reaction: driver reaction delay [s].
        action_noise: driver action noise (std of the command in [-1, 1]).
        caution: driver target-speed scaling (< 1 cautious, > 1 hurried).
    """

    pid: int
    w_vehicle: float
    w_pedestrian: float
    w_lead: float
    w_road: float
    w_roadside: float
    urgency: float
    fixation: float
    noise_deg: float
    temperature: float
    reaction: float
    action_noise: float
    caution: float


def participants(n: int = 20, seed: int = 2025) -> list[Participant]:
    """The fixed, documented table of ``n`` synthetic participants (seeded)."""
    rng = np.random.default_rng(seed)
    out = []
    for i in range(n):
        roadside = 0.15 if i % 5 else 1.2  # every fifth participant watches the roadside
        out.append(
            Participant(
                pid=i,
                w_vehicle=float(rng.uniform(1.0, 2.0)),
                w_pedestrian=float(rng.uniform(1.5, 3.0)),
                w_lead=float(rng.uniform(0.5, 2.0)),
                w_road=float(rng.uniform(0.6, 1.4)),
                w_roadside=float(roadside * rng.uniform(0.5, 1.5)),
                urgency=float(rng.uniform(1.0, 3.0)),
                fixation=float(rng.uniform(0.25, 0.5)),
                noise_deg=float(rng.uniform(0.5, 1.1)),
                temperature=float(rng.uniform(0.3, 0.8)),
                reaction=float(rng.uniform(0.2, 0.5)),
                action_noise=float(rng.uniform(0.02, 0.1)),
                caution=float(rng.uniform(0.85, 1.1)),
            )
        )
    return out


def participant_table() -> list[dict]:
    return [asdict(p) for p in participants()]


class GazeObserver:
    """Produces one gaze point per frame for one participant.

    Args:
        participant: the participant's parameters.
        cameras: the attention cameras (72×128) of the rig.
        step_length: frame period [s].
        seed: seed of the observer's own generator.
    """

    def __init__(
        self,
        participant: Participant,
        cameras: list[CameraSpec],
        *,
        step_length: float = 0.1,
        seed: int = 0,
    ) -> None:
        self.p = participant
        self.cameras = cameras
        self.dt = step_length
        self.rng = np.random.default_rng(seed)
        self.front = 1 if len(cameras) == 3 else 0
        self.reset()

    def reset(self) -> None:
        self._target: tuple[str, int] | None = None
        self._left = 0.0
        self._offset = np.zeros(2)

    def _choose(
        self,
        visible: dict[int, tuple[int, np.ndarray, int]],
        lead_inst: int | None,
        dist: dict[int, float],
        has_roadside: list[bool],
    ) -> tuple[str, int]:
        p = self.p
        names, scores = [("road", self.front)], [p.w_road]
        for inst, (cls, _, _) in visible.items():
            w = p.w_pedestrian if cls == C.PEDESTRIAN else p.w_vehicle
            closeness = max(0.0, 1.0 - dist.get(inst, 50.0) / 50.0)
            w *= 1.0 + p.urgency * closeness
            if inst == lead_inst:
                w += p.w_lead
            names.append(("actor", inst))
            scores.append(w)
        for k, ok in enumerate(has_roadside):
            if ok:
                names.append(("roadside", k))
                scores.append(p.w_roadside / max(1, len(has_roadside)))
        s = np.asarray(scores) / p.temperature
        prob = np.exp(s - s.max())
        prob /= prob.sum()
        return names[int(self.rng.choice(len(names), p=prob))]

    def road_point(self, cam: CameraSpec) -> np.ndarray:
        """Image point [px] of the road ~20 m ahead (the default fixation)."""
        th = np.radians(cam.pitch)
        z = 20.0
        v = (
            cam.focal
            * (cam.mount_height * np.cos(th) - z * np.sin(th))
            / (z * np.cos(th) + cam.mount_height * np.sin(th))
            + (cam.height - 1) / 2
        )
        return np.array([(cam.width - 1) / 2, v])

    def step(
        self,
        classes: np.ndarray,
        instance: np.ndarray,
        *,
        lead_inst: int | None,
        dist: dict[int, float],
    ) -> tuple[int, np.ndarray]:
        """One frame: returns ``(camera index, gaze (x, y) normalised to [0, 1])``.

        Args:
            classes: class ids of the attention cameras ``(n_cam, H, W)``.
            instance: instance ids ``(n_cam, H, W)``.
            lead_inst: instance id of the in-path actor (privileged), if any.
            dist: distance [m] from the ego per actor instance id (privileged).
        """
        visible: dict[int, tuple[int, np.ndarray, int]] = {}
        for k in range(instance.shape[0]):
            ids, counts = np.unique(instance[k], return_counts=True)
            for inst, cnt in zip(ids.tolist(), counts.tolist(), strict=True):
                if inst == 0 or cnt < 2 or (inst in visible and visible[inst][2] >= cnt):
                    continue
                ys, xs = np.nonzero(instance[k] == inst)
                cls = int(classes[k, ys[0], xs[0]])
                visible[inst] = (cls, np.array([xs.mean(), ys.mean(), k]), cnt)
        has_roadside = [bool(np.isin(classes[k], ROADSIDE).any()) for k in range(len(classes))]
        self._left -= self.dt
        lost = (
            self._target is not None
            and self._target[0] == "actor"
            and self._target[1] not in visible
        )
        if self._target is None or self._left <= 0 or lost:
            self._target = self._choose(visible, lead_inst, dist, has_roadside)
            self._left = float(np.clip(self.rng.normal(self.p.fixation, 0.08), 0.2, 0.6))
            self._offset = self.rng.normal(0.0, 1.5, size=2)  # where on the target [px]
            if self._target[0] == "roadside":
                k = self._target[1]
                ys, xs = np.nonzero(np.isin(classes[k], ROADSIDE))
                j = int(self.rng.integers(len(xs)))
                self._roadside = np.array([xs[j], ys[j]], dtype=np.float64)
        kind, ref = self._target
        if kind == "actor":
            x, y, k = visible[ref][1]
            k = int(k)
            point = np.array([x, y])
        elif kind == "roadside":
            k, point = ref, self._roadside
        else:
            k, point = ref, self.road_point(self.cameras[ref])
        cam = self.cameras[k]
        noise = self.rng.normal(0.0, self.p.noise_deg * cam.pixels_per_degree(), size=2)
        g = point + self._offset + noise
        g = np.clip(g, 0.0, [cam.width - 1, cam.height - 1])
        return k, g / np.array([cam.width - 1, cam.height - 1])


def privileged_inputs(core) -> tuple[int | None, dict[int, float]]:
    """What an observer reads of the simulator (``core``: an
    :class:`~aegis.envs.core.DrivingCore`): the in-path actor's instance id (or None) and
    every actor's distance from the ego [m] by instance id."""
    a = core.world.actors
    lead = None if core.lead_index is None else int(a.inst[core.lead_index])
    dist = {
        int(i): float(d)
        for i, d in zip(a.inst, np.linalg.norm(a.xy - core.world.ego.xy, axis=1), strict=True)
    }
    return lead, dist
