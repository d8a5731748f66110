"""Heads on the BEV features: segmentation (mu, sigma), detection (30 queries), vectorized map (Laplace)."""

from __future__ import annotations

import math

import torch
import torch.nn.functional as F
from torch import nn

from superad_contracts import BEVGrid
from superad_perception.config import PerceptionConfig
from superad_perception.encoder import sinusoidal_encoding

#: Existence/class logit bias at init: a prior probability of 1 % (RetinaNet), stable for focal losses.
_PRIOR_BIAS = -math.log((1 - 0.01) / 0.01)


class SegmentationHead(nn.Module):
    """Per-class logit mean mu and std sigma on the BEV grid, both (B, K, H, W).

    sigma = exp(clamp(s, log sigma_min, log sigma_max)) with s a 1x1 conv output: log sigma is linear in
    the features, so a step moves sigma by a factor, not by an amount. The previous softplus(s) started
    at sigma = 0.05 where d L_perc / d sigma is ~1/30 of the gradient on mu and never left it; at
    sigma_init ~ 1 (the logit scale) the MC term has a gradient that can attenuate a confident wrong
    pixel (Kendall & Gal 2017). The clamp bounds sigma where a larger value no longer changes p-bar.
    """

    def __init__(self, cfg: PerceptionConfig) -> None:
        super().__init__()
        c, k = cfg.embed_dim, cfg.num_classes
        self.trunk = nn.Sequential(nn.Conv2d(c, c, 3, 1, 1), nn.GroupNorm(1, c), nn.GELU())
        self.mu = nn.Conv2d(c, k, 1)
        self.log_sigma = nn.Conv2d(c, k, 1)
        self.log_sigma_min, self.log_sigma_max = math.log(cfg.sigma_min), math.log(cfg.sigma_max)
        # Zero weights: every pixel starts at sigma_init and the features decide where it moves.
        nn.init.zeros_(self.log_sigma.weight)
        nn.init.constant_(self.log_sigma.bias, math.log(cfg.sigma_init))

    def forward(self, bev: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        x = self.trunk(bev)
        log_sigma = self.log_sigma(x).clamp(self.log_sigma_min, self.log_sigma_max)
        return self.mu(x), log_sigma.exp()


class QueryDecoder(nn.Module):
    """Learned queries refined by transformer decoder layers over pooled BEV tokens (B, n, C)."""

    def __init__(self, cfg: PerceptionConfig, num_queries: int) -> None:
        super().__init__()
        c = cfg.embed_dim
        self.queries = nn.Parameter(torch.randn(num_queries, c) * 0.02)
        self.memory_size = cfg.decoder_memory_size
        layer = nn.TransformerDecoderLayer(
            c,
            cfg.num_heads,
            c * cfg.ffn_ratio,
            cfg.dropout,
            activation="gelu",
            batch_first=True,
            norm_first=True,
        )
        self.decoder = nn.TransformerDecoder(layer, cfg.num_decoder_layers, norm=nn.LayerNorm(c))
        # Pooled BEV cells keep their metric position through a fixed encoding of their centres.
        centers = _pooled_centers(cfg.grid, self.memory_size)
        self.register_buffer("memory_pos", sinusoidal_encoding(centers, c), persistent=False)
        self.pos_proj = nn.Linear(c, c)

    def forward(self, bev: torch.Tensor) -> torch.Tensor:
        b = bev.shape[0]
        memory = F.adaptive_avg_pool2d(bev, self.memory_size).flatten(2).transpose(1, 2)
        memory = memory + self.pos_proj(self.memory_pos)[None]
        return self.decoder(self.queries[None].expand(b, -1, -1), memory)


def _pooled_centers(grid: BEVGrid, size: int) -> torch.Tensor:
    """Ego (x, y) centres (size * size, 2) of a size x size pooling of the grid."""
    xs = grid.x_min + (torch.arange(size, dtype=torch.float32) + 0.5) * (grid.x_max - grid.x_min) / size
    ys = grid.y_min + (torch.arange(size, dtype=torch.float32) + 0.5) * (grid.y_max - grid.y_min) / size
    gx, gy = torch.meshgrid(xs, ys, indexing="ij")
    return torch.stack([gx, gy], -1).reshape(-1, 2)


def _mlp(c: int, out: int) -> nn.Sequential:
    return nn.Sequential(nn.Linear(c, c), nn.GELU(), nn.Linear(c, out))


def _to_extent(unit: torch.Tensor, grid: BEVGrid) -> torch.Tensor:
    """Map (..., 2) values in (0, 1) to ego (x, y) inside the grid extent."""
    lo = unit.new_tensor([grid.x_min, grid.y_min])
    span = unit.new_tensor([grid.x_max - grid.x_min, grid.y_max - grid.y_min])
    return lo + unit * span


class DetectionHead(nn.Module):
    """30 agent queries -> boxes (B, Q, 5) (x, y, heading, length, width), existence logits (B, Q), feats."""

    def __init__(self, cfg: PerceptionConfig) -> None:
        super().__init__()
        self.grid = cfg.grid
        self.decoder = QueryDecoder(cfg, cfg.num_det_queries)
        self.box = _mlp(cfg.embed_dim, 6)  # x, y (unit), sin, cos, log-ish length, width
        self.logit = nn.Linear(cfg.embed_dim, 1)
        nn.init.constant_(self.logit.bias, _PRIOR_BIAS)

    def forward(self, bev: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        feats = self.decoder(bev)
        raw = self.box(feats)
        xy = _to_extent(torch.sigmoid(raw[..., :2]), self.grid)
        heading = torch.atan2(raw[..., 2], raw[..., 3] + 1.0)  # +1: heading 0 at init, no atan2(0, 0)
        size = F.softplus(raw[..., 4:6] + 1.0) + 0.1  # metres, strictly positive
        boxes = torch.cat([xy, heading[..., None], size], dim=-1)
        return boxes, self.logit(feats).squeeze(-1), feats


class VectorMapHead(nn.Module):
    """E polyline queries -> points (B, E, P, 2), Laplace scales b (B, E, P, 2), logits (B, E, n_cls)."""

    def __init__(self, cfg: PerceptionConfig) -> None:
        super().__init__()
        r = cfg.map_range
        # Map elements are clipped to an ego-centred square by the scenes, not to the BEV grid.
        self.extent = BEVGrid(-r, r, -r, r, 2 * r)
        self.e, self.p = cfg.num_map_elements, cfg.num_map_points
        self.scale_min, self.scale_max = cfg.map_scale_min, cfg.map_scale_max
        self.decoder = QueryDecoder(cfg, cfg.num_map_elements)
        self.points = _mlp(cfg.embed_dim, self.p * 2)
        self.scale = _mlp(cfg.embed_dim, self.p * 2)
        self.logits = nn.Linear(cfg.embed_dim, cfg.num_map_classes)
        nn.init.constant_(self.logits.bias, _PRIOR_BIAS)

    def forward(self, bev: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        feats = self.decoder(bev)
        b = feats.shape[0]
        pts = _to_extent(torch.sigmoid(self.points(feats).view(b, self.e, self.p, 2)), self.extent)
        # Floor by addition (keeps gradients near the floor), cap by clamp (UncAD caps b at 10).
        scale = (F.softplus(self.scale(feats).view(b, self.e, self.p, 2)) + self.scale_min).clamp_max(
            self.scale_max
        )
        return pts, scale, self.logits(feats)
