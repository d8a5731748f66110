"""`BEVPerception`: images from N cameras -> BEV features, segmentation mu/sigma, agents, vector map."""

from __future__ import annotations

from dataclasses import dataclass, fields

import torch
import torch.nn.functional as F
from torch import nn

from superad_perception.backbone import ResNetTrunk
from superad_perception.config import PerceptionConfig
from superad_perception.encoder import BEVEncoder
from superad_perception.heads import DetectionHead, SegmentationHead, VectorMapHead

# ImageNet statistics: a fixed, documented input normalisation (no pretrained weights depend on it).
_MEAN = (0.485, 0.456, 0.406)
_STD = (0.229, 0.224, 0.225)


@dataclass
class PerceptionOutput:
    """What perception hands to planning and to the losses (docs/contracts.md names; batch B, ego frame)."""

    bev_features: torch.Tensor
    """(B, C, H, W) BEV feature map on the output grid (rows along ego x, columns along ego y)."""
    seg_mu: torch.Tensor
    """(B, K=7, H, W) logit mean per BEV class."""
    seg_sigma: torch.Tensor
    """(B, K=7, H, W) positive logit std per BEV class (aleatoric, Kendall & Gal)."""
    det_boxes: torch.Tensor
    """(B, 30, 5) agent boxes (x, y, heading, length, width) in the ego frame; metres, radians."""
    det_logits: torch.Tensor
    """(B, 30) agent existence logits."""
    agent_queries: torch.Tensor
    """(B, 30, C) detection query features, for the planner's agent cross-attention."""
    map_points: torch.Tensor
    """(B, E, P, 2) vector-map polyline points (x, y), ego frame, metres."""
    map_scale: torch.Tensor
    """(B, E, P, 2) per-point Laplace scales b (metres, positive)."""
    map_logits: torch.Tensor
    """(B, E, n_cls) polyline class logits (0 road boundary, 1 lane divider), sigmoid per class."""

    def to_dict(self) -> dict[str, torch.Tensor]:
        """Field name -> tensor (e.g. for logging shapes or moving to another device)."""
        return {f.name: getattr(self, f.name) for f in fields(self)}


class BEVPerception(nn.Module):
    """Camera-only BEV perception (BEVFormer-style encoder + SUPER-AD uncertainty heads)."""

    def __init__(self, config: PerceptionConfig | None = None) -> None:
        super().__init__()
        self.config = config if config is not None else PerceptionConfig()
        cfg = self.config
        self.backbone = ResNetTrunk(
            cfg.backbone_depth, cfg.width_multiplier, cfg.feature_levels, cfg.embed_dim
        )
        self.encoder = BEVEncoder(cfg, len(cfg.feature_levels))
        c = cfg.embed_dim
        # Back to the output grid after the coarser query grid: bilinear upsampling then a 3x3 conv.
        self.upsample = nn.Sequential(nn.Conv2d(c, c, 3, 1, 1), nn.GroupNorm(1, c), nn.GELU())
        self.seg_head = SegmentationHead(cfg)
        self.det_head = DetectionHead(cfg)
        self.map_head = VectorMapHead(cfg)
        self.register_buffer("img_mean", torch.tensor(_MEAN).view(1, 3, 1, 1), persistent=False)
        self.register_buffer("img_std", torch.tensor(_STD).view(1, 3, 1, 1), persistent=False)

    def forward(
        self, images: torch.Tensor, intrinsics: torch.Tensor, cam_to_ego: torch.Tensor
    ) -> PerceptionOutput:
        """Run the model.

        Args:
            images: (B, N, 3, H_img, W_img) float RGB in [0, 1].
            intrinsics: (B, N, 3, 3) pinhole K at H_img x W_img.
            cam_to_ego: (B, N, 4, 4) camera (x right, y down, z forward) to ego transforms.
        """
        _check_inputs(images, intrinsics, cam_to_ego)
        b, n, _, h_img, w_img = images.shape
        flat = (images.reshape(b * n, 3, h_img, w_img) - self.img_mean) / self.img_std
        feats = self.backbone(flat)
        bev = self.encoder(feats, intrinsics, cam_to_ego, (h_img, w_img))
        grid = self.config.grid
        if bev.shape[-2:] != (grid.height, grid.width):
            bev = F.interpolate(bev, size=(grid.height, grid.width), mode="bilinear", align_corners=False)
        bev = bev + self.upsample(bev)
        seg_mu, seg_sigma = self.seg_head(bev)
        det_boxes, det_logits, agent_queries = self.det_head(bev)
        map_points, map_scale, map_logits = self.map_head(bev)
        return PerceptionOutput(
            bev_features=bev,
            seg_mu=seg_mu,
            seg_sigma=seg_sigma,
            det_boxes=det_boxes,
            det_logits=det_logits,
            agent_queries=agent_queries,
            map_points=map_points,
            map_scale=map_scale,
            map_logits=map_logits,
        )


def _check_inputs(images: torch.Tensor, intrinsics: torch.Tensor, cam_to_ego: torch.Tensor) -> None:
    if not isinstance(images, torch.Tensor) or not images.is_floating_point():
        raise TypeError(
            f"images must be a float tensor in [0, 1], got {getattr(images, 'dtype', type(images))}"
        )
    if images.dim() != 5 or images.shape[2] != 3:
        raise ValueError(f"images must be (B, N, 3, H, W), got {tuple(images.shape)}")
    bn = tuple(images.shape[:2])
    if tuple(intrinsics.shape) != bn + (3, 3):
        raise ValueError(f"intrinsics must be {bn + (3, 3)}, got {tuple(intrinsics.shape)}")
    if tuple(cam_to_ego.shape) != bn + (4, 4):
        raise ValueError(f"cam_to_ego must be {bn + (4, 4)}, got {tuple(cam_to_ego.shape)}")
    # Cheap reductions that catch the usual mistakes: uint8-range images, a zero K, a non-rigid pose
    # (the projection inverts poses as R^T, -R^T t).
    lo, hi = float(images.min()), float(images.max())
    if lo < -1e-3 or hi > 1 + 1e-3:
        raise ValueError(f"images must lie in [0, 1] (divide uint8 by 255), got range [{lo:.3g}, {hi:.3g}]")
    if not (intrinsics[..., 0, 0] > 0).all() or not (intrinsics[..., 1, 1] > 0).all():
        raise ValueError("intrinsics must have positive focal lengths fx = K[0, 0] and fy = K[1, 1]")
    rot = cam_to_ego[..., :3, :3].double()
    eye = torch.eye(3, dtype=rot.dtype, device=rot.device)
    err = float((rot.transpose(-1, -2) @ rot - eye).abs().max()) if rot.numel() else 0.0
    if err > 1e-3:
        raise ValueError(f"cam_to_ego rotations must be orthonormal (rigid); max |R^T R - I| = {err:.3g}")
