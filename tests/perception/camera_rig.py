"""Camera rig builders for the perception tests and benchmark, in the contracts.md frames."""

from __future__ import annotations

import math

import torch


def yaw_camera(yaw: float, position: tuple[float, float, float] = (1.5, 0.0, 1.6)) -> torch.Tensor:
    """cam_to_ego (4, 4) of a level camera at `position` looking along ego heading `yaw` (radians, CCW)."""
    # Camera axes in ego coordinates: z forward = (cos, sin, 0), x right = (sin, -cos, 0), y down = -z_ego.
    fwd = torch.tensor([math.cos(yaw), math.sin(yaw), 0.0])
    right = torch.tensor([math.sin(yaw), -math.cos(yaw), 0.0])
    down = torch.tensor([0.0, 0.0, -1.0])
    t = torch.eye(4)
    t[:3, 0], t[:3, 1], t[:3, 2] = right, down, fwd
    t[:3, 3] = torch.tensor(position)
    return t


def pinhole(width: int, height: int, hfov_deg: float = 70.0) -> torch.Tensor:
    """K (3, 3) with square pixels and the principal point at the image centre (OpenCV convention)."""
    f = (width / 2) / math.tan(math.radians(hfov_deg) / 2)
    return torch.tensor([[f, 0.0, (width - 1) / 2], [0.0, f, (height - 1) / 2], [0.0, 0.0, 1.0]])


def rig(batch: int, width: int, height: int, yaws: tuple[float, ...] = (0.9, 0.0, -0.9)):
    """(intrinsics (B, N, 3, 3), cam_to_ego (B, N, 4, 4)) for N cameras at the given yaws."""
    k = torch.stack([pinhole(width, height) for _ in yaws])
    e = torch.stack([yaw_camera(y) for y in yaws])
    return k.expand(batch, -1, -1, -1).clone(), e.expand(batch, -1, -1, -1).clone()
