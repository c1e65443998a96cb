"""Pinhole cameras mounted on the ego and their projection matrices."""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import cached_property

import numpy as np

#: the policy's camera frame and the human-attention network's, (H, W) [px]
POLICY_SIZE = (45, 80)
ATTENTION_SIZE = (72, 128)


@dataclass(frozen=True)
class CameraSpec:
    """A pinhole camera rigidly mounted on the ego.

    Attributes:
        name: key of this camera's image.
        yaw: mounting yaw relative to the ego heading [deg], left positive.
        width, height: image size [px].
        hfov: horizontal field of view [deg].
        mount_height: height above ground [m].
        forward: mounting position along the ego heading from the box centre [m].
        pitch: [deg], negative looks down.
    """

    name: str = "front"
    yaw: float = 0.0
    width: int = 80
    height: int = 45
    hfov: float = 90.0
    mount_height: float = 1.5
    forward: float = 0.5
    pitch: float = -5.0

    def __post_init__(self) -> None:
        if self.width < 2 or self.height < 2:
            raise ValueError(f"camera size must be >= 2 px, got {self.width!r}x{self.height!r}")
        if not 10.0 <= self.hfov <= 170.0:
            raise ValueError(f"hfov must be in [10, 170] deg, got {self.hfov!r}")

    @cached_property
    def focal(self) -> float:
        """Focal length [px] (square pixels)."""
        return float(0.5 * self.width / np.tan(np.radians(self.hfov) / 2.0))

    @property
    def intrinsics(self) -> np.ndarray:
        f = self.focal
        return np.array(
            [[f, 0.0, (self.width - 1) / 2.0], [0.0, f, (self.height - 1) / 2.0], [0, 0, 1.0]]
        )

    def pixels_per_degree(self) -> float:
        """Pixels per visual degree at the image centre [px/deg]."""
        return float(self.focal * np.tan(np.radians(1.0)))

    def resized(self, width: int, height: int) -> CameraSpec:
        """Same mount and FOV at another image size."""
        return CameraSpec(
            self.name,
            self.yaw,
            width,
            height,
            self.hfov,
            self.mount_height,
            self.forward,
            self.pitch,
        )

    def projection(self, ego_xy: np.ndarray, ego_yaw: float) -> tuple[np.ndarray, np.ndarray]:
        """Projection ``P = K [R | −R C]`` (3×4: world point → homogeneous pixel
        (u·z, v·z, z), z the depth [m]) and the camera centre ``C`` [m]; ``R``'s rows are
        x right, y down, z forward. Scalar arithmetic: the 3×3 products cost more as numpy
        calls than they compute."""
        yaw_mount, ct, st, f, u0, v0 = self._constants
        yaw = ego_yaw + yaw_mount
        cy, sy = math.cos(yaw), math.sin(yaw)
        ey = float(ego_yaw)
        cx_, cy_ = (
            float(ego_xy[0]) + self.forward * math.cos(ey),
            float(ego_xy[1]) + (self.forward * math.sin(ey)),
        )
        cz_ = self.mount_height
        # rows of R: right = (sin, −cos, 0); down = −(−sinθ·forward + cosθ·up); optical
        # axis = cosθ·forward + sinθ·up (forward = (cos, sin, 0) at the camera yaw)
        r0 = (sy, -cy, 0.0)
        r1 = (st * cy, st * sy, -ct)
        r2 = (ct * cy, ct * sy, st)
        t = [-(r[0] * cx_ + r[1] * cy_ + r[2] * cz_) for r in (r0, r1, r2)]
        P = np.array(
            [
                [f * r0[0] + u0 * r2[0], f * r0[1] + u0 * r2[1], u0 * r2[2], f * t[0] + u0 * t[2]],
                [
                    f * r1[0] + v0 * r2[0],
                    f * r1[1] + v0 * r2[1],
                    f * r1[2] + v0 * r2[2],
                    f * t[1] + v0 * t[2],
                ],
                [r2[0], r2[1], r2[2], t[2]],
            ]
        )
        return P, np.array((cx_, cy_, cz_))

    @cached_property
    def _constants(self) -> tuple[float, ...]:
        """Mount yaw [rad], cos and sin of the pitch, focal length and principal point [px]."""
        th = math.radians(self.pitch)
        return (
            math.radians(self.yaw),
            math.cos(th),
            math.sin(th),
            self.focal,
            (self.width - 1) / 2.0,
            (self.height - 1) / 2.0,
        )

    def sky_mask(self) -> np.ndarray:
        """``(H, W)`` bool: pixels whose rays point at or above the horizon (flat ground)."""
        kinv = np.linalg.inv(self.intrinsics)
        v, u = np.mgrid[0 : self.height, 0 : self.width]
        rays = kinv @ np.stack([u.ravel(), v.ravel(), np.ones(u.size)])
        th = np.radians(self.pitch)
        # world-up component of a camera-frame ray: up = -y_c*cos(th) + z_c*sin(th)
        up = -rays[1] * np.cos(th) + rays[2] * np.sin(th)
        return (up >= -1e-3).reshape(self.height, self.width)


def rig(name: str, *, width: int = 80, height: int = 45, hfov: float = 90.0) -> list[CameraSpec]:
    """Named camera rigs: ``forward``, ``left30`` (yawed 30° left), ``tri`` (front, ±60°)."""
    if name == "forward":
        return [CameraSpec("front", 0.0, width, height, hfov)]
    if name == "left30":
        return [CameraSpec("left30", 30.0, width, height, hfov)]
    if name == "tri":
        return [
            CameraSpec("left", 60.0, width, height, hfov),
            CameraSpec("front", 0.0, width, height, hfov),
            CameraSpec("right", -60.0, width, height, hfov),
        ]
    raise ValueError(f"unknown camera rig {name!r}; valid: ['forward', 'left30', 'tri']")
