"""The BEV grid of docs/contracts.md on the torch side: rows follow ego x, columns follow ego y.

Field names match `superad_scenes.BEVGrid`, so `BEVGrid(**dataclasses.asdict(scene_grid))` converts one
(perception may not import scenes).
"""

from __future__ import annotations

from dataclasses import dataclass

import torch


@dataclass(frozen=True)
class BEVGrid:
    """An ego-frame raster; pixel [r, c] is centred at (x_min + (r+.5) res, y_min + (c+.5) res)."""

    x_min: float = -16.0
    """Rear edge of the grid (metres, ego x)."""
    x_max: float = 48.0
    """Front edge of the grid (metres, ego x)."""
    y_min: float = -32.0
    """Right edge of the grid (metres, ego y; negative is right)."""
    y_max: float = 32.0
    """Left edge of the grid (metres, ego y)."""
    resolution: float = 1.0
    """Metres per pixel along both axes."""

    def __post_init__(self) -> None:
        if not self.resolution > 0:
            raise ValueError(f"BEVGrid.resolution must be > 0, got {self.resolution}")
        for lo, hi, name in ((self.x_min, self.x_max, "x"), (self.y_min, self.y_max, "y")):
            if not hi > lo:
                raise ValueError(f"BEVGrid.{name}_max ({hi}) must exceed {name}_min ({lo})")
            cells = (hi - lo) / self.resolution
            if abs(cells - round(cells)) > 1e-6:
                raise ValueError(
                    f"BEVGrid {name} extent {hi - lo} m is not a whole number of {self.resolution} m px"
                )

    @property
    def height(self) -> int:
        """H: rows (along ego x)."""
        return int(round((self.x_max - self.x_min) / self.resolution))

    @property
    def width(self) -> int:
        """W: columns (along ego y)."""
        return int(round((self.y_max - self.y_min) / self.resolution))

    def coarsened(self, stride: int) -> BEVGrid:
        """The same extent at `stride` times the cell size (the BEV query grid); stride divides H, W."""
        if stride < 1 or self.height % stride or self.width % stride:
            raise ValueError(
                f"BEV stride {stride} must be >= 1 and divide the grid {self.height}x{self.width}"
            )
        return BEVGrid(self.x_min, self.x_max, self.y_min, self.y_max, self.resolution * stride)

    def cell_centers(self, device: torch.device | None = None) -> torch.Tensor:
        """Ego (x, y) of every cell centre, float32 (H, W, 2)."""
        xs = (
            self.x_min
            + (torch.arange(self.height, device=device, dtype=torch.float32) + 0.5) * self.resolution
        )
        ys = (
            self.y_min
            + (torch.arange(self.width, device=device, dtype=torch.float32) + 0.5) * self.resolution
        )
        gx, gy = torch.meshgrid(xs, ys, indexing="ij")
        return torch.stack([gx, gy], dim=-1)

    def normalize(self, points_xy: torch.Tensor) -> torch.Tensor:
        """`grid_sample` coordinates (align_corners=False) of ego points (..., 2): (..., 2) = (g_y, g_x).

        The first component indexes the width axis (ego y) and the second the height axis (ego x), as
        contracts.md fixes; the grid's outer edges map to -1 and +1.
        """
        if points_xy.shape[-1] != 2:
            raise ValueError(f"points_xy must end in (x, y), got shape {tuple(points_xy.shape)}")
        gy = 2 * (points_xy[..., 1] - self.y_min) / (self.y_max - self.y_min) - 1
        gx = 2 * (points_xy[..., 0] - self.x_min) / (self.x_max - self.x_min) - 1
        return torch.stack([gy, gx], dim=-1)

    def contains(self, points_xy: torch.Tensor) -> torch.Tensor:
        """Bool (...) whether ego points (..., 2) lie inside the grid (half-open on the max edges)."""
        x, y = points_xy[..., 0], points_xy[..., 1]
        return (x >= self.x_min) & (x < self.x_max) & (y >= self.y_min) & (y < self.y_max)
