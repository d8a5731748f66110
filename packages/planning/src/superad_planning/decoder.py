"""One cascade decoder layer of the diffusion planner and its prediction heads.

Per layer: BEV features sampled at the candidate's waypoints (weighted over waypoints), cross-attention to
the agent queries, cross-attention to the ego/status query, feed-forward, then a time-conditioned scale
and shift (FiLM). Differences from DiffusionDrive (planner-spec 1.7): the FFN has a residual, the query
feature is passed on to the next layer (DiffusionDrive restarts each layer from the same embedding), and
a zero-initialised linear skip from the input waypoints joins the pose residual (see CascadeLayer).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import torch
from torch import nn

from superad_contracts import BEVGrid
from superad_planning.config import PlannerConfig
from superad_planning.grid import to_grid_coords

_POINT_SCALE = 32.0
"""Metres per unit of the waypoint skip path, so its weights live near unit scale."""


@dataclass
class LayerPrediction:
    """What one decoder layer predicts for K candidates of B samples (ego frame)."""

    trajectories: torch.Tensor
    """(B, K, T, 3) poses (x, y metres; heading radians)."""
    confidence_logits: torch.Tensor
    """(B, K) candidate confidence logits."""
    intent_logits: torch.Tensor
    """(B, K, T) lane-following intent logits M_pred per pose."""


class BevPointAttention(nn.Module):
    """Sample a BEV value map at each candidate's waypoints and mix them with per-query softmax weights."""

    def __init__(self, d_model: int, num_poses: int, dropout: float) -> None:
        super().__init__()
        self.value = nn.Sequential(nn.Conv2d(d_model, d_model, 3, padding=1), nn.ReLU())
        self.weights = nn.Linear(d_model, num_poses)
        nn.init.zeros_(self.weights.weight)
        nn.init.zeros_(self.weights.bias)
        self.proj = nn.Linear(d_model, d_model)
        nn.init.xavier_uniform_(self.proj.weight)
        self.dropout = nn.Dropout(dropout)

    def value_map(self, bev: torch.Tensor) -> torch.Tensor:
        """(B, d, H, W) values to sample; independent of the candidates, so computed once per scene."""
        return self.value(bev)

    def forward(
        self, q: torch.Tensor, values: torch.Tensor, points_xy: torch.Tensor, grid: BEVGrid
    ) -> torch.Tensor:
        """q (B, K, d), values (B, d, H, W) from value_map, points (B, K, T, 2) metres -> (B, K, d)."""
        coords = to_grid_coords(points_xy, grid).to(values.dtype)
        # Off-grid waypoints read zeros: features there are unknown and the weights can learn to skip them.
        sampled = nn.functional.grid_sample(
            values, coords, mode="bilinear", padding_mode="zeros", align_corners=False
        )  # (B, d, K, T)
        w = self.weights(q).softmax(-1)  # (B, K, T)
        mixed = torch.einsum("bdkt,bkt->bkd", sampled, w)
        return q + self.dropout(self.proj(mixed))


class CascadeLayer(nn.Module):
    """One decoder layer plus its heads; predicts poses as a residual on the waypoints it was given."""

    def __init__(self, config: PlannerConfig) -> None:
        super().__init__()
        d, t = config.d_model, config.num_poses
        self.num_poses = t
        self.bev_attn = BevPointAttention(d, t, config.dropout)
        self.agent_attn = nn.MultiheadAttention(d, config.num_heads, dropout=config.dropout, batch_first=True)
        self.ego_attn = nn.MultiheadAttention(d, config.num_heads, dropout=config.dropout, batch_first=True)
        self.norm1, self.norm2, self.norm3 = nn.LayerNorm(d), nn.LayerNorm(d), nn.LayerNorm(d)
        self.drop = nn.Dropout(config.dropout)
        self.ffn = nn.Sequential(nn.Linear(d, config.ffn_dim), nn.ReLU(), nn.Linear(config.ffn_dim, d))
        self.film = nn.Sequential(nn.Mish(), nn.Linear(d, 2 * d))
        self.cls_head = nn.Sequential(
            nn.Linear(d, d),
            nn.ReLU(),
            nn.LayerNorm(d),
            nn.Linear(d, d),
            nn.ReLU(),
            nn.LayerNorm(d),
            nn.Linear(d, 1),
        )
        nn.init.constant_(self.cls_head[-1].bias, -math.log((1 - config.cls_prior) / config.cls_prior))
        self.reg_head = nn.Sequential(
            nn.Linear(d, d), nn.ReLU(), nn.Linear(d, d), nn.ReLU(), nn.Linear(d, t * 3)
        )
        self.intent_head = nn.Sequential(nn.Linear(d, d), nn.ReLU(), nn.Linear(d, t))
        # Zero-initialised linear map of the input waypoints added to the residual: the layer starts exactly
        # as DiffusionDrive (poses = MLP(q) + input points) but can learn to cancel the input noise, which the
        # MLP alone cannot reproduce precisely through the sine embedding and LayerNorms.
        self.point_skip = nn.Linear(2 * t, 2 * t)
        nn.init.zeros_(self.point_skip.weight)
        nn.init.zeros_(self.point_skip.bias)

    def forward(
        self,
        q: torch.Tensor,
        points_xy: torch.Tensor,
        values: torch.Tensor,
        grid: BEVGrid,
        agents: torch.Tensor,
        agent_pad: torch.Tensor | None,
        ego: torch.Tensor,
        time_emb: torch.Tensor,
    ) -> tuple[torch.Tensor, LayerPrediction]:
        """q (B, K, d); points (B, K, T, 2); values (B, d, H', W') from bev_attn.value_map; agents (B, A, d)
        with pad (B, A) True = ignore; ego (B, 1, d); time_emb (B, d). Returns the updated queries and this
        layer's predictions."""
        q = self.bev_attn(q, values, points_xy, grid)
        q = self.norm1(q + self.drop(self.agent_attn(q, agents, agents, key_padding_mask=agent_pad)[0]))
        q = self.norm2(q + self.drop(self.ego_attn(q, ego, ego)[0]))
        q = self.norm3(q + self.ffn(q))
        scale, shift = self.film(time_emb).unsqueeze(1).chunk(2, dim=-1)
        q = q * (1 + scale) + shift
        b, k, _ = q.shape
        reg = self.reg_head(q).view(b, k, self.num_poses, 3)
        skip = (
            self.point_skip(points_xy.flatten(-2) / _POINT_SCALE).view(b, k, self.num_poses, 2) * _POINT_SCALE
        )
        xy = reg[..., :2] + points_xy + skip
        heading = torch.tanh(reg[..., 2:]) * math.pi
        pred = LayerPrediction(
            trajectories=torch.cat([xy, heading], dim=-1),
            confidence_logits=self.cls_head(q).squeeze(-1),
            intent_logits=self.intent_head(q),
        )
        return q, pred
