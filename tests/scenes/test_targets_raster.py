"""The BEV semantic raster paints every polygon it is given, where polygons overlap too.

cv2.fillPoly given several contours fills by parity, so overlapping rings (a crosswalk over its
roadblock) used to leave background holes across the road; these tests compare the raster with a
brute-force point-in-polygon reference (shapely) at the pixel centres.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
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
    """navtest scene 51 (cpu) drives straight towards a junction over a crosswalk that overlaps its
    roadblock within 30 m: no pixel of the ego's lane strip ahead is background."""
    cfg = profile("cpu")
    s = generate_scene("navtest", 51, 0, cfg)[0]
    assert s.metadata["scenario_type"] == "junction_straight"
    grid = cfg.bev
    rows = slice(int(-grid.x_min), int(30 - grid.x_min))  # x in [0, 30) m
    cols = slice(int(-1.5 - grid.y_min), int(1.5 - grid.y_min))  # |y| < 1.5 m: the ego's lane
    assert (s.bev_semantic[rows, cols] != 0).all(), s.bev_semantic[rows, cols]


def test_centerline_width_sets_how_wide_the_centerlines_are_painted() -> None:
    """A straight lane centerline along x at y = 0.3 m: painted one pixel wide at the default 0.5 m, at
    least two pixels wide (and never outside |y - 0.3| <= width) at 2 m."""
    from types import SimpleNamespace

    from superad_scenes.targets import CENTERLINE, bev_semantic

    grid = BEVGrid()
    line = np.stack([np.linspace(-20.0, 60.0, 81), np.full(81, 0.3)], axis=1)
    rmap = SimpleNamespace(roadblocks={}, areas=[], lanes={"l": SimpleNamespace(centerline=line)})
    pose = np.zeros(3)
    rows = slice(8, 56)  # well inside the grid along x
    centres_y = grid.pixel_centers()[0, :, 1]
    for width, at_least in ((0.5, 1), (2.0, 2)):
        raster = bev_semantic(rmap, pose, grid, np.zeros((0, 5)), [], centerline_width=width)
        painted = raster[rows] == CENTERLINE
        per_row = painted.sum(axis=1)
        assert (per_row >= at_least).all() and (per_row <= at_least + 1).all(), (width, per_row)
        assert (np.abs(centres_y[painted.any(axis=0)] - 0.3) <= width).all()
    with pytest.raises(ValueError, match="centerline_width"):
        dataclasses.replace(profile("cpu"), centerline_width=0.0)


def test_one_pass_road_surface_is_the_raster_before_anything_paints_over_the_road() -> None:
    """bev_semantic's road_out is road_surface's mask (its own fill of the road rings), every cell the
    raster labels ROAD lies on it, and asking for it leaves the raster as it was."""
    from superad_scenes.generate import simulate_scene
    from superad_scenes.targets import bev_semantic, road_surface

    cfg = profile("cpu")
    for index in range(3):
        sim = simulate_scene("navtest", index, 1, cfg)
        rmap, pose, boxes = sim.episode.map, sim.frames.ego[3, :3], np.zeros((0, 5))
        road = np.zeros(cfg.bev.shape, bool)
        sem = bev_semantic(rmap, pose, cfg.bev, boxes, [], cfg.centerline_width, road_out=road)
        np.testing.assert_array_equal(road, road_surface(rmap, pose, cfg.bev))
        np.testing.assert_array_equal(sem, bev_semantic(rmap, pose, cfg.bev, boxes, [], cfg.centerline_width))
        assert road.any() and road[sem == ROAD].all()
    with pytest.raises(ValueError, match="road_out"):
        bev_semantic(rmap, pose, cfg.bev, boxes, [], road_out=np.zeros((3, 3), bool))
