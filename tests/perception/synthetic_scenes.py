"""Synthetic camera scenes with a known geometric pattern, for training tests that must not wait on scenes.

A BEV class raster (road band with a centerline, walkways, a parked-vehicle patch) is painted flat on
the ground and rendered into each camera by intersecting every pixel ray with the ground plane z = 0,
so the images and the BEV target agree exactly through the same camera model the encoder uses.
"""

from __future__ import annotations

import torch

from superad_perception.grid import BEVGrid

#: RGB in [0, 1] per BEV class (background, road, walkway, centerline, static, vehicle, pedestrian).
PALETTE = torch.tensor(
    [
        [0.35, 0.55, 0.30],
        [0.20, 0.20, 0.22],
        [0.70, 0.65, 0.60],
        [0.95, 0.85, 0.20],
        [0.50, 0.30, 0.15],
        [0.80, 0.10, 0.10],
        [0.10, 0.30, 0.90],
    ]
)
SKY = torch.tensor([0.55, 0.75, 0.95])


def semantic_raster(grid: BEVGrid, offset: float, half_width: float, car_x: float) -> torch.Tensor:
    """(H, W) int64 classes: a straight road along x at lateral `offset` with walkways and a vehicle patch."""
    c = grid.cell_centers()
    x, y = c[..., 0], c[..., 1]
    d = (y - offset).abs()
    sem = torch.zeros(grid.height, grid.width, dtype=torch.long)
    sem[(d >= half_width) & (d < half_width + 4)] = 2
    sem[d < half_width] = 1
    sem[d < grid.resolution * 0.75] = 3
    sem[((x - car_x).abs() < 3) & ((y - offset - half_width / 2).abs() < 1.5)] = 5
    return sem


def render(
    sem: torch.Tensor, grid: BEVGrid, intrinsics: torch.Tensor, cam_to_ego: torch.Tensor, hw: tuple[int, int]
) -> torch.Tensor:
    """Images (N, 3, H, W) of the ground-painted raster seen by cameras K (N, 3, 3), cam_to_ego (N, 4, 4)."""
    h, w = hw
    v, u = torch.meshgrid(
        torch.arange(h, dtype=torch.float32), torch.arange(w, dtype=torch.float32), indexing="ij"
    )
    pix = torch.stack([u, v, torch.ones_like(u)], -1).reshape(-1, 3)  # (HW, 3)
    images = []
    for k, e in zip(intrinsics, cam_to_ego):
        rays = (e[:3, :3] @ torch.linalg.solve(k, pix.T)).T  # ego-frame directions
        origin = e[:3, 3]
        down = rays[:, 2] < -1e-6
        s = torch.where(down, -origin[2] / rays[:, 2].clamp(max=-1e-6), torch.zeros_like(rays[:, 2]))
        ground = origin[:2] + s[:, None] * rays[:, :2]
        inside = down & grid.contains(ground)
        rows = ((ground[:, 0] - grid.x_min) / grid.resolution).long().clamp(0, grid.height - 1)
        cols = ((ground[:, 1] - grid.y_min) / grid.resolution).long().clamp(0, grid.width - 1)
        colour = torch.where(inside[:, None], PALETTE[sem[rows, cols]], SKY.expand(len(pix), 3))
        colour = torch.where((down & ~inside)[:, None], PALETTE[0].expand(len(pix), 3), colour)
        images.append(colour.T.reshape(3, h, w))
    return torch.stack(images)


def synthetic_batch(
    grid: BEVGrid, intrinsics: torch.Tensor, cam_to_ego: torch.Tensor, hw: tuple[int, int], seed: int
):
    """(images (B, N, 3, H, W), bev_semantic (B, H, W)) with per-sample road offsets drawn from `seed`."""
    gen = torch.Generator().manual_seed(seed)
    imgs, sems = [], []
    for b in range(intrinsics.shape[0]):
        offset = float(torch.rand(1, generator=gen) * 16 - 8)
        half = float(torch.rand(1, generator=gen) * 3 + 4)
        car_x = float(torch.rand(1, generator=gen) * 20 + 8)
        sem = semantic_raster(grid, offset, half, car_x)
        imgs.append(render(sem, grid, intrinsics[b], cam_to_ego[b], hw))
        sems.append(sem)
    return torch.stack(imgs), torch.stack(sems)
