"""The one BEVGrid follows docs/contracts.md: pixel boxes, centres, sampling formula, orientation, sizes."""

from __future__ import annotations

import numpy as np
import pytest

from superad_contracts import BEVGrid

GRIDS = [
    BEVGrid(),  # cpu: 64 x 64 at 1 m/px
    BEVGrid(-16.0, 48.0, -32.0, 32.0, 2.0),  # smoke
    BEVGrid(-4.0, 8.0, -6.0, 10.0, 2.0),  # not square, not centred
    BEVGrid(0.0, 3.0, -1.5, 1.5, 0.25),
]


def _brute_force_pixel(grid: BEVGrid, x: float, y: float) -> tuple[int, int] | None:
    """The pixel whose half-open box holds (x, y), by scanning every box the contract defines."""
    res = grid.resolution
    for r in range(grid.height):
        if grid.x_min + r * res <= x < grid.x_min + (r + 1) * res:
            for c in range(grid.width):
                if grid.y_min + c * res <= y < grid.y_min + (c + 1) * res:
                    return r, c
    return None


def _unnormalise(g: np.ndarray, size: int) -> np.ndarray:
    """grid_sample's align_corners=False map from [-1, 1] to continuous pixel index (centres on k)."""
    return ((g + 1) * size - 1) / 2


@pytest.mark.parametrize("grid", GRIDS, ids=lambda g: f"{g.height}x{g.width}@{g.resolution}")
def test_pixel_centres_sample_their_own_pixel(grid: BEVGrid) -> None:
    """Centre of [r, c] -> sampling grid -> grid_sample's pixel index gives back (c, r) exactly."""
    centres = grid.pixel_centers()
    assert centres.shape == (grid.height, grid.width, 2)
    g = grid.sampling_grid(centres)
    rows, cols = np.meshgrid(np.arange(grid.height), np.arange(grid.width), indexing="ij")
    np.testing.assert_allclose(_unnormalise(g[..., 0], grid.width), cols, atol=1e-9)
    np.testing.assert_allclose(_unnormalise(g[..., 1], grid.height), rows, atol=1e-9)
    for r, c in [(0, 0), (grid.height - 1, grid.width - 1), (grid.height // 2, 1)]:
        assert _brute_force_pixel(grid, *centres[r, c]) == (r, c)


@pytest.mark.parametrize("grid", GRIDS, ids=lambda g: f"{g.height}x{g.width}@{g.resolution}")
def test_sampling_formula_agrees_with_brute_force_boxes(grid: BEVGrid) -> None:
    """For random points, the nearest pixel of the sampling coordinates is the box that holds the point."""
    rng = np.random.default_rng(0)
    pts = np.stack(
        [rng.uniform(grid.x_min - 2, grid.x_max + 2, 300), rng.uniform(grid.y_min - 2, grid.y_max + 2, 300)],
        -1,
    )
    g = grid.sampling_grid(pts)
    col = np.floor(_unnormalise(g[:, 0], grid.width) + 0.5).astype(int)
    row = np.floor(_unnormalise(g[:, 1], grid.height) + 0.5).astype(int)
    rc = grid.ego_to_pixel(pts)
    inside = grid.contains(pts)
    for i, (x, y) in enumerate(pts):
        expected = _brute_force_pixel(grid, x, y)
        assert inside[i] == (expected is not None)
        if expected is not None:
            assert (row[i], col[i]) == expected
            assert (int(np.floor(rc[i, 0])), int(np.floor(rc[i, 1]))) == expected
    # Round trip through continuous pixel coordinates.
    np.testing.assert_allclose(grid.pixel_to_ego(rc[:, 0], rc[:, 1]), pts, atol=1e-9)


def test_edges_map_to_minus_one_and_one_and_the_max_edge_is_outside() -> None:
    grid = BEVGrid()
    g = grid.sampling_grid(np.array([[grid.x_min, grid.y_min], [grid.x_max, grid.y_max]]))
    np.testing.assert_allclose(g, [[-1.0, -1.0], [1.0, 1.0]])
    assert grid.contains(np.array([47.99, 31.99])) and not grid.contains(np.array([48.0, 0.0]))
    assert grid.contains([-16.0, -32.0]) and not grid.contains([0.0, 32.0])


def test_orientation_rows_follow_x_columns_follow_y() -> None:
    """Row index grows with ego x (forward), column with ego y (left); the picture flip puts forward up."""
    grid = BEVGrid(-16.0, 48.0, -32.0, 32.0, 1.0)
    centres = grid.pixel_centers()
    np.testing.assert_array_equal(centres[0, 0], [-15.5, -31.5])
    np.testing.assert_array_equal(centres[10, 3], [-16 + 10.5, -32 + 3.5])
    np.testing.assert_array_equal(centres[-1, -1], [47.5, 31.5])
    assert np.all(np.diff(centres[..., 0], axis=0) == 1.0) and np.all(np.diff(centres[..., 0], axis=1) == 0)
    assert np.all(np.diff(centres[..., 1], axis=1) == 1.0) and np.all(np.diff(centres[..., 1], axis=0) == 0)
    picture = centres[::-1, ::-1]  # contracts.md: show raster[::-1, ::-1]
    assert picture[0, 0, 0] == centres[..., 0].max()  # top row is the farthest forward
    assert picture[0, 0, 1] == centres[..., 1].max()  # left column is the farthest left
    # cv2 drawing point (u, v) = (col, row) of the pixel whose centre it is.
    np.testing.assert_allclose(grid.ego_to_cv(centres[10, 3]), [3.0, 10.0])


def test_sizes_and_coarsening() -> None:
    assert BEVGrid().shape == (64, 64)
    assert BEVGrid(resolution=2.0).shape == (32, 32)
    assert BEVGrid(resolution=0.25).shape == (256, 256)
    assert BEVGrid(-4.0, 8.0, -6.0, 10.0, 2.0).shape == (6, 8)
    coarse = BEVGrid().coarsened(4)
    assert coarse.shape == (16, 16) and coarse.resolution == 4.0
    assert (coarse.x_min, coarse.x_max, coarse.y_min, coarse.y_max) == (-16.0, 48.0, -32.0, 32.0)
    # A coarse cell's centre is the mean of the fine centres it covers.
    fine = BEVGrid().pixel_centers().reshape(16, 4, 16, 4, 2).mean(axis=(1, 3))
    np.testing.assert_allclose(coarse.pixel_centers(), fine)
    with pytest.raises(ValueError, match="stride"):
        BEVGrid().coarsened(5)
    with pytest.raises(ValueError, match="stride"):
        BEVGrid().coarsened(0)


@pytest.mark.parametrize(
    "kwargs, match",
    [
        ({"resolution": 0.0}, "resolution"),
        ({"x_max": -20.0}, "x_max"),
        ({"y_min": 40.0}, "y_max"),
        ({"resolution": 0.7}, "whole number"),
        ({"x_min": 0.0, "x_max": 10.0, "y_min": 0.0, "y_max": 10.0, "resolution": 3.0}, "whole number"),
    ],
)
def test_bad_grid_is_rejected(kwargs: dict, match: str) -> None:
    with pytest.raises(ValueError, match=match):
        BEVGrid(**kwargs)
