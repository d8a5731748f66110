"""The one BEV grid of docs/contracts.md: rows follow ego x, columns follow ego y, both ascending."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np


@dataclass(frozen=True)
class BEVGrid:
    """A metric raster in the ego frame (x forward, y left, metres), NAVSIM's LiDAR-histogram orientation.

    Pixel ``[r, c]`` covers ``x in [x_min + r*res, x_min + (r+1)*res)`` and
    ``y in [y_min + c*res, y_min + (c+1)*res)``. Show ``raster[::-1, ::-1]`` for a forward-up picture.
    The defaults are the ``cpu`` profile's 64 x 64 grid at 1 m/px.
    """

    x_min: float = -16.0
    """Rear edge of row 0 (metres, ego x)."""
    x_max: float = 48.0
    """Front edge of the last row (metres, ego x)."""
    y_min: float = -32.0
    """Right edge of column 0 (metres, ego y; negative is right)."""
    y_max: float = 32.0
    """Left edge of the last column (metres, ego y)."""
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
                    f"BEVGrid {name} extent {hi - lo} m is not a whole number of {self.resolution} m pixels"
                )

    @property
    def height(self) -> int:
        """H: number of rows (along ego x)."""
        return int(round((self.x_max - self.x_min) / self.resolution))

    @property
    def width(self) -> int:
        """W: number of columns (along ego y)."""
        return int(round((self.y_max - self.y_min) / self.resolution))

    @property
    def shape(self) -> tuple[int, int]:
        """(H, W)."""
        return self.height, self.width

    def coarsened(self, stride: int) -> BEVGrid:
        """The same extent at ``stride`` times the cell size (a BEV query grid); stride divides H and W."""
        if stride < 1 or self.height % stride or self.width % stride:
            raise ValueError(
                f"BEV stride {stride} must be >= 1 and divide the grid {self.height}x{self.width}"
            )
        return BEVGrid(self.x_min, self.x_max, self.y_min, self.y_max, self.resolution * stride)

    def ego_to_pixel(self, xy: np.ndarray) -> np.ndarray:
        """Continuous (row, col) pixel coordinates of ego points ``xy (..., 2)``; centres land on k + 0.5."""
        xy = np.asarray(xy, dtype=np.float64)
        rows = (xy[..., 0] - self.x_min) / self.resolution
        cols = (xy[..., 1] - self.y_min) / self.resolution
        return np.stack([rows, cols], axis=-1)

    def ego_to_cv(self, xy: np.ndarray) -> np.ndarray:
        """OpenCV drawing coordinates ``(col, row)`` (cv2 point order) of ego points ``xy (..., 2)``.

        cv2 treats integer point (u, v) as the centre of pixel [v, u], hence the half-pixel shift.
        """
        rc = self.ego_to_pixel(xy)
        return np.stack([rc[..., 1] - 0.5, rc[..., 0] - 0.5], axis=-1)

    def pixel_to_ego(self, rows: np.ndarray, cols: np.ndarray) -> np.ndarray:
        """Ego (x, y) of continuous pixel coordinates; integer + 0.5 gives the pixel centre."""
        rows = np.asarray(rows, dtype=np.float64)
        cols = np.asarray(cols, dtype=np.float64)
        return np.stack([self.x_min + rows * self.resolution, self.y_min + cols * self.resolution], axis=-1)

    def pixel_centers(self) -> np.ndarray:
        """Ego (x, y) of every pixel centre, float64 ``(H, W, 2)``."""
        r, c = np.meshgrid(np.arange(self.height) + 0.5, np.arange(self.width) + 0.5, indexing="ij")
        return self.pixel_to_ego(r, c)

    def sampling_axes(self, xy: Any) -> tuple[Any, Any]:
        """The ``grid_sample(..., align_corners=False)`` coordinates of ego points ``xy (..., 2)``.

        Returns ``(g_width, g_height)``, each ``(...)``: ``g_width = 2 (y - y_min) / (y_max - y_min) - 1``
        indexes the width axis (ego y) and ``g_height = 2 (x - x_min) / (x_max - x_min) - 1`` the height
        axis (ego x); the grid's outer edges map to -1 and +1. Only indexing and arithmetic are used, so
        ``xy`` may be a numpy array or a torch tensor and the result has its type, dtype and device: the
        torch samplers of perception and planning stack these two into the last axis of their grid.
        """
        g_width = 2 * (xy[..., 1] - self.y_min) / (self.y_max - self.y_min) - 1
        g_height = 2 * (xy[..., 0] - self.x_min) / (self.x_max - self.x_min) - 1
        return g_width, g_height

    def sampling_grid(self, xy: np.ndarray) -> np.ndarray:
        """``sampling_axes`` stacked as numpy ``(..., 2)`` = ``(g_width, g_height)``, float64."""
        return np.stack(self.sampling_axes(np.asarray(xy, dtype=np.float64)), axis=-1)

    def contains(self, xy: Any) -> Any:
        """Whether ego points ``xy (..., 2)`` fall inside some pixel (half-open on the max edges).

        Comparisons only, so a torch tensor gives a bool tensor and a numpy array a bool array.
        """
        if not hasattr(xy, "shape"):
            xy = np.asarray(xy)
        return (
            (xy[..., 0] >= self.x_min)
            & (xy[..., 0] < self.x_max)
            & (xy[..., 1] >= self.y_min)
            & (xy[..., 1] < self.y_max)
        )
