"""The typed inputs of the BEV and vector-map losses: what is predicted and what it is scored against.

Shapes use B batch, K BEV classes (7, contracts.md), H x W BEV pixels, Q detection queries, G target rows
(agents or map elements, padded; a bool mask marks the real ones), E predicted map elements, P points per
polyline, C map classes. Boxes and points are in the ego frame (x forward, y left, metres; heading in
radians). The containers only group tensors: each loss checks the shapes it reads and names the field.
The loss settings sit beside their losses (``bev.BEVLossWeights``, ``vector_map.VectorMapLossWeights``).
"""

from __future__ import annotations

from dataclasses import dataclass

import torch


@dataclass(frozen=True)
class VectorMapPrediction:
    """A predicted vectorised map with per-point Laplace scales (the "Vector Unc" baseline's head)."""

    points: torch.Tensor
    """float (B, E, P, 2): polyline points, ego frame metres."""
    scale: torch.Tensor
    """float (B, E, P, 2): Laplace scale b > 0 of each point coordinate, metres."""
    logits: torch.Tensor
    """float (B, E, C): class logits, one sigmoid per class (no background class)."""


@dataclass(frozen=True)
class VectorMapTargets:
    """The scene's map elements as padded polylines (superad-scenes ``map_*`` fields)."""

    polylines: torch.Tensor
    """float (B, G, P, 2): target polyline points, ego frame metres; rows past ``mask`` are padding."""
    labels: torch.Tensor
    """int (B, G): class of each row, in [0, C) where ``mask`` is set."""
    mask: torch.Tensor
    """bool (B, G): the real rows."""


@dataclass(frozen=True)
class BEVPrediction:
    """What the BEV perception predicts, as ``bev_loss`` reads it (``PerceptionOutput``'s fields)."""

    seg_mu: torch.Tensor
    """float (B, K, H, W): segmentation logits mu."""
    seg_sigma: torch.Tensor | None
    """float (B, K, H, W): per-logit noise scale sigma, or None (deterministic ablation: L_perc is CE)."""
    det_boxes: torch.Tensor
    """float (B, Q, 5): agent boxes (x, y, heading, length, width), ego frame."""
    det_logits: torch.Tensor
    """float (B, Q): agent existence logits."""
    map: VectorMapPrediction | None = None
    """The vector map, needed when the map weight is positive."""


@dataclass(frozen=True)
class BEVTargets:
    """The scene's BEV targets (superad-scenes fields of the same names)."""

    bev_semantic: torch.Tensor
    """int64 (B, H, W): class index of each BEV pixel, in [0, K)."""
    agent_boxes: torch.Tensor
    """float (B, G, 5): agent boxes (x, y, heading, length, width), ego frame; rows past the mask padding."""
    agent_mask: torch.Tensor
    """bool (B, G): the real agent rows."""
    map: VectorMapTargets | None = None
    """The map elements, needed when the map weight is positive."""
    valid: torch.Tensor | None = None
    """bool (B, H, W): pixels the segmentation terms count, or None for all."""
