"""Dense samples along candidate paths (from the ego origin through every waypoint) and the ego footprint.

Waypoints are 0.5 s apart, so at speed two of them can straddle a thin non-drivable strip; scoring reads
the map at these dense samples instead of at the waypoints alone.
"""

from __future__ import annotations

import math

import torch


def densify_paths(
    trajectories: torch.Tensor, step_m: float, max_per_segment: int
) -> tuple[torch.Tensor, torch.Tensor]:
    """Trajectories (B, K, T, 3) -> samples (B, K, M, 2) metres and headings (B, K, M), M = T * n + 1.

    The path starts at the ego origin (pose 0, 0, 0) and every one of its T segments gets the same number
    n of evenly spaced samples, n = ceil(longest segment in the batch / step_m) capped at max_per_segment,
    so no two consecutive samples are farther apart than step_m (unless capped). Headings are
    interpolated along the shorter arc.
    """
    if trajectories.dim() != 4 or trajectories.shape[-1] != 3:
        raise ValueError(
            f"densify_paths: expected trajectories (B, K, T, 3), got {tuple(trajectories.shape)}"
        )
    b, k, _, _ = trajectories.shape
    origin = trajectories.new_zeros(b, k, 1, 3)
    poses = torch.cat([origin, trajectories], dim=2)
    start, end = poses[:, :, :-1], poses[:, :, 1:]
    seg_len = (end[..., :2] - start[..., :2]).norm(dim=-1)
    longest = float(seg_len.max()) if seg_len.numel() else 0.0
    if not math.isfinite(longest):
        raise ValueError("densify_paths: trajectories contain non-finite values")
    n = min(max(math.ceil(longest / step_m), 1), max_per_segment)
    frac = torch.arange(n, dtype=trajectories.dtype, device=trajectories.device) / n  # (n,)
    dxy = end[..., :2] - start[..., :2]
    dh = torch.remainder(end[..., 2] - start[..., 2] + math.pi, 2 * math.pi) - math.pi
    xy = start[..., None, :2] + frac[:, None] * dxy[..., None, :]  # (B, K, T, n, 2)
    h = start[..., None, 2] + frac * dh[..., None]
    xy = torch.cat([xy.flatten(2, 3), poses[:, :, -1:, :2]], dim=2)
    h = torch.cat([h.flatten(2, 3), poses[:, :, -1:, 2]], dim=2)
    return xy, h


def footprint_offsets(
    length: float, width: float, rear_axle_to_center: float, kind: str = "outline"
) -> torch.Tensor:
    """(F, 2) body-frame points of the ego box read at every path pose.

    kind "axle": the rear axle (F = 1); "corners": the box's 4 corners, what NAVSIM's drivable-area
    compliance judges (F = 4); "outline": the rear axle, the 4 corners and the 4 edge midpoints (F = 9).
    """
    front = rear_axle_to_center + length / 2
    rear = rear_axle_to_center - length / 2
    mid = rear_axle_to_center
    half = width / 2
    if kind == "axle":
        pts = [(0.0, 0.0)]
    elif kind == "corners":
        pts = [(x, y) for x in (rear, front) for y in (-half, half)]
    elif kind == "outline":
        pts = [(0.0, 0.0)]
        pts += [(x, y) for x in (rear, mid, front) for y in (-half, 0.0, half) if not (x == mid and y == 0.0)]
    else:
        raise ValueError(f"footprint_offsets: kind must be 'axle', 'corners' or 'outline', got {kind!r}")
    return torch.tensor(pts, dtype=torch.float32)


def footprint_points(points_xy: torch.Tensor, headings: torch.Tensor, offsets: torch.Tensor) -> torch.Tensor:
    """Place body-frame offsets (F, 2) at poses (..., M, 2) / (..., M) -> (..., M * F, 2) ego points."""
    cos, sin = headings.cos()[..., None], headings.sin()[..., None]
    ox, oy = offsets[:, 0].to(points_xy), offsets[:, 1].to(points_xy)
    x = points_xy[..., 0:1] + cos * ox - sin * oy
    y = points_xy[..., 1:2] + sin * ox + cos * oy
    return torch.stack([x, y], dim=-1).flatten(-3, -2)
