"""Camera projection and BEV grid conventions against hand-built geometry."""

from __future__ import annotations

import math

import pytest
import torch
import torch.nn.functional as F
from tests.perception.camera_rig import pinhole, rig, yaw_camera

from superad_contracts import BEVGrid
from superad_perception.geometry import invert_rigid, pillar_points, project_points
from superad_perception.grid import cell_centers, sampling_coords


def _point_on_ray(
    k: torch.Tensor, cam_to_ego: torch.Tensor, u: float, v: float, depth: float
) -> torch.Tensor:
    """Ego point at camera depth `depth` on the ray through pixel (u, v): back-projection by K^-1."""
    ray = torch.linalg.solve(k, torch.tensor([u, v, 1.0]))  # z = 1
    p_cam = torch.cat([ray * depth, torch.ones(1)])
    return (cam_to_ego @ p_cam)[:3]


@pytest.mark.parametrize("yaw", [0.0, 0.9, -1.3, math.pi])
def test_point_on_known_ray_projects_to_its_pixel(yaw: float) -> None:
    w, h = 128, 64
    k, e = pinhole(w, h), yaw_camera(yaw, (1.2, -0.3, 1.7))
    pixels = [(10.0, 5.0), (63.5, 31.5), (120.25, 60.75), (0.0, 0.0)]
    pts = torch.stack([_point_on_ray(k, e, u, v, d) for (u, v), d in zip(pixels, [3.0, 10.0, 25.0, 7.0])])
    proj = project_points(pts[None], k[None, None], e[None, None], (h, w))
    torch.testing.assert_close(proj.pixels[0, 0], torch.tensor(pixels), atol=1e-3, rtol=0)
    assert proj.valid.all()
    torch.testing.assert_close(proj.depth[0, 0], torch.tensor([3.0, 10.0, 25.0, 7.0]), atol=1e-4, rtol=0)


def test_front_camera_sees_ground_ahead_at_the_expected_row() -> None:
    # A level camera 1.6 m up: a ground point x metres ahead lands f * 1.6 / d below the principal row.
    w, h = 128, 64
    k, e = pinhole(w, h), yaw_camera(0.0, (1.5, 0.0, 1.6))
    proj = project_points(torch.tensor([[[21.5, 0.0, 0.0]]]), k[None, None], e[None, None], (h, w))
    f, cy = k[1, 1].item(), k[1, 2].item()
    assert proj.pixels[0, 0, 0, 1].item() == pytest.approx(cy + f * 1.6 / 20.0, abs=1e-4)
    assert proj.pixels[0, 0, 0, 0].item() == pytest.approx(k[0, 2].item(), abs=1e-4)


def test_points_behind_or_outside_the_image_are_masked() -> None:
    w, h = 128, 64
    k, e = pinhole(w, h), yaw_camera(0.0, (1.5, 0.0, 1.6))
    pts = torch.tensor(
        [
            [10.0, 0.0, 1.6],  # straight ahead: visible
            [-10.0, 0.0, 1.6],  # behind: would project to the centre through the negative depth
            [1.6, 0.0, 1.6],  # 0.1 m in front of the lens: below min_depth
            [10.0, 30.0, 1.6],  # far left, outside the 70 degree fov
            [10.0, 0.0, 12.0],  # far up, above the top edge
        ]
    )
    proj = project_points(pts[None], k[None, None], e[None, None], (h, w), min_depth=0.5)
    assert proj.valid[0, 0].tolist() == [True, False, False, False, False]
    # The mask agrees with the explicit pixel bounds where depth is positive.
    u, v = proj.pixels[0, 0, :, 0], proj.pixels[0, 0, :, 1]
    inside = (u > -0.5) & (u < w - 0.5) & (v > -0.5) & (v < h - 0.5) & (proj.depth[0, 0] > 0.5)
    assert torch.equal(inside, proj.valid[0, 0])


def test_normalized_grid_samples_the_projected_pixel() -> None:
    # Sampling an image whose value is its own column index at the projected grid returns u.
    w, h = 64, 32
    img = torch.arange(w, dtype=torch.float32).expand(1, 1, h, w).clone()
    k, e = rig(1, w, h, yaws=(0.0,))
    pts = torch.tensor([[[8.0, 1.0, 0.5], [12.0, -2.0, 1.0], [30.0, 3.0, 0.0]]])
    proj = project_points(pts, k, e, (h, w))
    assert proj.valid.all()
    got = F.grid_sample(img, proj.grid[:, 0][:, None], align_corners=False)[0, 0, 0]
    torch.testing.assert_close(got, proj.pixels[0, 0, :, 0], atol=1e-4, rtol=0)


def test_invert_rigid_matches_matrix_inverse() -> None:
    t = yaw_camera(0.7, (1.0, 2.0, 3.0))
    torch.testing.assert_close(invert_rigid(t), torch.linalg.inv(t), atol=1e-6, rtol=0)


def test_projection_rejects_bad_shapes() -> None:
    k, e = rig(1, 64, 32)
    with pytest.raises(ValueError, match="points_ego"):
        project_points(torch.zeros(1, 4, 2), k, e, (32, 64))
    with pytest.raises(ValueError, match="cam_to_ego"):
        project_points(torch.zeros(1, 4, 3), k, e[:, :2], (32, 64))


def test_grid_normalize_reads_cell_centres_exactly() -> None:
    grid = BEVGrid(-16.0, 48.0, -32.0, 32.0, 2.0)
    raster = torch.randn(1, 1, grid.height, grid.width)
    centers = cell_centers(grid).reshape(1, -1, 2)
    got = F.grid_sample(raster, sampling_coords(centers, grid)[:, None], align_corners=False)[0, 0, 0]
    torch.testing.assert_close(got, raster.reshape(-1))
    # Row r follows x, column c follows y (contracts.md): pixel [3, 5] centre.
    assert cell_centers(grid)[3, 5].tolist() == [-16.0 + 3.5 * 2, -32.0 + 5.5 * 2]
    # The torch centres are the contracts grid's centres, cast to float32.
    torch.testing.assert_close(cell_centers(grid), torch.from_numpy(grid.pixel_centers()).float())
    with pytest.raises(ValueError, match="points_xy"):
        sampling_coords(torch.zeros(4, 3), grid)


def test_pillar_points_layout() -> None:
    grid = BEVGrid(0.0, 4.0, -2.0, 2.0, 2.0)
    pts = pillar_points(grid, (0.0, 1.0))
    assert pts.shape == (4, 2, 3)
    assert pts[1].tolist() == [[1.0, 1.0, 0.0], [1.0, 1.0, 1.0]]  # row 0, column 1
