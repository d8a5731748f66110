"""Laplace NLL for vectorized map points (UncAD, the "Vector Unc" baseline) with polyline matching.

Per point and axis j: NLL = log(2 b_j) + |p_j - mu_j| / b_j (metres). Predicted polylines are matched
one-to-one to ground-truth ones by Hungarian matching on the mean point L1 distance plus a class
cost; a polyline may match in either direction when `weights.allow_reverse` (a road boundary has no
preferred direction), and the loss then uses the matched direction.
"""

from __future__ import annotations

from dataclasses import dataclass

import torch

from superad_losses.focal import sigmoid_focal_loss
from superad_losses.inputs import VectorMapPrediction, VectorMapTargets
from superad_losses.matching import hungarian_match
from superad_losses.reduction import Reduction, masked_reduce


def laplace_nll(
    pred: torch.Tensor,
    scale: torch.Tensor,
    target: torch.Tensor,
    *,
    scale_min: float = 1e-3,
    valid: torch.Tensor | None = None,
    reduction: Reduction = "mean",
) -> torch.Tensor:
    """Element-wise Laplace negative log-likelihood log(2 b) + |target - pred| / b.

    `scale` is floored at `scale_min` so b -> 0 gives a large but finite loss (and gradient).
    """
    if not (pred.shape == scale.shape == target.shape):
        raise ValueError(
            f"laplace_nll: pred {tuple(pred.shape)}, scale {tuple(scale.shape)} and "
            f"target {tuple(target.shape)} must match"
        )
    if not scale_min > 0:
        raise ValueError(f"laplace_nll: scale_min must be > 0, got {scale_min}")
    b = scale.clamp_min(scale_min)
    loss = torch.log(2 * b) + (target - pred).abs() / b
    return masked_reduce(loss, valid, reduction)


@dataclass(frozen=True)
class VectorMapLossWeights:
    """Term weights, matching costs and numerics of ``vector_map_loss``."""

    nll: float = 1.0
    """Weight of the Laplace NLL of matched points in ``total``."""
    cls: float = 1.0
    """Weight of the sigmoid focal class loss in ``total``."""
    cost_points: float = 1.0
    """Matching cost weight of the mean point L1 distance."""
    cost_cls: float = 1.0
    """Matching cost weight of -sigmoid(logit) of the target's class."""
    allow_reverse: bool = True
    """Let a polyline match back to front (a road boundary has no preferred direction)."""
    scale_min: float = 1e-3
    """Floor of the Laplace scale b, so b -> 0 gives a large but finite loss."""
    focal_gamma: float = 2.0
    """Focusing exponent of the class focal loss."""


@dataclass
class VectorMapLoss:
    """Vector-map loss terms (scalars) and the matching used."""

    total: torch.Tensor
    """weights.nll * nll + weights.cls * cls."""
    nll: torch.Tensor
    """Laplace NLL averaged over the points and axes of matched polylines (0 without ground truth)."""
    cls: torch.Tensor
    """Sigmoid focal classification loss over all predicted elements and classes."""
    matches: list[tuple[torch.Tensor, torch.Tensor, torch.Tensor]]
    """Per sample (pred_idx, gt_idx, reversed): reversed says the GT points were matched back to front."""


def polyline_l1(pred: torch.Tensor, gt: torch.Tensor) -> torch.Tensor:
    """Mean point L1 distance between polylines pred (E, P, 2) and gt (G, P, 2): (E, G)."""
    return (pred[:, None] - gt[None]).abs().mean(dim=(-1, -2))


def vector_map_loss(
    pred: VectorMapPrediction,
    target: VectorMapTargets,
    weights: VectorMapLossWeights = VectorMapLossWeights(),
) -> VectorMapLoss:
    """Match predicted polylines to ground truth, then Laplace NLL on points and focal on classes.

    Args:
        pred: points (B, E, P, 2), Laplace scales (B, E, P, 2) b > 0, class logits (B, E, C) (sigmoid per
            class, no background class).
        target: polylines (B, G, P, 2) (the scenes' map_polylines), labels (B, G) int, mask (B, G) bool.
        weights: term weights, matching costs, whether a match may run back to front, numerics.
    """
    map_points, map_scale, map_logits = pred.points, pred.scale, pred.logits
    gt_polylines, gt_labels, gt_mask = target.polylines, target.labels, target.mask
    w = weights
    if map_points.dim() != 4 or map_points.shape[-1] != 2 or map_scale.shape != map_points.shape:
        raise ValueError(
            f"vector_map_loss: pred.points and pred.scale must be (B, E, P, 2), got "
            f"{tuple(map_points.shape)} and {tuple(map_scale.shape)}"
        )
    b, e, p, _ = map_points.shape
    if map_logits.dim() != 3 or map_logits.shape[:2] != (b, e):
        raise ValueError(
            f"vector_map_loss: pred.logits must be (B={b}, E={e}, C), got {tuple(map_logits.shape)}"
        )
    if gt_polylines.dim() != 4 or gt_polylines.shape[0] != b or gt_polylines.shape[2:] != (p, 2):
        raise ValueError(
            f"vector_map_loss: target.polylines must be (B={b}, G, P={p}, 2), got {tuple(gt_polylines.shape)}"
        )
    g = gt_polylines.shape[1]
    if gt_labels.shape != (b, g) or gt_mask.shape != (b, g) or gt_mask.dtype != torch.bool:
        raise ValueError(f"vector_map_loss: target.labels and bool target.mask must be (B={b}, G={g})")
    n_cls = map_logits.shape[-1]
    if gt_mask.any() and (int(gt_labels[gt_mask].min()) < 0 or int(gt_labels[gt_mask].max()) >= n_cls):
        raise ValueError(f"vector_map_loss: target.labels must lie in [0, {n_cls}) on valid rows")
    cls_targets = torch.zeros_like(map_logits)
    prob = torch.sigmoid(map_logits.detach())
    matches = []
    nll_terms = []
    for i in range(b):
        gt = gt_polylines[i][gt_mask[i]]
        labels = gt_labels[i][gt_mask[i]].long()
        cost_fwd = polyline_l1(map_points[i].detach(), gt)
        if w.allow_reverse:
            cost_rev = polyline_l1(map_points[i].detach(), gt.flip(1))
            reversed_ = cost_rev < cost_fwd
            geo = torch.minimum(cost_fwd, cost_rev)
        else:
            reversed_ = torch.zeros_like(cost_fwd, dtype=torch.bool)
            geo = cost_fwd
        cost = w.cost_points * geo - w.cost_cls * prob[i][:, labels]
        pi, gi = hungarian_match(cost)
        rev = reversed_[pi, gi]
        matches.append((pi, gi, rev))
        cls_targets[i, pi, labels[gi]] = 1.0
        if gi.numel():
            matched = torch.where(rev[:, None, None], gt[gi].flip(1), gt[gi])
            nll_terms.append(
                laplace_nll(
                    map_points[i, pi], map_scale[i, pi], matched, scale_min=w.scale_min, reduction="none"
                )
            )
    cls = sigmoid_focal_loss(map_logits, cls_targets, gamma=w.focal_gamma, alpha=0.25)
    if nll_terms:
        nll = torch.cat(nll_terms).mean()
    else:
        nll = (map_points.sum() + map_scale.sum()) * 0.0
    return VectorMapLoss(total=w.nll * nll + w.cls * cls, nll=nll, cls=cls, matches=matches)
