"""The contracts.md grid convention: rows follow x, columns follow y, pixel centres sample exactly."""

from __future__ import annotations

import pytest
import torch

from superad_planning import BEVGrid, sample_bev, to_grid_coords


def test_pixel_centres_read_their_own_pixel() -> None:
    grid = BEVGrid(x_min=-4.0, x_max=8.0, y_min=-6.0, y_max=6.0, resolution=2.0)
    assert (grid.height, grid.width) == (6, 6)
    raster = torch.arange(36, dtype=torch.float32).reshape(1, 1, 6, 6)
    rows, cols = torch.meshgrid(torch.arange(6), torch.arange(6), indexing="ij")
    x = grid.x_min + (rows.flatten() + 0.5) * grid.resolution
    y = grid.y_min + (cols.flatten() + 0.5) * grid.resolution
    values = sample_bev(raster, torch.stack([x, y], -1)[None].float(), grid)
    torch.testing.assert_close(values[0, 0], raster.flatten())


def test_grid_edges_map_to_minus_one_and_one() -> None:
    grid = BEVGrid()
    coords = to_grid_coords(torch.tensor([[grid.x_min, grid.y_min], [grid.x_max, grid.y_max]]), grid)
    torch.testing.assert_close(coords, torch.tensor([[-1.0, -1.0], [1.0, 1.0]]))


def test_bad_grid_and_map_size_are_rejected() -> None:
    with pytest.raises(ValueError, match="whole number"):
        BEVGrid(x_min=0.0, x_max=5.0, resolution=2.0)
    with pytest.raises(ValueError, match="resolution"):
        BEVGrid(resolution=0.0)
    with pytest.raises(ValueError, match="does not match the grid"):
        sample_bev(torch.zeros(1, 1, 10, 10), torch.zeros(1, 3, 2), BEVGrid())
