"""Reading a score map along candidate paths: the map reader and the minimum along each path."""

from __future__ import annotations

from collections.abc import Callable

import torch

from superad_contracts import BEVGrid
from superad_planning.config import MapSampling, ScoringConfig
from superad_planning.grid import sample_bev
from superad_planning.path_sampling import densify_paths, footprint_offsets, footprint_points

ScoreFn = Callable[[torch.Tensor], torch.Tensor]
"""points_xy (B, M, 2) ego-frame metres -> (B, M) scores in [0, 1]."""


def map_score_fn(
    score_map: torch.Tensor, grid: BEVGrid, outside_score: float = 0.5, sampling: MapSampling = "nearest"
) -> ScoreFn:
    """A score_fn reading a (B, H, W) map in [0, 1] on the contracts.md grid.

    `nearest` (default) reads the pixel containing each point, so a path that enters a non-drivable pixel
    sees its full value (the paper discards paths *intersecting* such pixels); `bilinear` blends the four
    nearest pixel centres. Off-grid points score `outside_score` (unknown rather than non-drivable).
    """
    if sampling not in ("nearest", "bilinear"):
        raise ValueError(f"map_score_fn: sampling must be 'nearest' or 'bilinear', got {sampling!r}")
    if score_map.dim() != 3 or tuple(score_map.shape[1:]) != (grid.height, grid.width):
        raise ValueError(
            f"map_score_fn: expected a (B, {grid.height}, {grid.width}) map, got {tuple(score_map.shape)}"
        )
    maps = score_map.unsqueeze(1)

    def score_fn(points_xy: torch.Tensor) -> torch.Tensor:
        values = sample_bev(
            maps, points_xy.to(maps.dtype), grid, padding_mode="border", mode=sampling
        ).squeeze(1)
        return torch.where(grid.contains(points_xy), values, torch.full_like(values, outside_score))

    return score_fn


def path_min_scores(trajectories: torch.Tensor, score_fn: ScoreFn, config: ScoringConfig) -> torch.Tensor:
    """(B, K) minimum of score_fn over the `config.footprint` points of the ego box placed at dense samples
    of each candidate path (a swept footprint), the box shrunk by `config.footprint_margin` on every side."""
    points, headings = densify_paths(trajectories, config.path_step_m, config.max_samples_per_segment)
    if config.footprint != "axle":
        margin = 2 * config.footprint_margin
        offsets = footprint_offsets(
            config.footprint_length - margin,
            config.footprint_width - margin,
            config.rear_axle_to_center,
            config.footprint,
        )
        points = footprint_points(points, headings, offsets)
    b, k, m, _ = points.shape
    values = score_fn(points.reshape(b, k * m, 2))
    if not isinstance(values, torch.Tensor) or tuple(values.shape) != (b, k * m):
        got = tuple(values.shape) if isinstance(values, torch.Tensor) else type(values).__name__
        raise ValueError(f"score_fn must return a (B, M) = ({b}, {k * m}) tensor, got {got}")
    if not torch.isfinite(values).all() or float(values.min()) < 0.0 or float(values.max()) > 1.0:
        raise ValueError(
            f"score_fn must return finite values in [0, 1], got range "
            f"[{float(values.min())}, {float(values.max())}]"
        )
    return values.reshape(b, k, m).amin(dim=-1)
