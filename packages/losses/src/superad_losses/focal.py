"""Focal losses (Lin et al. 2017): a binary/sigmoid form and a multi-class/softmax form.

`sigmoid_focal_loss` is the general one: any logits tensor with float targets in [0, 1] of the same
shape (soft targets allowed), optional alpha balancing, optional element weights. The planning
engineer reuses it for the candidate classification loss (`superad_losses.focal.sigmoid_focal_loss`,
also re-exported as `superad_losses.sigmoid_focal_loss`). `softmax_focal_loss` is the multi-class form
used on the BEV segmentation logits.

With `gamma = 0` and `alpha = None` both reduce exactly to (binary) cross-entropy.
"""

from __future__ import annotations

import torch
import torch.nn.functional as F

from superad_losses.checks import check_class_target
from superad_losses.reduction import Reduction, masked_reduce


def sigmoid_focal_loss(
    logits: torch.Tensor,
    targets: torch.Tensor,
    *,
    gamma: float = 2.0,
    alpha: float | None = 0.25,
    weight: torch.Tensor | None = None,
    reduction: Reduction = "mean",
) -> torch.Tensor:
    """Binary focal loss on raw logits: `-alpha_t (1 - p_t)^gamma log p_t`, element-wise.

    Args:
        logits: any shape, raw scores (not probabilities).
        targets: same shape, float in [0, 1] (1 = positive); soft targets are allowed.
        gamma: focusing exponent (>= 0); 0 gives plain BCE.
        alpha: weight of positives in [0, 1] (negatives get 1 - alpha); None disables balancing.
        weight: optional same-shape (or broadcastable) non-negative weights; with "mean" the loss is
            divided by the weight sum, so weight doubles as a validity mask.
        reduction: "mean", "sum" or "none".

    Returns:
        A scalar for "mean"/"sum", else a tensor shaped like `logits`.
    """
    if logits.shape != targets.shape:
        raise ValueError(
            f"sigmoid_focal_loss: logits {tuple(logits.shape)} != targets {tuple(targets.shape)}"
        )
    if gamma < 0:
        raise ValueError(f"sigmoid_focal_loss: gamma must be >= 0, got {gamma}")
    if alpha is not None and not 0.0 <= alpha <= 1.0:
        raise ValueError(f"sigmoid_focal_loss: alpha must be in [0, 1] or None, got {alpha}")
    targets = targets.to(logits.dtype)
    # BCE-with-logits is the stable log p_t; p_t itself comes from it so huge logits stay finite.
    ce = F.binary_cross_entropy_with_logits(logits, targets, reduction="none")
    loss = ce
    if gamma != 0:
        p = torch.sigmoid(logits)
        p_t = p * targets + (1 - p) * (1 - targets)
        loss = loss * (1 - p_t).clamp_min(0).pow(gamma)
    if alpha is not None:
        loss = loss * (alpha * targets + (1 - alpha) * (1 - targets))
    return masked_reduce(loss, weight, reduction)


def softmax_focal_loss(
    logits: torch.Tensor,
    target: torch.Tensor,
    *,
    gamma: float = 2.0,
    alpha: torch.Tensor | None = None,
    valid: torch.Tensor | None = None,
    reduction: Reduction = "mean",
) -> torch.Tensor:
    """Multi-class focal loss: `-alpha_y (1 - p_y)^gamma log p_y` per pixel.

    Args:
        logits: (B, K, ...) class logits (class axis 1), e.g. BEV `seg_mu` (B, 7, H, W).
        target: (B, ...) int64 class index per element.
        gamma: focusing exponent (>= 0); 0 gives cross-entropy.
        alpha: optional (K,) per-class weights; None means all ones.
        valid: optional (B, ...) bool/float mask; masked elements do not count (also not in the mean).
        reduction: "mean" (over valid elements), "sum" or "none".
    """
    log_p_y = _target_log_prob(logits, target, "softmax_focal_loss")
    loss = -log_p_y
    if gamma < 0:
        raise ValueError(f"softmax_focal_loss: gamma must be >= 0, got {gamma}")
    if gamma != 0:
        loss = loss * (1 - log_p_y.exp()).clamp_min(0).pow(gamma)
    if alpha is not None:
        k = logits.shape[1]
        if alpha.shape != (k,):
            raise ValueError(f"softmax_focal_loss: alpha must have shape ({k},), got {tuple(alpha.shape)}")
        loss = loss * alpha.to(loss)[target]
    return masked_reduce(loss, valid, reduction)


def _target_log_prob(logits: torch.Tensor, target: torch.Tensor, who: str) -> torch.Tensor:
    """log softmax(logits)[target] along the class axis 1; returns (B, ...)."""
    target = check_class_target(logits, target, who)
    return F.log_softmax(logits, dim=1).gather(1, target.unsqueeze(1)).squeeze(1)
