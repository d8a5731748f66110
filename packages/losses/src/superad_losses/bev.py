"""L_BEV (paper Sec. 3.3) = l_perc L_perc + l_focal L_focal + l_dice L_dice + l_det L_det (l = lambda).

Takes a `BEVPrediction` and `BEVTargets` (`superad_losses.inputs`: the contracts.md tensor names), so the
training code fills them from a `PerceptionOutput` and a batch without this package importing
perception. The vector-map NLL (the "Vector Unc" baseline) joins when its weight is positive.
"""

from __future__ import annotations

from dataclasses import dataclass

import torch

from superad_losses.detection import detection_loss
from superad_losses.dice import dice_loss
from superad_losses.focal import softmax_focal_loss
from superad_losses.heteroscedastic import mc_perception_loss
from superad_losses.inputs import BEVPrediction, BEVTargets
from superad_losses.vector_map import vector_map_loss


@dataclass(frozen=True)
class BEVLossWeights:
    """Weights of the L_BEV terms; a zero weight skips computing that term."""

    perc: float = 1.0
    """lambda_perc on L_perc (Eq. 1); 0 with `deterministic` callers trains mu by focal/dice only."""
    focal: float = 1.0
    """lambda_focal on the softmax focal loss of seg_mu."""
    dice: float = 1.0
    """lambda_dice on the soft Dice loss of softmax(seg_mu)."""
    det: float = 1.0
    """lambda_det on the Hungarian detection loss."""
    map: float = 0.0
    """Weight of the vector-map Laplace NLL + class loss (the Vector Unc baseline); 0 = off."""
    focal_gamma: float = 2.0
    """Focusing exponent of the segmentation focal loss."""
    seg_class_weights: tuple[float, ...] = ()
    """Per-class weights (K values, >= 0) of the segmentation focal (alpha) and Dice terms, so rare
    classes (vehicle: ~1 % of cpu-profile pixels) are not drowned by background; () = all ones."""
    det_box: float = 1.0
    """Weight of the L1 box term inside L_det (the existence BCE has weight 1)."""


def bev_loss(
    pred: BEVPrediction,
    target: BEVTargets,
    weights: BEVLossWeights = BEVLossWeights(),
    *,
    samples: int = 10,
    generator: torch.Generator | None = None,
) -> dict[str, torch.Tensor]:
    """All BEV loss terms and their weighted sum under "total" (each a scalar tensor).

    Args:
        pred: seg_mu, seg_sigma (B, 7, H, W; seg_sigma None makes L_perc plain CE), det_boxes (B, Q, 5),
            det_logits (B, Q), and the vector map when ``weights.map > 0``.
        target: bev_semantic (B, H, W) int64, agent_boxes (B, G, 5), agent_mask (B, G) bool, the optional
            ignore mask ``valid`` (B, H, W), and the map elements when ``weights.map > 0``.
        weights: the lambdas; a zero weight skips computing its term.
        samples: MC samples T of L_perc (1 when seg_sigma is None); generator: their noise source.
    """
    w = weights
    seg_mu, seg_sigma, bev_semantic, valid = pred.seg_mu, pred.seg_sigma, target.bev_semantic, target.valid
    terms: dict[str, torch.Tensor] = {}
    zero = seg_mu.sum() * 0.0
    if w.perc:
        sigma = seg_sigma if seg_sigma is not None else torch.zeros_like(seg_mu)
        terms["perc"] = mc_perception_loss(
            seg_mu,
            sigma,
            bev_semantic,
            samples=samples if seg_sigma is not None else 1,
            generator=generator,
            valid=valid,
        )
    class_weights = None
    if w.seg_class_weights:
        if len(w.seg_class_weights) != seg_mu.shape[1] or min(w.seg_class_weights) < 0:
            raise ValueError(
                f"bev_loss: seg_class_weights must be {seg_mu.shape[1]} values >= 0 (one per class), "
                f"got {w.seg_class_weights}"
            )
        class_weights = seg_mu.new_tensor(w.seg_class_weights)
    if w.focal:
        terms["focal"] = softmax_focal_loss(
            seg_mu, bev_semantic, gamma=w.focal_gamma, alpha=class_weights, valid=valid
        )
    if w.dice:
        terms["dice"] = dice_loss(seg_mu, bev_semantic, valid=valid, class_weights=class_weights)
    if w.det:
        det = detection_loss(
            pred.det_boxes, pred.det_logits, target.agent_boxes, target.agent_mask, box_weight=w.det_box
        )
        terms["det"], terms["det_cls"], terms["det_box"] = det.total, det.cls, det.box
    if w.map:
        if pred.map is None or target.map is None:
            raise ValueError("bev_loss: weights.map > 0 needs pred.map (VectorMapPrediction) and target.map")
        vm = vector_map_loss(pred.map, target.map)
        terms["map"], terms["map_nll"], terms["map_cls"] = vm.total, vm.nll, vm.cls
    total = zero
    for name, weight in (
        ("perc", w.perc),
        ("focal", w.focal),
        ("dice", w.dice),
        ("det", w.det),
        ("map", w.map),
    ):
        if name in terms:
            total = total + weight * terms[name]
    terms["total"] = total
    return terms
