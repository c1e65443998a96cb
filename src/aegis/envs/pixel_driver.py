"""A scripted driver that sees only what the policy sees: the semantic camera frames.

It reads no simulator state. What it knows: its own camera mounts (so a pixel's ray can be
intersected with flat ground), and the commands it gave (so it knows how much it has sped up
or slowed down since the episode began, though not its starting speed, for which it assumes
a per-scenario typical value). From each frame it takes, per image column, the lowest pixel
of a road user (pedestrian, rider, car, truck, bus, motorbike, bicycle) as that road user's
contact with the ground and back-projects it to a point in its own frame (x ahead, y left
[m]). Those points are all it drives by:

- ``car_following``: IDM on the nearest point in its lane and how fast that distance shrinks.
- ``left_turn``: stops and watches the road users ahead-left (where the oncoming stream comes
  from); it turns once, for half a second, nobody there is nearer than 40 m or the nearest
  one is moving away.
- ``dos1``–``dos4``: drives at 8 m/s, at 5 m/s while road users stand or drive near the road
  ahead (the occluders), and brakes for anything in its lane ahead in time to stop short.

It is a reference for how solvable each scenario is from pixels, not a good driver: the card
(``benchmarks/scenario_card.py``) reports what it achieves.
"""

from __future__ import annotations

import math

import numpy as np

from aegis.envs import classes as C
from aegis.envs.camera import CameraSpec
from aegis.envs.scenarios import SCENARIOS

ROAD_USERS = (C.PEDESTRIAN, C.RIDER, C.CAR, C.TRUCK, C.BUS, C.MOTORCYCLE, C.BICYCLE)
#: the starting speed the driver assumes [m/s] (the scenarios start it in these ranges)
ASSUMED_START_SPEED = {"car_following": 4.5, "left_turn": 1.5, "dos": 7.5}


def ground_lookup(cam: CameraSpec) -> np.ndarray:
    """``(H, W, 2)`` ground point [m] (ego frame: x ahead of the box centre, y left) seen
    at the lower edge of each pixel, NaN where that ray does not meet the ground ahead."""
    P, _ = cam.projection(np.zeros(2), 0.0)
    Hg = P[:, [0, 1, 3]]  # ground (x, y, 1) -> pixel (u·z, v·z, z)
    v, u = np.mgrid[0 : cam.height, 0 : cam.width]
    pix = np.stack([u.ravel(), v.ravel() + 0.5, np.ones(u.size)])
    g = np.linalg.solve(Hg, pix)
    depth = P[2] @ np.stack([g[0] / g[2], g[1] / g[2], np.zeros(u.size), np.ones(u.size)])
    xy = (g[:2] / g[2]).T
    xy[depth <= 0.0] = np.nan
    return xy.reshape(cam.height, cam.width, 2)


class PixelDriver:
    """The pixel-only reference driver (see the module docstring).

    Args:
        scenario: scenario name (``car_following``, ``left_turn``, ``dos1`` … ``dos4``).
        cameras: the policy's camera rig, in the order of the frames.
        dt: time between two decisions [s].
        max_accel, max_brake: the env's action scaling [m/s²].
    """

    def __init__(
        self,
        scenario: str,
        cameras: list[CameraSpec],
        *,
        dt: float = 0.1,
        max_accel: float = 3.0,
        max_brake: float = 8.0,
    ) -> None:
        known = SCENARIOS.get(scenario)
        self.family = None if known is None else known.family
        if self.family not in ASSUMED_START_SPEED:
            raise ValueError(f"no pixel driver for scenario {scenario!r}")
        self._ground = np.stack([ground_lookup(c) for c in cameras])  # (n, H, W, 2)
        self.dt, self.max_accel, self.max_brake = dt, max_accel, max_brake
        self.reset()

    def reset(self) -> None:
        """Forget the episode: speed change, tracked distance, the left turn's decision."""
        self.speed_change = 0.0  # [m/s] since the start, from its own commands
        self._gap: float | None = None
        self._closing = 0.0
        self._clear_for = 0
        self._committed = False

    # ------------------------------------------------------------------ perception
    def road_user_points(self, frames: np.ndarray) -> np.ndarray:
        """``(N, 2)`` ground points [m] (x ahead, y left) of road users' lowest pixels, one
        per image column that shows a road user."""
        mask = np.isin(frames, ROAD_USERS)  # (n, H, W)
        h = frames.shape[1]
        seen = mask.any(axis=1)  # (n, W)
        bottom = h - 1 - mask[:, ::-1].argmax(axis=1)  # lowest road-user row per column
        cam, col = seen.nonzero()
        pts = self._ground[cam, bottom[cam, col], col]
        return pts[~np.isnan(pts[:, 0])]

    def _nearest_in(self, pts: np.ndarray, x_max: float, half_width: float) -> float:
        sel = (pts[:, 0] > 0.0) & (pts[:, 0] < x_max) & (np.abs(pts[:, 1]) < half_width)
        return float(pts[sel, 0].min()) if sel.any() else math.inf

    def _track(self, gap: float) -> None:
        """Smoothed closing speed [m/s] of the nearest thing ahead."""
        if self._gap is not None and math.isfinite(gap) and math.isfinite(self._gap):
            self._closing += 0.3 * ((self._gap - gap) / self.dt - self._closing)
        elif not math.isfinite(gap):
            self._closing = 0.0
        self._gap = gap

    # ------------------------------------------------------------------ control
    @property
    def speed(self) -> float:
        """Its belief about its own speed [m/s]."""
        return max(ASSUMED_START_SPEED[self.family] + self.speed_change, 0.0)

    def _clamp(self, accel: float) -> float:
        return min(max(accel, -self.max_brake), self.max_accel)

    def _to_action(self, accel: float) -> float:
        """An acceleration [m/s²] as an action in [-1, 1] (brake and throttle scaled apart)."""
        a = self._clamp(accel)
        return float(a / self.max_accel if a >= 0 else a / self.max_brake)

    def _command(self, accel: float) -> float:
        a = self._clamp(accel)
        # it cannot go slower than standing still
        self.speed_change = max(self.speed_change + a * self.dt, -ASSUMED_START_SPEED[self.family])
        return self._to_action(a)

    def _hold(self, v_target: float, gain: float = 1.5) -> float:
        return gain * (v_target - self.speed)

    def act(self, frames: np.ndarray) -> float:
        """Action in [-1, 1] from this decision's camera frames ``(n_cams, H, W)``."""
        pts = self.road_user_points(frames)
        v = self.speed
        if self.family == "car_following":
            gap = self._nearest_in(pts, 60.0, 1.6)
            self._track(gap)
            if not math.isfinite(gap):
                return self._command(self._hold(10.0))
            a_max, b, s0, headway, v0 = 2.5, 3.0, 3.0, 1.5, 10.0
            s_star = s0 + max(0.0, v * headway + v * self._closing / (2 * math.sqrt(a_max * b)))
            return self._command(a_max * (1 - (v / v0) ** 4 - (s_star / max(gap - 2.25, 0.1)) ** 2))
        if self.family == "left_turn":
            if self._committed:
                return self._command(self._hold(7.0))
            # the nearest road user ahead-left (where the oncoming stream comes from)
            sel = (pts[:, 0] > -2.0) & (pts[:, 0] < 40.0) & (pts[:, 1] > -4.0)
            gap = float(np.hypot(*pts[sel].T).min()) if sel.any() else math.inf
            self._track(gap)
            # clear: nobody there, or the nearest one is moving away (has passed)
            clear = not math.isfinite(gap) or self._closing < -0.5
            self._clear_for = self._clear_for + 1 if clear else 0
            if self._clear_for >= 5:
                self._committed = True  # the stream has passed: go, and do not look back
                return self._command(self.max_accel)
            return self._command(self._hold(0.0, gain=3.0))
        # DOS: cautious speed, brake for anything in its lane ahead
        gap = self._dos_gap(pts)
        self._track(gap)
        return self._command(self._dos_accel(pts, v, gap))

    def _dos_gap(self, pts: np.ndarray) -> float:
        """Distance [m] to the nearest road user in its lane ahead (DOS)."""
        return self._nearest_in(pts, 30.0, 1.3)

    def _dos_accel(self, pts: np.ndarray, v: float, gap: float) -> float:
        """DOS: brake for anything in its lane ahead (``gap`` [m], :meth:`_dos_gap`) in time
        to stop 2 m short; 5 m/s beside road users near the road (the occluders), 8 m/s
        otherwise [m/s²]."""
        if math.isfinite(gap):
            room = gap - 2.25 - 2.0  # front bumper to a 2 m margin [m]
            if room < 1.0:
                return -self.max_brake
            need = v * v / (2.0 * room)
            if need > 1.0:
                return -1.3 * need
        near = self._nearest_in(pts, 25.0, 6.0)
        return 1.5 * ((5.0 if math.isfinite(near) else 8.0) - v)

    def teach(self, frames: np.ndarray, speed: float) -> float:
        """The DOS driver's action in [-1, 1] for these frames ``(n_cams, H, W)`` at the
        ego's true ``speed`` [m/s]: a label for someone else's state (DAgger), a function of
        what the student's cameras and speedometer show, nothing more. No episode state is
        read or changed."""
        if self.family != "dos":
            raise ValueError(f"teach() labels DOS scenarios only, got {self.family!r}")
        pts = self.road_user_points(frames)
        return self._to_action(self._dos_accel(pts, speed, self._dos_gap(pts)))
