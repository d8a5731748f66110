"""The BEV grid of docs/contracts.md and the one mapping from ego points to grid_sample coordinates.

Rows follow x and columns follow y, both ascending (NAVSIM's LiDAR-histogram orientation), so a point's
column coordinate comes from y and its row coordinate from x.
"""

from __future__ import annotations

from dataclasses import dataclass

import torch
import torch.nn.functional as F


@dataclass(frozen=True)
class BevGrid:
    """A BEV raster extent in the ego frame (metres) and its resolution; defaults are the `cpu` profile."""

    x_min: float = -16.0
    """Back edge of row 0 (metres, ego x)."""
    x_max: float = 48.0
    """Front edge of the last row (metres, ego x)."""
    y_min: float = -32.0
    """Right edge of column 0 (metres, ego y; y points left)."""
    y_max: float = 32.0
    """Left edge of the last column (metres, ego y)."""
    resolution: float = 1.0
    """Metres per pixel, the same along both axes."""

    def __post_init__(self) -> None:
        if not self.resolution > 0:
            raise ValueError(f"BevGrid.resolution must be > 0, got {self.resolution}")
        for lo, hi, name in ((self.x_min, self.x_max, "x"), (self.y_min, self.y_max, "y")):
            if not hi > lo:
                raise ValueError(f"BevGrid: {name}_max ({hi}) must exceed {name}_min ({lo})")
            cells = (hi - lo) / self.resolution
            if abs(cells - round(cells)) > 1e-6:
                raise ValueError(
                    f"BevGrid: {name} extent {hi - lo} m is not a whole number of {self.resolution} m pixels"
                )

    @property
    def height(self) -> int:
        """H, the number of rows (along x)."""
        return round((self.x_max - self.x_min) / self.resolution)

    @property
    def width(self) -> int:
        """W, the number of columns (along y)."""
        return round((self.y_max - self.y_min) / self.resolution)


def to_grid_coords(points_xy: torch.Tensor, grid: BevGrid) -> torch.Tensor:
    """Ego points (..., 2) as (x, y) metres -> grid_sample coordinates (..., 2) as (width, height) in [-1, 1].

    Points on the raster's outer edges map to -1 / +1 (align_corners=False convention).
    """
    if points_xy.shape[-1] != 2:
        raise ValueError(f"to_grid_coords: points must end in (x, y), got shape {tuple(points_xy.shape)}")
    gx = 2.0 * (points_xy[..., 1] - grid.y_min) / (grid.y_max - grid.y_min) - 1.0
    gy = 2.0 * (points_xy[..., 0] - grid.x_min) / (grid.x_max - grid.x_min) - 1.0
    return torch.stack([gx, gy], dim=-1)


def sample_bev(
    maps: torch.Tensor,
    points_xy: torch.Tensor,
    grid: BevGrid,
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


def inside_grid(points_xy: torch.Tensor, grid: BevGrid) -> torch.Tensor:
    """Bool (...,) mask of ego points (..., 2) inside some pixel (half-open extent, as pixels are)."""
    x, y = points_xy[..., 0], points_xy[..., 1]
    return (x >= grid.x_min) & (x < grid.x_max) & (y >= grid.y_min) & (y < grid.y_max)
