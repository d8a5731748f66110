"""Torch views of the contracts `BEVGrid` (docs/contracts.md): cell centres and grid_sample coordinates.

The grid itself (geometry and the sampling formula) is `superad_contracts.BEVGrid`; these functions only
put its numbers on a device.
"""

from __future__ import annotations

import torch

from superad_contracts import BEVGrid


def cell_centers(grid: BEVGrid, device: torch.device | None = None) -> torch.Tensor:
    """Ego (x, y) of every cell centre, float32 (H, W, 2); row r follows x, column c follows y."""
    xs = grid.x_min + (torch.arange(grid.height, device=device, dtype=torch.float32) + 0.5) * grid.resolution
    ys = grid.y_min + (torch.arange(grid.width, device=device, dtype=torch.float32) + 0.5) * grid.resolution
    gx, gy = torch.meshgrid(xs, ys, indexing="ij")
    return torch.stack([gx, gy], dim=-1)


def sampling_coords(points_xy: torch.Tensor, grid: BEVGrid) -> torch.Tensor:
    """`grid_sample` coordinates (align_corners=False) of ego points (..., 2): (..., 2) = (g_y, g_x).

    The first component indexes the width axis (ego y), the second the height axis (ego x), by the
    formula of `BEVGrid.sampling_axes`; the grid's outer edges map to -1 and +1.
    """
    if points_xy.shape[-1] != 2:
        raise ValueError(f"points_xy must end in (x, y), got shape {tuple(points_xy.shape)}")
    return torch.stack(grid.sampling_axes(points_xy), dim=-1)
