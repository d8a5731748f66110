"""Detection loss: Hungarian matching on existence + L1 box cost, then BCE (or focal) + L1 (DETR-style).

Boxes are (x, y, heading, length, width) in the ego frame (metres, radians); the heading term uses the
wrapped angle difference so -pi and pi are the same heading.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import torch
import torch.nn.functional as F

from superad_losses.focal import sigmoid_focal_loss
from superad_losses.matching import hungarian_match


def wrap_angle(a: torch.Tensor) -> torch.Tensor:
    """Angles wrapped to [-pi, pi)."""
    return torch.remainder(a + math.pi, 2 * math.pi) - math.pi


def box_l1(pred: torch.Tensor, gt: torch.Tensor) -> torch.Tensor:
    """Mean L1 over the 5 box components (heading wrapped) of boxes broadcast together (..., 5) -> (...)."""
    diff = pred - gt
    diff = torch.cat([diff[..., :2], wrap_angle(diff[..., 2:3]), diff[..., 3:]], dim=-1)
    return diff.abs().mean(-1)


@dataclass
class DetectionLoss:
    """Detection loss terms (scalars) and the matching used."""

    total: torch.Tensor
    """cls_weight * cls + box_weight * box."""
    cls: torch.Tensor
    """Existence classification loss, averaged over all queries."""
    box: torch.Tensor
    """L1 box loss, averaged over matched ground-truth boxes (0 without any)."""
    matches: list[tuple[torch.Tensor, torch.Tensor]]
    """Per sample (pred_idx, gt_idx): indices into queries and into the valid ground-truth rows."""


def _check_boxes(
    pred_boxes: torch.Tensor, pred_logits: torch.Tensor, gt_boxes: torch.Tensor, gt_mask: torch.Tensor
) -> None:
    if pred_boxes.dim() != 3 or pred_boxes.shape[-1] != 5:
        raise ValueError(f"detection_loss: pred_boxes must be (B, Q, 5), got {tuple(pred_boxes.shape)}")
    if pred_logits.shape != pred_boxes.shape[:2]:
        raise ValueError(
            f"detection_loss: pred_logits must be {tuple(pred_boxes.shape[:2])}, "
            f"got {tuple(pred_logits.shape)}"
        )
    if gt_boxes.dim() != 3 or gt_boxes.shape[0] != pred_boxes.shape[0] or gt_boxes.shape[-1] != 5:
        raise ValueError(f"detection_loss: gt_boxes must be (B, G, 5), got {tuple(gt_boxes.shape)}")
    if gt_mask.shape != gt_boxes.shape[:2] or gt_mask.dtype != torch.bool:
        raise ValueError(
            f"detection_loss: gt_mask must be bool {tuple(gt_boxes.shape[:2])}, "
            f"got {gt_mask.dtype} {tuple(gt_mask.shape)}"
        )


def detection_loss(
    pred_boxes: torch.Tensor,
    pred_logits: torch.Tensor,
    gt_boxes: torch.Tensor,
    gt_mask: torch.Tensor,
    *,
    cls_weight: float = 1.0,
    box_weight: float = 1.0,
    cost_cls: float = 1.0,
    cost_box: float = 1.0,
    focal_gamma: float | None = None,
) -> DetectionLoss:
    """Set-prediction loss for agent boxes.

    Args:
        pred_boxes: (B, Q, 5) predicted boxes (det_boxes).
        pred_logits: (B, Q) existence logits (det_logits).
        gt_boxes: (B, G, 5) ground-truth boxes (agent_boxes); rows past gt_mask are ignored.
        gt_mask: (B, G) bool, real ground-truth rows (agent_mask).
        cls_weight, box_weight: weights of the two terms in `total`.
        cost_cls, cost_box: matching cost weights (cost = -cost_cls * sigmoid(logit) + cost_box * L1).
        focal_gamma: None for BCE on existence, else the sigmoid focal loss with this gamma (alpha 0.25).
    """
    _check_boxes(pred_boxes, pred_logits, gt_boxes, gt_mask)
    b, q = pred_logits.shape
    targets = torch.zeros_like(pred_logits)
    matches: list[tuple[torch.Tensor, torch.Tensor]] = []
    box_terms = []
    prob = torch.sigmoid(pred_logits.detach())
    for i in range(b):
        gt = gt_boxes[i][gt_mask[i]]  # (G_i, 5)
        cost = cost_box * box_l1(pred_boxes[i].detach()[:, None], gt[None]) - cost_cls * prob[i][:, None]
        pi, gi = hungarian_match(cost)
        matches.append((pi, gi))
        targets[i, pi] = 1.0
        if gi.numel():
            box_terms.append(box_l1(pred_boxes[i, pi], gt[gi]))
    if focal_gamma is None:
        cls = F.binary_cross_entropy_with_logits(pred_logits, targets)
    else:
        cls = sigmoid_focal_loss(pred_logits, targets, gamma=focal_gamma, alpha=0.25)
    if box_terms:
        box = torch.cat(box_terms).mean()
    else:
        box = pred_boxes.sum() * 0.0  # no ground truth: zero that stays on the graph
    return DetectionLoss(total=cls_weight * cls + box_weight * box, cls=cls, box=box, matches=matches)
