"""The BEV semantic raster paints every polygon it is given, where polygons overlap too.

cv2.fillPoly given several contours fills by parity, so overlapping rings (a crosswalk over its
roadblock) used to leave background holes across the road; these tests compare the raster with a
brute-force point-in-polygon reference (shapely) at the pixel centres.
"""

from __future__ import annotations

import numpy as np
import shapely

from superad_contracts import BEVGrid
from superad_scenes import profile
from superad_scenes.generate import generate_scene
from superad_scenes.targets import ROAD, _fill


def _centres(grid: BEVGrid) -> np.ndarray:
    return grid.pixel_centers().reshape(-1, 2)


def test_overlapping_rings_are_filled_as_their_union() -> None:
    grid = BEVGrid()
    a = np.array([[-4.0, -10.0], [20.0, -10.0], [20.0, 10.0], [-4.0, 10.0]])
    b = a + np.array([10.0, 5.0])  # overlaps a over [6, 20] x [-5, 10]
    raster = np.zeros(grid.shape, np.uint8)
    _fill(raster, grid, [a, b], ROAD)
    union = shapely.union(shapely.Polygon(a), shapely.Polygon(b))
    centres = _centres(grid)
    inside = shapely.contains_xy(union, centres[:, 0], centres[:, 1]).reshape(grid.shape)
    # Pixel centres a clear half pixel inside the union are painted; none a clear half pixel outside.
    inner = shapely.contains_xy(union.buffer(-grid.resolution), centres[:, 0], centres[:, 1])
    outer = shapely.contains_xy(union.buffer(grid.resolution), centres[:, 0], centres[:, 1])
    assert inside.any()
    assert (raster.reshape(-1)[inner] == ROAD).all()
    assert (raster.reshape(-1)[~outer] == 0).all()


def test_junction_crosswalks_are_road_in_the_raster() -> None:
    """navtest scene 61 (cpu) drives straight through a junction over two crosswalks that overlap
    their roadblocks: no pixel of the ego's lane strip ahead is background."""
    cfg = profile("cpu")
    s = generate_scene("navtest", 61, 0, cfg)[0]
    assert s.metadata["scenario_type"] == "junction_straight"
    grid = cfg.bev
    rows = slice(int(-grid.x_min), int(30 - grid.x_min))  # x in [0, 30) m
    cols = slice(int(-1.5 - grid.y_min), int(1.5 - grid.y_min))  # |y| < 1.5 m: the ego's lane
    assert (s.bev_semantic[rows, cols] != 0).all(), s.bev_semantic[rows, cols]
