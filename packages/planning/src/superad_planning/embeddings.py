"""Sinusoidal embeddings of waypoints (DAB-DETR style) and of diffusion timesteps."""

from __future__ import annotations

import math

import torch
from torch import nn


def sine_point_embedding(points_xy: torch.Tensor, dim: int, temperature: float = 10000.0) -> torch.Tensor:
    """Waypoints (..., 2) metres -> (..., dim) as [emb(y), emb(x)], dim/2 interleaved sin/cos each.

    Positions are used in metres times 2 pi, as DiffusionDrive; the frequency ladder spans ~1e4.
    """
    half = dim // 2
    i = torch.arange(half, device=points_xy.device, dtype=points_xy.dtype)
    freqs = temperature ** (2 * torch.div(i, 2, rounding_mode="floor") / half)
    pos = points_xy[..., None] * (2 * math.pi) / freqs  # (..., 2, half)
    emb = torch.stack([pos[..., 0::2].sin(), pos[..., 1::2].cos()], dim=-1).flatten(-2)
    return torch.cat([emb[..., 1, :], emb[..., 0, :]], dim=-1)


def sinusoidal_time_embedding(t: torch.Tensor, dim: int) -> torch.Tensor:
    """Integer timesteps (B,) -> (B, dim) as [sin, cos] with log-spaced frequencies."""
    half = dim // 2
    scale = math.log(10000.0) / max(half - 1, 1)
    freqs = torch.exp(-scale * torch.arange(half, device=t.device, dtype=torch.float32))
    arg = t.float()[:, None] * freqs[None]
    return torch.cat([arg.sin(), arg.cos()], dim=-1)


class TimeEmbedding(nn.Module):
    """Timestep (B,) -> (B, d) through a sinusoidal code and an MLP (Linear, Mish, Linear)."""

    def __init__(self, d_model: int) -> None:
        super().__init__()
        self.d_model = d_model
        self.mlp = nn.Sequential(nn.Linear(d_model, 4 * d_model), nn.Mish(), nn.Linear(4 * d_model, d_model))

    def forward(self, t: torch.Tensor) -> torch.Tensor:
        return self.mlp(sinusoidal_time_embedding(t, self.d_model))


class TrajectoryEmbedding(nn.Module):
    """Candidate waypoints (B, K, T, 2) metres -> candidate queries (B, K, d).

    Besides the sine code (DiffusionDrive), each point's coordinates divided by `coord_scale` metres enter
    directly: the heads regress poses as a residual on these points, and a linear path to the positions
    makes that residual far easier to learn than through aliased high-frequency sines alone.
    """

    def __init__(self, num_poses: int, point_dim: int, d_model: int, coord_scale: float = 32.0) -> None:
        super().__init__()
        self.point_dim = point_dim
        self.coord_scale = coord_scale
        self.mlp = nn.Sequential(
            nn.Linear(num_poses * (point_dim + 2), d_model),
            nn.ReLU(),
            nn.LayerNorm(d_model),
            nn.Linear(d_model, d_model),
        )

    def forward(self, points_xy: torch.Tensor) -> torch.Tensor:
        code = torch.cat(
            [sine_point_embedding(points_xy, self.point_dim), points_xy / self.coord_scale], dim=-1
        )
        return self.mlp(code.flatten(-2))
