"""Input checks shared by the losses, so shape and dtype errors read the same everywhere."""

from __future__ import annotations

import torch


def check_class_target(logits: torch.Tensor, target: torch.Tensor, who: str) -> torch.Tensor:
    """Validate class targets (B, ...) against logits (B, K, ...); returns target as int64."""
    if logits.dim() < 2:
        raise ValueError(f"{who}: logits need a class axis 1, got shape {tuple(logits.shape)}")
    if target.shape != logits.shape[:1] + logits.shape[2:]:
        raise ValueError(
            f"{who}: target shape {tuple(target.shape)} does not match logits {tuple(logits.shape)} "
            "without its class axis"
        )
    if target.dtype not in (torch.int64, torch.int32, torch.int16, torch.uint8):
        raise TypeError(f"{who}: target must be an integer class tensor, got {target.dtype}")
    target = target.long()
    k = logits.shape[1]
    if target.numel() and (int(target.min()) < 0 or int(target.max()) >= k):
        lo, hi = int(target.min()), int(target.max())
        raise ValueError(f"{who}: target classes must lie in [0, {k}), got [{lo}, {hi}]")
    return target
