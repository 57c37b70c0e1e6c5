"""The ego's first-person camera: settings and the view/projection math.

Defaults follow CILRS on CARLA (Codevilla et al. 2019): a camera 2.0 m ahead of the footprint
centre, 1.4 m above the ground, pitched 15° down, 100° *horizontal* field of view (CARLA's ``fov``
is horizontal), 88×200 RGB.

Conventions: world frame = SUMO network coordinates (x east, y north, z up, metres); matrices are
OpenGL-style 4×4 (``view`` maps world → eye coordinates looking down -z; ``projection`` maps eye →
clip coordinates). pybullet wants them flattened column-major: :func:`gl_list`.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
import pydantic

from aco_bench.config import StrictModel, format_validation_error
from aco_bench.errors import ConfigError
from aco_bench.world.types import Pose2D

MAX_RESOLUTION = 1024  # [px] largest accepted width or height


class CameraConfig(StrictModel):
    """Mount, optics and resolution of the ego camera. Invalid values raise ConfigError naming the field."""

    width: int = pydantic.Field(default=200, ge=1, le=MAX_RESOLUTION)  # [px] image columns
    height: int = pydantic.Field(default=88, ge=1, le=MAX_RESOLUTION)  # [px] image rows
    fov_deg: float = pydantic.Field(default=100.0, gt=10.0, lt=170.0)  # [deg] horizontal field of view
    forward_m: float = pydantic.Field(default=2.0, ge=-10.0, le=10.0)  # [m] ahead of the footprint centre
    up_m: float = pydantic.Field(default=1.4, gt=0.05, le=20.0)  # [m] above the ground
    pitch_deg: float = pydantic.Field(default=15.0, ge=-60.0, le=80.0)  # [deg] downwards (positive = looks down)
    near_m: float = pydantic.Field(default=0.1, gt=0.0, le=10.0)  # [m] near clipping plane
    far_m: float = pydantic.Field(default=250.0, gt=1.0, le=5000.0)  # [m] far clipping plane

    def __init__(self, **data: Any) -> None:
        try:
            super().__init__(**data)
        except pydantic.ValidationError as exc:
            raise ConfigError(format_validation_error(exc, "camera")) from None

    @pydantic.model_validator(mode="after")
    def _near_before_far(self) -> "CameraConfig":
        if self.far_m <= self.near_m:
            raise ValueError("far_m must be larger than near_m")
        return self

    @property
    def vertical_fov_deg(self) -> float:
        """[deg] vertical field of view implied by the horizontal one and the aspect ratio."""
        return math.degrees(2.0 * math.atan(math.tan(math.radians(self.fov_deg) / 2.0) * self.height / self.width))


def camera_frame(ego: Pose2D, cam: CameraConfig) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Eye position, forward and up unit vectors, each (3,) float64 in world coordinates [m]."""
    c, s = math.cos(ego.yaw), math.sin(ego.yaw)
    pitch = math.radians(cam.pitch_deg)
    eye = np.array([ego.x + cam.forward_m * c, ego.y + cam.forward_m * s, cam.up_m])
    fwd = np.array([c * math.cos(pitch), s * math.cos(pitch), -math.sin(pitch)])
    up = np.array([c * math.sin(pitch), s * math.sin(pitch), math.cos(pitch)])
    return eye, fwd, up


def view_matrix(ego: Pose2D, cam: CameraConfig) -> np.ndarray:
    """(4, 4) float64 world → eye transform (gluLookAt: the camera looks along ego yaw, pitched down)."""
    eye, f, u = camera_frame(ego, cam)
    s = np.cross(f, u)
    s /= np.linalg.norm(s)
    u = np.cross(s, f)
    m = np.eye(4)
    m[0, :3], m[1, :3], m[2, :3] = s, u, -f
    m[:3, 3] = -m[:3, :3] @ eye
    return m


def projection_matrix(cam: CameraConfig) -> np.ndarray:
    """(4, 4) float64 OpenGL perspective projection for the camera's horizontal FOV and aspect."""
    tan_h = math.tan(math.radians(cam.fov_deg) / 2.0)
    tan_v = tan_h * cam.height / cam.width
    n, f = cam.near_m, cam.far_m
    m = np.zeros((4, 4))
    m[0, 0] = 1.0 / tan_h
    m[1, 1] = 1.0 / tan_v
    m[2, 2] = (f + n) / (n - f)
    m[2, 3] = 2.0 * f * n / (n - f)
    m[3, 2] = -1.0
    return m


def gl_list(m: np.ndarray) -> list[float]:
    """A 4×4 matrix as the 16 column-major floats pybullet's getCameraImage takes."""
    return [float(v) for v in np.asarray(m, dtype=np.float64).flatten(order="F")]


def project_points(points: np.ndarray, ego: Pose2D, cam: CameraConfig) -> tuple[np.ndarray, np.ndarray]:
    """Pixel coordinates of world points.

    ``points``: (N, 3) [m]. Returns ``(px, depth)``: (N, 2) float (column, row) with row 0 at the
    top of the image, and (N,) distance along the optical axis [m] (negative = behind the camera).
    """
    pts = np.asarray(points, dtype=np.float64).reshape(-1, 3)
    hom = np.c_[pts, np.ones(len(pts))]
    eye = hom @ view_matrix(ego, cam).T
    clip = eye @ projection_matrix(cam).T
    w = np.where(np.abs(clip[:, 3]) < 1e-9, 1e-9, clip[:, 3])
    ndc = clip[:, :2] / w[:, None]
    col = (ndc[:, 0] + 1.0) * 0.5 * cam.width
    row = (1.0 - ndc[:, 1]) * 0.5 * cam.height
    return np.c_[col, row], -eye[:, 2]


def linear_depth(zbuf: np.ndarray, cam: CameraConfig) -> np.ndarray:
    """pybullet's non-linear depth buffer in [0, 1] → distance along the optical axis [m] (float32)."""
    n, f = np.float32(cam.near_m), np.float32(cam.far_m)
    z = np.asarray(zbuf, dtype=np.float32)
    return (f * n) / (f - (f - n) * z)


def pixel_rays(cam: CameraConfig) -> np.ndarray:
    """(H, W, 3) float64 unit view rays through pixel centres in the *camera-mount* frame.

    Frame: x forward (horizontal, along ego yaw), y left, z up; the pitch is applied, so the
    elevation of a ray is ``asin(z)`` and its azimuth relative to ego yaw ``atan2(y, x)``.
    """
    tan_h = math.tan(math.radians(cam.fov_deg) / 2.0)
    tan_v = tan_h * cam.height / cam.width
    cols = ((np.arange(cam.width) + 0.5) / cam.width * 2.0 - 1.0) * tan_h  # right
    rows = (1.0 - (np.arange(cam.height) + 0.5) / cam.height * 2.0) * tan_v  # up
    right, upv = np.meshgrid(cols, rows)
    pitch = math.radians(cam.pitch_deg)
    # camera axes in the mount frame: forward f, up u, right r (= -y)
    f = np.array([math.cos(pitch), 0.0, -math.sin(pitch)])
    u = np.array([math.sin(pitch), 0.0, math.cos(pitch)])
    r = np.array([0.0, -1.0, 0.0])
    rays = f[None, None, :] + right[..., None] * r[None, None, :] + upv[..., None] * u[None, None, :]
    return rays / np.linalg.norm(rays, axis=-1, keepdims=True)


def horizontal_half_fov(cam: CameraConfig) -> float:
    """[rad] largest azimuth (relative to ego yaw) that any image pixel sees (corner rays included)."""
    rays = pixel_rays(cam)
    corners = rays[[0, 0, -1, -1], [0, -1, 0, -1]]
    if np.any(corners[:, 0] <= 1e-6):  # looking so steeply that a corner ray points backwards
        return math.pi
    return float(np.max(np.abs(np.arctan2(corners[:, 1], corners[:, 0]))))
