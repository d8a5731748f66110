"""Masked reductions shared by the losses, so every loss treats masks and empty targets the same way."""

from __future__ import annotations

from typing import Literal

import torch

Reduction = Literal["mean", "sum", "none"]


def masked_reduce(loss: torch.Tensor, weight: torch.Tensor | None, reduction: Reduction) -> torch.Tensor:
    """Reduce an element-wise loss with optional weights (a bool mask counts as 0/1 weights).

    "mean" divides by the weight sum (the element count without weights). With no valid element it
    returns 0 that is still connected to the graph, so an empty target never produces NaN.
    """
    if reduction not in ("mean", "sum", "none"):
        raise ValueError(f"reduction must be 'mean', 'sum' or 'none', got {reduction!r}")
    if weight is not None:
        weight = weight.to(loss.dtype)
        weight = torch.broadcast_to(weight, loss.shape)
        # where() rather than a product so a non-finite loss at a masked element cannot leak in.
        loss = torch.where(weight > 0, loss * weight, torch.zeros_like(loss))
    if reduction == "none":
        return loss
    total = loss.sum()
    if reduction == "sum":
        return total
    if weight is None:
        return total / max(loss.numel(), 1)
    # All-zero weights give total == 0 exactly, so the clamp turns 0/0 into 0 without biasing real means.
    return total / weight.sum().clamp_min(1e-12)
