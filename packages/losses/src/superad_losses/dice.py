"""Soft multi-class Dice loss for BEV segmentation (keeps thin structures such as centerlines)."""

from __future__ import annotations

import torch
import torch.nn.functional as F

from superad_losses.checks import check_class_target


def dice_loss_from_probs(
    probs: torch.Tensor,
    target: torch.Tensor,
    *,
    valid: torch.Tensor | None = None,
    smooth: float = 1.0,
    class_weights: torch.Tensor | None = None,
) -> torch.Tensor:
    """1 - mean over classes of (2 |P n Y| + s) / (|P| + |Y| + s), sums over the batch and pixels.

    Args:
        probs: (B, K, ...) class probabilities (sum to 1 over axis 1).
        target: (B, ...) int64 class indices.
        valid: optional (B, ...) mask of pixels to count.
        smooth: additive smoothing s > 0; a class absent from both prediction and target scores 1
            (no loss), and empty batches give 0.
        class_weights: optional (K,) non-negative weights of the per-class terms (normalised to sum 1).
    """
    if not smooth > 0:
        raise ValueError(f"dice: smooth must be > 0, got {smooth}")
    k = probs.shape[1]
    target = check_class_target(probs, target, "dice")
    onehot = F.one_hot(target, k).movedim(-1, 1).to(probs.dtype)  # (B, K, ...)
    if valid is not None:
        w = valid.to(probs.dtype).unsqueeze(1)
        probs, onehot = probs * w, onehot * w
    dims = [0] + list(range(2, probs.dim()))
    inter = (probs * onehot).sum(dims)
    denom = probs.sum(dims) + onehot.sum(dims)
    per_class = 1 - (2 * inter + smooth) / (denom + smooth)
    if class_weights is None:
        return per_class.mean()
    if class_weights.shape != (k,) or (class_weights < 0).any() or class_weights.sum() <= 0:
        raise ValueError(f"dice: class_weights must be ({k},) non-negative with a positive sum")
    cw = class_weights.to(per_class)
    return (per_class * cw).sum() / cw.sum()


def dice_loss(
    logits: torch.Tensor,
    target: torch.Tensor,
    *,
    valid: torch.Tensor | None = None,
    smooth: float = 1.0,
    class_weights: torch.Tensor | None = None,
) -> torch.Tensor:
    """Dice on softmax(logits) over axis 1; see `dice_loss_from_probs`."""
    return dice_loss_from_probs(
        torch.softmax(logits, dim=1), target, valid=valid, smooth=smooth, class_weights=class_weights
    )
