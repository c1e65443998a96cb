"""The simulator loop shared by the gymnasium and TorchRL envs.

One step: action → ego speed (SUMO's safety logic off for the ego) → scenario scripts the
actors → ``libsumo.simulationStep`` → world snapshot → collisions, TTC, reward terms →
semantic camera images.
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass, field
from typing import Any

import libsumo
import numpy as np

from aegis.envs import classes as C
from aegis.envs.camera import POLICY_SIZE, CameraSpec, rig
from aegis.envs.geometry import oriented_boxes_overlap
from aegis.envs.raster import Rasteriser
from aegis.envs.scenarios.base import Scenario
from aegis.envs.sumo_scene import scene_for
from aegis.envs.sumo_session import MAX_ACTOR_WIDTH, SumoSession, sumo_yaw
from aegis.envs.world import Actors, EgoState, WorldSnapshot

TTC_MAX = 5.0  # [s] (paper Eq. 4 clips to [0, 5])
DISTANCE_MAX = 100.0  # [m] reported when nothing is in the ego's path
#: observations an actor counts as seen after its last visible pixel (the policy's 3-frame stack)
SEEN_MEMORY = 3
#: the privileged low-dimensional state (:meth:`DrivingCore.state`): the nearest actors it
#: lists, their range [m], and the scales of its positions [m] and speeds [m/s]
STATE_ACTORS, STATE_RANGE, STATE_POS_SCALE, STATE_SPEED_SCALE = 8, 60.0, 30.0, 10.0
#: ego values (speed, progress, time left, TTC, path gap) + 6 per listed actor
STATE_SIZE = 5 + 6 * STATE_ACTORS


def gap_reward(t_gap: float) -> float:
    """Paper Eq. 2 on a time gap ``t_gap`` [s]: [1, 2] s is rewarded, shorter or longer
    gaps penalised (at most −10)."""
    if 1.0 <= t_gap <= 2.0:
        return float(t_gap)
    if t_gap < 1.0:
        return float(max(-1.0 / max(t_gap, 1e-6), -10.0))
    return float(max(-t_gap, -10.0))


def following_reward(
    gap: float,
    speed: float,
    *,
    standstill: float,
    stop_speed: float,
    lead_speed: float = 0.0,
    lagging: bool = False,
) -> float:
    """Our reading of paper Eq. 2 for a bumper ``gap`` [m] at ego ``speed`` [m/s].

    The time gap is the time the ego needs to close the gap down to a ``standstill``
    distance [m], ``(gap − standstill) / speed``, scored by :func:`gap_reward`. A stopped ego
    (below ``stop_speed``) has no time gap: waiting at least ``standstill`` behind a stopped
    lead scores 0, closer −10. (Read literally, ``gap / speed`` → ∞ gives −10 per step to an
    ego that waits safely behind a stopped lead, which makes a −100 crash cheaper than ten
    steps of waiting.) ``lagging``: a stopped ego behind a lead that moves (``lead_speed`` ≥
    ``stop_speed``) is lagging, not waiting: Eq. 2's time gap → ∞, −10 (the ``gap_stopped:
    lagging`` reading; by default it scores 0 too, and stopping is a refuge from the gap term).
    """
    if speed < stop_speed:
        if lagging and lead_speed >= stop_speed:
            return -10.0
        return 0.0 if gap >= standstill else -10.0
    return gap_reward(max(gap - standstill, 0.0) / speed)


@dataclass
class StepInfo:
    """Per-step measurements (all floats are SI units)."""

    ttc: float = TTC_MAX
    distance: float = DISTANCE_MAX
    ego_speed: float = 0.0
    travelled: float = 0.0
    collision: bool = False
    goal: bool = False
    reward_terms: dict[str, float] = field(default_factory=dict)

    def as_dict(self) -> dict[str, Any]:
        return {
            "ttc": self.ttc,
            "distance": self.distance,
            "ego_speed": self.ego_speed,
            "travelled": self.travelled,
            "collision": self.collision,
            "goal": self.goal,
            "reward_terms": dict(self.reward_terms),
        }


class DrivingCore:
    """Runs one scenario in this process's libsumo.

    Args:
        scenario: the scenario instance (owns town, case and config).
        size: policy image size ``(H, W)`` [px].
        attention_size: also render ``attention_pixels`` at this size (None: off).
        instance: also return instance-id images.
        fixed_action: if set, every action is replaced by this value (paper's fixed-action
            evaluation uses throttle 0.6).
        action_repeat: simulation steps per action (HighwayEnv's simulation vs policy
            frequency): the action is held for up to this many SUMO steps, stopping early at
            a collision, the goal or the time limit; the reward and its terms are summed over
            them, the cameras render once, after the last. 1 = act at every 0.1 s step.
    """

    def __init__(
        self,
        scenario: Scenario,
        *,
        size: tuple[int, int] = POLICY_SIZE,
        attention_size: tuple[int, int] | None = None,
        instance: bool = False,
        fixed_action: float | None = None,
        action_repeat: int = 1,
    ) -> None:
        if fixed_action is not None and not -1.0 <= fixed_action <= 1.0:
            raise ValueError(f"fixed_action must be in [-1, 1], got {fixed_action!r}")
        if not isinstance(action_repeat, int) or action_repeat < 1:
            raise ValueError(f"action_repeat must be an int >= 1, got {action_repeat!r}")
        self.action_repeat = action_repeat
        self.scenario = scenario
        self.cfg = scenario.config
        if self.cfg["gap_stopped"] not in ("zero", "lagging"):
            raise ValueError(
                f"gap_stopped must be 'zero' or 'lagging', got {self.cfg['gap_stopped']!r}"
            )
        self.sim = SumoSession(
            scenario.files,
            step_length=self.cfg["step_length"],
            junction_collisions=scenario.pedestrians,
        )
        scene = scene_for(scenario.files)
        self.cameras: list[CameraSpec] = rig(scenario.rig, width=size[1], height=size[0])
        self.raster = Rasteriser(scene, self.cameras)
        self.att_raster = None
        if attention_size is not None:
            att_cams = [c.resized(attention_size[1], attention_size[0]) for c in self.cameras]
            self.att_raster = Rasteriser(scene, att_cams)
        self.instance = instance
        #: instance ids each of the last SEEN_MEMORY observations showed (instance=True)
        self._seen: deque[np.ndarray] = deque(maxlen=SEEN_MEMORY)
        #: switch the 72×128 attention frames off (zeros) once nobody needs them [bool]
        self.render_attention = True
        self.fixed_action = fixed_action
        self.static = scenario.static_actors()
        self._widest = MAX_ACTOR_WIDTH  # [m] of any actor, static ones included
        self.world: WorldSnapshot | None = None
        self.info = StepInfo()
        self.steps = 0
        self._odo0 = 0.0
        self._s_ego = 0.0
        self._s0 = 0.0
        self._person = np.isin(np.arange(C.NUM_CLASSES), C.CLASS_GROUPS["person"])
        #: index in ``world.actors`` of the nearest actor in the ego's path (or None)
        self.lead_index: int | None = None

    # ------------------------------------------------------------------ api
    def reset(self, seed: int) -> tuple[dict[str, np.ndarray], dict[str, Any]]:
        rng = np.random.default_rng(seed)
        self.sim.reset(int(rng.integers(0, 2**31 - 1)))
        self.scenario.populate(self.sim, rng)
        self.static = self.scenario.static_actors()
        self._widest = max([MAX_ACTOR_WIDTH, *self.static.width.tolist()])
        self.sim.step()
        self.steps = 0
        self._seen.clear()
        self._read_world()
        self._odo0 = self._travelled
        self._s0 = self._s_ego
        self.info = self._measure(collided=False)
        return self._observe(), self.info.as_dict()

    def step(self, action: float) -> tuple[dict[str, np.ndarray], float, bool, bool, dict]:
        if self.world is None:
            raise RuntimeError("call reset() before step()")
        a = self.fixed_action if self.fixed_action is not None else float(action)
        if not math.isfinite(a):
            raise ValueError(f"action must be finite, got {action!r}")
        a = min(max(a, -1.0), 1.0)
        w = self.cfg["reward"]
        reward, summed = 0.0, None
        for _ in range(self.action_repeat):
            self._sim_step(a)
            terms = self.info.reward_terms
            reward += float(sum(w[k] * terms[k] for k in terms))
            summed = dict(terms) if summed is None else {k: summed[k] + terms[k] for k in terms}
            terminated = self.info.collision or self.info.goal
            truncated = (not terminated) and self.steps >= self.cfg["time_limit"]
            if terminated or truncated:
                break
        if truncated:  # the time limit: a term of its own (0 in the printed Eq. 1)
            summed["timeout"] = 1.0
            reward += float(w["timeout"])
        self.info.reward_terms = summed
        return self._observe(), reward, terminated, truncated, self.info.as_dict()

    def _sim_step(self, a: float) -> None:
        """One SUMO step under action ``a`` in [−1, 1]; updates ``world`` and ``info``."""
        e = self.cfg["ego"]
        acc = a * (e["max_accel"] if a >= 0 else e["max_brake"])
        v = min(max(self.world.ego.speed + acc * self.sim.step_length, 0.0), e["max_speed"])
        libsumo.vehicle.setSpeed("ego", v)
        self.scenario.control(self.sim, self.world, self.steps)
        self.sim.step()
        self.steps += 1
        sumo_hit = self.sim.ego_collided()
        self._read_world()
        self.info = self._measure(collided=sumo_hit)

    def close(self) -> None:
        self.sim.close()

    # ------------------------------------------------------------------ internals
    def _read_world(self) -> None:
        res, actors = self.sim.read()
        yaw = sumo_yaw(res[libsumo.VAR_ANGLE])
        fx, fy = res[libsumo.VAR_POSITION]
        length, width = 4.5, 1.8
        xy = np.array((fx - 0.5 * length * math.cos(yaw), fy - 0.5 * length * math.sin(yaw)))
        ego = EgoState(xy, yaw, float(res[libsumo.VAR_SPEED]), length, width)
        actors = Actors.concat([actors, self.static])
        self.world = WorldSnapshot(self.sim.time, ego, actors)
        self._travelled = float(res[libsumo.VAR_DISTANCE])
        if self.steps == 0:
            self._s_ego = float(self.scenario.path.project(xy[None])[0][0])
        else:
            self._s_ego = self.scenario.path.project_near(xy, self._s_ego)

    def _path_gap(self, d2: np.ndarray) -> tuple[float, float]:
        """(bumper gap [m], closing speed [m/s]) to the nearest actor in the ego's path;
        ``d2``: squared centre distances of the actors to the ego [m²]."""
        a, ego = self.world.actors, self.world.ego
        self.lead_index = None
        if not len(a):
            return DISTANCE_MAX, 0.0
        path = self.scenario.path
        # broad phase: within range, and maybe within the widest lateral threshold of the
        # path (a raster look-up; most actors drive elsewhere). The reach is the widest actor
        # type's unless a scenario's static actor is wider, so one raster serves.
        reach = 0.5 * (ego.width + self._widest) + 0.3
        cand = ((d2 < DISTANCE_MAX**2) & path.maybe_within(a.xy, reach)).nonzero()[0]
        if cand.size == 0:
            return DISTANCE_MAX, 0.0
        s, d = path.project(a.xy[cand])
        # the few candidates one by one: Python floats beat a dozen array operations here
        best, lead, s_lead = math.inf, -1, 0.0
        half_w, half_l = 0.5 * ego.width, 0.5 * ego.length
        for j, sj, dj in zip(cand.tolist(), s.tolist(), d.tolist(), strict=True):
            ahead = sj - self._s_ego
            if abs(dj) < half_w + 0.5 * a.width[j] + 0.3 and abs(ahead - 50.0) < 50.0:
                gap = ahead - (half_l + 0.5 * a.length[j])
                if gap < best:
                    best, lead, s_lead = gap, j, sj
        if lead < 0:
            return DISTANCE_MAX, 0.0
        self.lead_index = lead
        v_front = a.speed[lead] * math.cos(a.yaw[lead] - path.heading_at(s_lead))
        return float(max(best, 0.0)), float(ego.speed - v_front)

    def _measure(self, *, collided: bool) -> StepInfo:
        ego, a = self.world.ego, self.world.actors
        hit = bool(collided)
        d2 = None
        if len(a):
            dxy = a.xy - ego.xy
            d2 = np.add.reduce(dxy * dxy, axis=1)  # (the ufunc skips .sum()'s Python layer)
        if d2 is not None and not hit:
            # broad phase on bounding circles, then the separating-axis test
            r = a.foot_radius() + 0.5 * math.hypot(ego.length, ego.width)
            near = (d2 < r * r).nonzero()[0]
            if near.size:
                box = (float(ego.xy[0]), float(ego.xy[1]), ego.yaw, ego.length, ego.width)
                xy, yaw, lng, wid = a.xy.tolist(), a.yaw.tolist(), a.length, a.width
                hit = any(
                    oriented_boxes_overlap(box, (*xy[j], yaw[j], float(lng[j]), float(wid[j])))
                    for j in near.tolist()
                )
        gap, closing = self._path_gap(d2)
        ttc = TTC_MAX if closing <= 1e-6 else min(max(gap / closing, 0.0), TTC_MAX)
        travelled = self._travelled - self._odo0
        gd = self.cfg["goal_distance"]
        goal = (not hit) and (
            travelled >= gd if gd is not None else self._s_ego >= self.scenario.goal_s()
        )
        stopped = ego.speed < self.cfg["stop_speed"]
        lagging = self.cfg["gap_stopped"] == "lagging"
        r_gap = -10.0 if lagging else 0.0  # no lead within range: lost it, or lagging
        if gap < DISTANCE_MAX:
            r_gap = following_reward(
                gap,
                ego.speed,
                standstill=self.cfg["standstill_gap"],
                stop_speed=self.cfg["stop_speed"],
                lead_speed=ego.speed - closing,
                lagging=lagging,
            )
        terms = {
            "goal": float(goal),
            "collision": float(hit),
            "idle": float(stopped),
            "gap": r_gap,
            "speed": ego.speed,  # [m/s]: the authors' +v/8 per step (weight 0 in Eq. 1)
            # [s] ≤ 0: how far the TTC is below its 5 s clip, 0 when nothing closes within
            # 5 s; a brake that opens the TTC pays at once (weight 0 in Eq. 1)
            "ttc": ttc - TTC_MAX,
            "timeout": 0.0,  # set by step() when the time limit ends the episode
        }
        return StepInfo(ttc, gap, ego.speed, travelled, hit, goal, terms)

    def _observe(self) -> dict[str, np.ndarray]:
        ego, actors = self.world.ego, self.world.actors
        obs: dict[str, np.ndarray] = {}
        if self.instance:
            obs["pixels"], obs["instance"] = self.raster.render(ego, actors, instance=True)
            self._seen.append(np.unique(obs["instance"]))
        else:
            obs["pixels"] = self.raster.render(ego, actors)
        if self.att_raster is not None and self.render_attention:
            if self.instance:
                obs["attention_pixels"], obs["attention_instance"] = self.att_raster.render(
                    ego, actors, instance=True
                )
            else:
                obs["attention_pixels"] = self.att_raster.render(ego, actors)
        elif self.att_raster is not None:
            n = len(self.att_raster.cameras)
            cam = self.att_raster.cameras[0]
            obs["attention_pixels"] = np.zeros((n, cam.height, cam.width), np.uint8)
        return obs

    def state(self) -> np.ndarray:
        """The privileged low-dimensional state of the current step, float32
        ``(STATE_SIZE,)``, for a critic used only in training (asymmetric actor-critic,
        Pinto et al. 2018; the policy never reads it): the ego's speed / 10 m/s, its
        progress to the goal (0 at the start, 1 at the goal), the share of the time limit
        left, TTC / 5 s and the path gap / 100 m; then the :data:`STATE_ACTORS` nearest
        actors within :data:`STATE_RANGE` (nearest first, parked and hidden ones included),
        each ``[1, x, y, v_x, v_y, person]``: position / 30 m and velocity / 10 m/s in the
        ego's frame (x forward, y left); absent slots are zeros."""
        ego, a = self.world.ego, self.world.actors
        gd = self.cfg["goal_distance"]
        span = gd if gd is not None else self.scenario.goal_s() - self._s0
        out = np.zeros(STATE_SIZE, np.float32)
        out[:5] = (
            ego.speed / STATE_SPEED_SCALE,
            (self._travelled - self._odo0) / max(span, 1e-6),
            1.0 - self.steps / self.cfg["time_limit"],
            self.info.ttc / TTC_MAX,
            min(self.info.distance, DISTANCE_MAX) / DISTANCE_MAX,
        )
        if not len(a):
            return out
        d = a.xy - ego.xy
        d2 = np.add.reduce(d * d, axis=1)
        near = np.argsort(d2)[:STATE_ACTORS]
        near = near[d2[near] < STATE_RANGE**2]
        c, s_ = math.cos(ego.yaw), math.sin(ego.yaw)
        dx, dy = d[near, 0], d[near, 1]
        rel = a.yaw[near] - ego.yaw
        v = a.speed[near]
        rows = np.stack(
            [
                np.ones(len(near)),
                (c * dx + s_ * dy) / STATE_POS_SCALE,
                (-s_ * dx + c * dy) / STATE_POS_SCALE,
                v * np.cos(rel) / STATE_SPEED_SCALE,
                v * np.sin(rel) / STATE_SPEED_SCALE,
                self._person[a.cls[near]],
            ],
            axis=1,
        )
        out[5 : 5 + rows.size] = rows.reshape(-1)
        return out

    def seen_actors(self) -> np.ndarray:
        """Mask over ``world.actors``: shown by a camera in one of the last
        :data:`SEEN_MEMORY` observations (needs ``instance=True``)."""
        if not self.instance:
            raise ValueError("seen_actors needs a DrivingCore with instance=True")
        ids = np.concatenate(list(self._seen)) if self._seen else np.zeros(0, np.int64)
        return np.isin(self.world.actors.inst, ids)

    def expert_action(self, *, seen_only: bool = False) -> float:
        """The scenario's scripted driver on the current state; ``seen_only``: the DOS
        driver that counts only the actors the cameras showed (:meth:`seen_actors`)."""
        if seen_only:
            return self.scenario.expert_action(self.world, self._s_ego, seen=self.seen_actors())
        return self.scenario.expert_action(self.world, self._s_ego)

    def bev(self) -> np.ndarray:
        return self.raster.bev(self.world.ego, self.world.actors, ego_class=C.OTHER)
