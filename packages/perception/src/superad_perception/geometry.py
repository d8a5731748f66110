"""Camera projection of ego-frame 3-D points (BEVFormer-style spatial cross-attention references).

Frames (docs/contracts.md): ego x forward, y left, z up, origin at the rear axle on the ground;
camera x right, y down, z forward (OpenCV); `cam_to_ego` maps camera points to ego points.
"""

from __future__ import annotations

from dataclasses import dataclass

import torch

from superad_contracts import BEVGrid
from superad_perception.grid import cell_centers


@dataclass(frozen=True)
class CameraProjection:
    """Where ego points land in each camera.

    `grid` uses `grid_sample` conventions (align_corners=False): pixel centre (u, v) in OpenCV pixel
    coordinates maps to g = (2 (u + 0.5) / W - 1, 2 (v + 0.5) / H - 1), so the same g indexes any
    feature map of that image whose stride divides the image size.
    """

    pixels: torch.Tensor
    """(B, N, ..., 2): (u, v) OpenCV pixels (pixel [0, 0] centred at (0, 0)); junk where invalid."""
    grid: torch.Tensor
    """(B, N, ..., 2): normalized sampling coordinates (g_u, g_v) in [-1, 1] where visible."""
    valid: torch.Tensor
    """(B, N, ...) bool: in front of the camera (depth > min_depth) and inside the image."""
    depth: torch.Tensor
    """(B, N, ...): camera z (metres) of each point."""


def invert_rigid(transform: torch.Tensor) -> torch.Tensor:
    """Inverse of rigid 4x4 transforms (..., 4, 4), via R^T and -R^T t (exact for rotations)."""
    rot = transform[..., :3, :3]
    trans = transform[..., :3, 3:]
    rot_t = rot.transpose(-1, -2)
    out = torch.zeros_like(transform)
    out[..., :3, :3] = rot_t
    out[..., :3, 3:] = -rot_t @ trans
    out[..., 3, 3] = 1.0
    return out


def project_points(
    points_ego: torch.Tensor,
    intrinsics: torch.Tensor,
    cam_to_ego: torch.Tensor,
    image_hw: tuple[int, int],
    min_depth: float = 0.1,
) -> CameraProjection:
    """Project ego points (B, M, 3) into N cameras: returns per-camera fields shaped (B, N, M[, 2]).

    Args:
        points_ego: (B, M, 3) points (x, y, z) in the ego frame, metres.
        intrinsics: (B, N, 3, 3) pinhole K of each camera at the image size given.
        cam_to_ego: (B, N, 4, 4) camera-to-ego rigid transforms.
        image_hw: (H_img, W_img) in pixels.
        min_depth: points with camera z at or below this (metres) are invalid (behind or at the camera).
    """
    if points_ego.dim() != 3 or points_ego.shape[-1] != 3:
        raise ValueError(f"points_ego must be (B, M, 3), got {tuple(points_ego.shape)}")
    b = points_ego.shape[0]
    if intrinsics.dim() != 4 or intrinsics.shape[0] != b or intrinsics.shape[-2:] != (3, 3):
        raise ValueError(f"intrinsics must be (B={b}, N, 3, 3), got {tuple(intrinsics.shape)}")
    if cam_to_ego.shape != intrinsics.shape[:2] + (4, 4):
        raise ValueError(
            f"cam_to_ego must be {tuple(intrinsics.shape[:2]) + (4, 4)}, got {tuple(cam_to_ego.shape)}"
        )
    h_img, w_img = image_hw
    ego_to_cam = invert_rigid(cam_to_ego.to(points_ego.dtype))
    rot, trans = ego_to_cam[..., :3, :3], ego_to_cam[..., :3, 3]
    # (B, N, M, 3) camera coordinates.
    cam = torch.einsum("bnij,bmj->bnmi", rot, points_ego) + trans[:, :, None, :]
    depth = cam[..., 2]
    safe_depth = depth.clamp_min(min_depth)
    k = intrinsics.to(points_ego.dtype)
    fx, fy = k[..., 0, 0, None], k[..., 1, 1, None]
    cx, cy = k[..., 0, 2, None], k[..., 1, 2, None]
    u = fx * cam[..., 0] / safe_depth + cx
    v = fy * cam[..., 1] / safe_depth + cy
    gu = 2 * (u + 0.5) / w_img - 1
    gv = 2 * (v + 0.5) / h_img - 1
    valid = (depth > min_depth) & (gu > -1) & (gu < 1) & (gv > -1) & (gv < 1)
    return CameraProjection(
        pixels=torch.stack([u, v], dim=-1), grid=torch.stack([gu, gv], dim=-1), valid=valid, depth=depth
    )


def pillar_points(
    grid: BEVGrid, heights: tuple[float, ...], device: torch.device | None = None
) -> torch.Tensor:
    """Reference points of every BEV cell's pillar: (H * W, Z, 3) ego (x, y, z), rows-major cell order."""
    centers = cell_centers(grid, device).reshape(-1, 1, 2)
    z = torch.tensor(heights, dtype=torch.float32, device=device).view(1, -1, 1)
    q = centers.shape[0]
    return torch.cat([centers.expand(q, len(heights), 2), z.expand(q, len(heights), 1)], dim=-1)
