"""Laplace NLL for vectorized map points (UncAD, the "Vector Unc" baseline) with polyline matching.

Per point and axis j: NLL = log(2 b_j) + |p_j - mu_j| / b_j (metres). Predicted polylines are matched
one-to-one to ground-truth ones by Hungarian matching on the mean point L1 distance plus a class
cost; a polyline may match in either direction when `allow_reverse` (a road boundary has no
preferred direction), and the loss then uses the matched direction.
"""

from __future__ import annotations

from dataclasses import dataclass

import torch

from superad_losses.focal import sigmoid_focal_loss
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


@dataclass
class VectorMapLoss:
    """Vector-map loss terms (scalars) and the matching used."""

    total: torch.Tensor
    """nll_weight * nll + cls_weight * cls."""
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
    map_points: torch.Tensor,
    map_scale: torch.Tensor,
    map_logits: torch.Tensor,
    gt_polylines: torch.Tensor,
    gt_labels: torch.Tensor,
    gt_mask: torch.Tensor,
    *,
    nll_weight: float = 1.0,
    cls_weight: float = 1.0,
    cost_points: float = 1.0,
    cost_cls: float = 1.0,
    allow_reverse: bool = True,
    scale_min: float = 1e-3,
    focal_gamma: float = 2.0,
) -> VectorMapLoss:
    """Match predicted polylines to ground truth, then Laplace NLL on points and focal on classes.

    Args:
        map_points: (B, E, P, 2) predicted points; map_scale: (B, E, P, 2) Laplace scales b > 0.
        map_logits: (B, E, C) class logits (sigmoid per class, no background class).
        gt_polylines: (B, G, P, 2) targets (map_polylines); gt_labels: (B, G) int64; gt_mask: (B, G) bool.
    """
    if map_points.dim() != 4 or map_points.shape[-1] != 2 or map_scale.shape != map_points.shape:
        raise ValueError(
            f"vector_map_loss: map_points and map_scale must be (B, E, P, 2), got {tuple(map_points.shape)} "
            f"and {tuple(map_scale.shape)}"
        )
    b, e, p, _ = map_points.shape
    if map_logits.dim() != 3 or map_logits.shape[:2] != (b, e):
        raise ValueError(
            f"vector_map_loss: map_logits must be (B={b}, E={e}, C), got {tuple(map_logits.shape)}"
        )
    if gt_polylines.dim() != 4 or gt_polylines.shape[0] != b or gt_polylines.shape[2:] != (p, 2):
        raise ValueError(
            f"vector_map_loss: gt_polylines must be (B={b}, G, P={p}, 2), got {tuple(gt_polylines.shape)}"
        )
    g = gt_polylines.shape[1]
    if gt_labels.shape != (b, g) or gt_mask.shape != (b, g) or gt_mask.dtype != torch.bool:
        raise ValueError(f"vector_map_loss: gt_labels and bool gt_mask must be (B={b}, G={g})")
    n_cls = map_logits.shape[-1]
    if gt_mask.any() and (int(gt_labels[gt_mask].min()) < 0 or int(gt_labels[gt_mask].max()) >= n_cls):
        raise ValueError(f"vector_map_loss: gt_labels must lie in [0, {n_cls}) on valid rows")
    cls_targets = torch.zeros_like(map_logits)
    prob = torch.sigmoid(map_logits.detach())
    matches = []
    nll_terms = []
    for i in range(b):
        gt = gt_polylines[i][gt_mask[i]]
        labels = gt_labels[i][gt_mask[i]].long()
        cost_fwd = polyline_l1(map_points[i].detach(), gt)
        if allow_reverse:
            cost_rev = polyline_l1(map_points[i].detach(), gt.flip(1))
            reversed_ = cost_rev < cost_fwd
            geo = torch.minimum(cost_fwd, cost_rev)
        else:
            reversed_ = torch.zeros_like(cost_fwd, dtype=torch.bool)
            geo = cost_fwd
        cost = cost_points * geo - cost_cls * prob[i][:, labels]
        pi, gi = hungarian_match(cost)
        rev = reversed_[pi, gi]
        matches.append((pi, gi, rev))
        cls_targets[i, pi, labels[gi]] = 1.0
        if gi.numel():
            target = torch.where(rev[:, None, None], gt[gi].flip(1), gt[gi])
            nll_terms.append(
                laplace_nll(
                    map_points[i, pi], map_scale[i, pi], target, scale_min=scale_min, reduction="none"
                )
            )
    cls = sigmoid_focal_loss(map_logits, cls_targets, gamma=focal_gamma, alpha=0.25)
    if nll_terms:
        nll = torch.cat(nll_terms).mean()
    else:
        nll = (map_points.sum() + map_scale.sum()) * 0.0
    return VectorMapLoss(total=nll_weight * nll + cls_weight * cls, nll=nll, cls=cls, matches=matches)
