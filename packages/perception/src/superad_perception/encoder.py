"""Transformer BEV encoder: learned BEV queries, pillar spatial cross-attention into every camera, BEV mixing.

Each query owns a pillar of reference points (its cell centre at `pillar_heights`); the points are
projected into every camera (`geometry.project_points`), each head samples image features bilinearly at
the projected points plus learned offsets on every feature level, and the samples are combined with
softmax attention weights over the points that the camera sees; the per-camera results are averaged
over the cameras that see any point of the pillar (BEVFormer's spatial cross-attention, pure PyTorch).
"""

from __future__ import annotations

import math

import torch
import torch.nn.functional as F
from torch import nn

from superad_perception.config import PerceptionConfig
from superad_perception.geometry import pillar_points, project_points
from superad_perception.grid import cell_centers


def sinusoidal_encoding(
    points_xy: torch.Tensor, dim: int, min_wavelength: float = 2.0, max_wavelength: float = 256.0
) -> torch.Tensor:
    """Fixed sin/cos encoding (..., dim) of metric ego points (..., 2): dim / 4 wavelengths per axis.

    Wavelengths (metres) are spaced geometrically from min_wavelength to max_wavelength, so the finest
    one resolves neighbouring cells and the coarsest stays unambiguous over the whole grid.
    """
    if dim % 4:
        raise ValueError(f"sinusoidal_encoding needs dim divisible by 4, got {dim}")
    n = dim // 4
    steps = torch.arange(n, dtype=torch.float32, device=points_xy.device) / max(n - 1, 1)
    wavelengths = min_wavelength * (max_wavelength / min_wavelength) ** steps
    angles = points_xy[..., :, None] * (2 * math.pi / wavelengths)  # (..., 2, n)
    return torch.cat([angles.sin(), angles.cos()], dim=-1).flatten(-2)


class SpatialCrossAttention(nn.Module):
    """Multi-head, multi-level deformable sampling of camera features at projected pillar points."""

    def __init__(self, dim: int, heads: int, levels: int, anchors: int, points: int, dropout: float) -> None:
        super().__init__()
        self.dim, self.heads, self.levels, self.anchors, self.points = dim, heads, levels, anchors, points
        n_samples = heads * levels * anchors * points
        self.offsets = nn.Linear(dim, n_samples * 2)
        self.weights = nn.Linear(dim, n_samples)
        self.value = nn.Linear(dim, dim)
        self.out = nn.Linear(dim, dim)
        self.drop = nn.Dropout(dropout)
        nn.init.zeros_(self.offsets.weight)
        nn.init.zeros_(self.weights.weight)
        nn.init.zeros_(self.weights.bias)
        # Offsets start on a ring (one feature pixel per point index, a direction per head), as BEVFormer.
        with torch.no_grad():
            ang = torch.arange(heads, dtype=torch.float32) * (2 * math.pi / heads)
            ring = torch.stack([ang.cos(), ang.sin()], -1)  # (h, 2)
            radius = torch.arange(points, dtype=torch.float32)  # first point sits on the reference
            bias = ring[:, None, None, None, :] * radius[None, None, None, :, None]
            bias = bias.expand(heads, levels, anchors, points, 2)
            self.offsets.bias.copy_(bias.reshape(-1))

    def forward(
        self,
        query: torch.Tensor,
        ref_grid: torch.Tensor,
        ref_valid: torch.Tensor,
        features: list[torch.Tensor],
    ) -> torch.Tensor:
        """Attend from BEV queries to camera features.

        Args:
            query: (B, Q, C) BEV queries (positional encoding already added).
            ref_grid: (B, N, Q, Z, 2) normalized image coordinates of the pillar points per camera.
            ref_valid: (B, N, Q, Z) bool, which pillar points each camera sees.
            features: per level (B * N, C, H_l, W_l) camera features.

        Returns:
            (B, Q, C) aggregated features (before the residual).
        """
        b, n, q, z, _ = ref_grid.shape
        h, lv, p, c = self.heads, self.levels, self.points, self.dim
        d = c // h
        offsets = self.offsets(query).view(b, q, h, lv, z, p, 2)
        logits = self.weights(query).view(b, q, h, lv, z, p)
        # Invalid anchors get no weight; softmax over (level, anchor, point) per camera and head.
        mask = ref_valid[:, :, :, None, None, :, None]  # (B, N, Q, 1, 1, Z, 1)
        logits = logits[:, None].expand(b, n, q, h, lv, z, p)
        # A finite fill then a multiply (not -inf) so pillars a camera does not see get exactly 0 weight
        # without NaN in forward or backward.
        logits = logits.masked_fill(~mask, -1e4).reshape(b, n, q, h, lv * z * p)
        attn = torch.softmax(logits, dim=-1).view(b, n, q, h, lv, z, p) * mask
        out = query.new_zeros(b, n, q, h, d)
        for level, feat in enumerate(features):
            hf, wf = feat.shape[-2:]
            value = self.value(feat.flatten(2).transpose(1, 2))  # (B*N, H_l*W_l, C)
            value = value.transpose(1, 2).reshape(b * n * h, d, hf, wf)
            norm = torch.tensor([2.0 / wf, 2.0 / hf], device=query.device, dtype=query.dtype)
            loc = (
                ref_grid[:, :, :, None, :, None, :] + offsets[:, None, :, :, level] * norm
            )  # (B,N,Q,h,Z,P,2)
            loc = loc.permute(0, 1, 3, 2, 4, 5, 6).reshape(b * n * h, q, z * p, 2)
            sampled = F.grid_sample(value, loc, mode="bilinear", padding_mode="zeros", align_corners=False)
            sampled = sampled.view(b, n, h, d, q, z * p)
            w = attn[:, :, :, :, level].reshape(b, n, q, h, z * p).permute(0, 1, 3, 2, 4)  # (B,N,h,Q,ZP)
            out = out + torch.einsum("bnhdqk,bnhqk->bnqhd", sampled, w)
        seen = ref_valid.any(dim=-1).to(query.dtype)  # (B, N, Q)
        out = (out * seen[..., None, None]).sum(1) / seen.sum(1).clamp_min(1.0)[..., None, None]
        return self.drop(self.out(out.reshape(b, q, c)))


class ConvMixer(nn.Module):
    """BEV mixing by a depthwise 3x3 conv and a pointwise conv (cheap spatial context)."""

    def __init__(self, dim: int) -> None:
        super().__init__()
        self.dw = nn.Conv2d(dim, dim, 3, 1, 1, groups=dim)
        self.pw = nn.Conv2d(dim, dim, 1)

    def forward(self, x: torch.Tensor, hw: tuple[int, int]) -> torch.Tensor:
        b, q, c = x.shape
        grid = x.transpose(1, 2).reshape(b, c, *hw)
        return self.pw(F.gelu(self.dw(grid))).flatten(2).transpose(1, 2)


class AttentionMixer(nn.Module):
    """BEV mixing by full self-attention over the query grid (positional encoding on queries and keys)."""

    def __init__(self, dim: int, heads: int, dropout: float) -> None:
        super().__init__()
        self.attn = nn.MultiheadAttention(dim, heads, dropout=dropout, batch_first=True)

    def forward(self, x: torch.Tensor, pos: torch.Tensor) -> torch.Tensor:
        qk = x + pos
        return self.attn(qk, qk, x, need_weights=False)[0]


class BEVEncoderLayer(nn.Module):
    """Cross-attention, BEV mixing and FFN, each followed by add & norm (post-norm, as BEVFormer)."""

    def __init__(self, cfg: PerceptionConfig, levels: int) -> None:
        super().__init__()
        c = cfg.embed_dim
        self.sca = SpatialCrossAttention(
            c, cfg.num_heads, levels, len(cfg.pillar_heights), cfg.points_per_anchor, cfg.dropout
        )
        self.mixer: nn.Module = (
            ConvMixer(c) if cfg.bev_mixer == "conv" else AttentionMixer(c, cfg.num_heads, cfg.dropout)
        )
        self.ffn = nn.Sequential(
            nn.Linear(c, c * cfg.ffn_ratio),
            nn.GELU(),
            nn.Dropout(cfg.dropout),
            nn.Linear(c * cfg.ffn_ratio, c),
        )
        self.norm1, self.norm2, self.norm3 = nn.LayerNorm(c), nn.LayerNorm(c), nn.LayerNorm(c)

    def forward(
        self,
        x: torch.Tensor,
        pos: torch.Tensor,
        hw: tuple[int, int],
        ref_grid: torch.Tensor,
        ref_valid: torch.Tensor,
        features: list[torch.Tensor],
    ) -> torch.Tensor:
        x = self.norm1(x + self.sca(x + pos, ref_grid, ref_valid, features))
        mixed = self.mixer(x, hw) if isinstance(self.mixer, ConvMixer) else self.mixer(x, pos)
        x = self.norm2(x + mixed)
        return self.norm3(x + self.ffn(x))


class BEVEncoder(nn.Module):
    """Learned BEV queries on `cfg.query_grid`, refined by `num_encoder_layers` layers.

    forward(features, intrinsics (B, N, 3, 3), cam_to_ego (B, N, 4, 4), image_hw) -> (B, C, H_q, W_q),
    rows along ego x, columns along ego y (contracts.md grid at the query resolution).
    """

    def __init__(self, cfg: PerceptionConfig, levels: int) -> None:
        super().__init__()
        self.cfg = cfg
        qgrid = cfg.query_grid
        self.hw = (qgrid.height, qgrid.width)
        c = cfg.embed_dim
        self.queries = nn.Parameter(torch.randn(qgrid.height * qgrid.width, c) * 0.02)
        self.pos_proj = nn.Linear(c, c)
        self.register_buffer(
            "pos_raw", sinusoidal_encoding(cell_centers(qgrid).reshape(-1, 2), c), persistent=False
        )
        self.register_buffer("pillars", pillar_points(qgrid, cfg.pillar_heights), persistent=False)
        self.layers = nn.ModuleList(BEVEncoderLayer(cfg, levels) for _ in range(cfg.num_encoder_layers))

    def forward(
        self,
        features: list[torch.Tensor],
        intrinsics: torch.Tensor,
        cam_to_ego: torch.Tensor,
        image_hw: tuple[int, int],
    ) -> torch.Tensor:
        b, n = intrinsics.shape[:2]
        q, z = self.pillars.shape[:2]
        pts = self.pillars.reshape(1, q * z, 3).expand(b, q * z, 3).to(intrinsics.dtype)
        proj = project_points(pts, intrinsics, cam_to_ego, image_hw, self.cfg.min_depth)
        ref_grid = proj.grid.view(b, n, q, z, 2).to(features[0].dtype)
        ref_valid = proj.valid.view(b, n, q, z)
        pos = self.pos_proj(self.pos_raw)[None].expand(b, q, -1)
        x = self.queries[None].expand(b, q, -1)
        for layer in self.layers:
            x = layer(x, pos, self.hw, ref_grid, ref_valid, features)
        return x.transpose(1, 2).reshape(b, -1, *self.hw)
