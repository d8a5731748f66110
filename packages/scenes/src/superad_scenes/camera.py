"""Pinhole camera rig: intrinsics, extrinsics and the precomputed ray-ground lookup (remap grids).

Camera frame is OpenCV's (x right, y down, z forward); the ego frame has x forward, y left, z up with the
ground at z = 0 under the rear axle.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import lru_cache

import numpy as np

from superad_scenes.config import CameraSpec, SceneConfig


@dataclass(frozen=True)
class CameraModel:
    """One camera's matrices and its per-pixel ground lookup (all float32 unless stated)."""

    name: str
    """Camera name."""
    K: np.ndarray
    """Intrinsics ``(3, 3)``."""
    cam_to_ego: np.ndarray
    """Extrinsics ``(4, 4)``: camera frame to ego frame."""
    ego_to_cam: np.ndarray
    """Inverse of ``cam_to_ego`` ``(4, 4)``, float64."""
    ground_xy: np.ndarray
    """Ego (x, y) where each pixel's ray meets the ground ``(H, W, 2)`` (NaN for sky)."""
    depth: np.ndarray
    """Distance (m) along the ray to the ground per pixel ``(H, W)`` (inf for sky / beyond range)."""
    ground: np.ndarray
    """bool ``(H, W)``: the pixel sees the ground within the render range."""


def _rotation(spec: CameraSpec) -> np.ndarray:
    """Rotation camera -> ego for a camera with the given yaw and downward pitch."""
    yaw, pitch = math.radians(spec.yaw_deg), math.radians(spec.pitch_deg)
    # Camera axes in ego coordinates at zero yaw/pitch: x_cam = -y_ego, y_cam = -z_ego, z_cam = x_ego.
    base = np.array([[0.0, 0.0, 1.0], [-1.0, 0.0, 0.0], [0.0, -1.0, 0.0]])
    cp, sp = math.cos(pitch), math.sin(pitch)
    # Pitch down about the camera x axis (positive pitch tilts the optical axis towards the ground).
    r_pitch = np.array([[1.0, 0.0, 0.0], [0.0, cp, sp], [0.0, -sp, cp]])
    cy, sy = math.cos(yaw), math.sin(yaw)
    r_yaw = np.array([[cy, -sy, 0.0], [sy, cy, 0.0], [0.0, 0.0, 1.0]])
    return r_yaw @ base @ r_pitch


def camera_model(spec: CameraSpec, width: int, height: int, render_range: float) -> CameraModel:
    """Build one camera: K from the horizontal fov, extrinsics from the mount, ground lookup per pixel."""
    f = (width / 2) / math.tan(math.radians(spec.hfov_deg) / 2)
    K = np.array([[f, 0.0, width / 2], [0.0, f, height / 2], [0.0, 0.0, 1.0]])
    R = _rotation(spec)
    T = np.eye(4)
    T[:3, :3] = R
    T[:3, 3] = (spec.x, spec.y, spec.z)
    u, v = np.meshgrid(np.arange(width) + 0.5, np.arange(height) + 0.5)
    rays_cam = np.stack([(u - K[0, 2]) / f, (v - K[1, 2]) / f, np.ones_like(u)], axis=-1)
    rays = rays_cam @ R.T
    with np.errstate(divide="ignore", invalid="ignore"):
        lam = -spec.z / rays[..., 2]
    hits = rays[..., 2] < -1e-6
    xy = np.array([spec.x, spec.y]) + lam[..., None] * rays[..., :2]
    dist = lam * np.linalg.norm(rays, axis=-1)
    ground = hits & (np.linalg.norm(xy - np.array([spec.x, spec.y]), axis=-1) < render_range)
    xy = np.where(ground[..., None], xy, np.nan)
    depth = np.where(ground, dist, np.inf)
    return CameraModel(
        spec.name, K.astype(np.float32), T.astype(np.float32), np.linalg.inv(T), xy.astype(np.float32),
        depth.astype(np.float32), ground,
    )  # fmt: skip


@lru_cache(maxsize=8)
def _rig(
    cameras: tuple[CameraSpec, ...], width: int, height: int, render_range: float
) -> tuple[CameraModel, ...]:
    return tuple(camera_model(c, width, height, render_range) for c in cameras)


def camera_rig(cfg: SceneConfig) -> tuple[CameraModel, ...]:
    """The config's cameras (cached per process: the remap grids depend only on the config)."""
    return _rig(cfg.cameras, cfg.image_width, cfg.image_height, cfg.render_range)


def project(points_ego: np.ndarray, cam: CameraModel) -> tuple[np.ndarray, np.ndarray]:
    """Pixel coordinates ``(..., 2)`` and camera depth z ``(...,)`` of ego-frame points ``(..., 3)``."""
    p = np.asarray(points_ego, dtype=np.float64)
    pc = p @ cam.ego_to_cam[:3, :3].T + cam.ego_to_cam[:3, 3]
    z = pc[..., 2]
    with np.errstate(divide="ignore", invalid="ignore"):
        uv = (pc[..., :2] / z[..., None]) @ cam.K[:2, :2].T.astype(np.float64) + cam.K[:2, 2]
    return uv, z
