"""Sampling BEV rasters at ego points, on the contracts `BEVGrid` (docs/contracts.md).

Rows follow x and columns follow y, both ascending (NAVSIM's LiDAR-histogram orientation), so a point's
column coordinate comes from y and its row coordinate from x; the formula is `BEVGrid.sampling_axes`.
"""

from __future__ import annotations

import torch
import torch.nn.functional as F

from superad_contracts import BEVGrid


def to_grid_coords(points_xy: torch.Tensor, grid: BEVGrid) -> torch.Tensor:
    """Ego points (..., 2) as (x, y) metres -> grid_sample coordinates (..., 2) as (width, height) in [-1, 1].

    Points on the raster's outer edges map to -1 / +1 (align_corners=False convention).
    """
    if points_xy.shape[-1] != 2:
        raise ValueError(f"to_grid_coords: points must end in (x, y), got shape {tuple(points_xy.shape)}")
    return torch.stack(grid.sampling_axes(points_xy), dim=-1)


def sample_bev(
    maps: torch.Tensor,
    points_xy: torch.Tensor,
    grid: BEVGrid,
    padding_mode: str = "zeros",
    mode: str = "bilinear",
) -> torch.Tensor:
    """Sample maps (B, C, H, W) at ego points (B, N, 2) -> (B, C, N).

    `bilinear` is differentiable in maps and points; `nearest` reads the pixel that contains each point.
    """
    if maps.dim() != 4 or points_xy.dim() != 3 or maps.shape[0] != points_xy.shape[0]:
        raise ValueError(
            f"sample_bev: expected maps (B, C, H, W) and points (B, N, 2), got {tuple(maps.shape)} and "
            f"{tuple(points_xy.shape)}"
        )
    if maps.shape[-2:] != (grid.height, grid.width):
        raise ValueError(
            f"sample_bev: map size {tuple(maps.shape[-2:])} does not match the grid "
            f"({grid.height}, {grid.width})"
        )
    coords = to_grid_coords(points_xy, grid).to(maps.dtype).unsqueeze(1)  # (B, 1, N, 2)
    out = F.grid_sample(maps, coords, mode=mode, padding_mode=padding_mode, align_corners=False)
    return out.squeeze(2)
