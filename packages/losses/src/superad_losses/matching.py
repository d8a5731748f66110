"""Hungarian matching (scipy's linear_sum_assignment) of predictions to ground-truth rows."""

from __future__ import annotations

import numpy as np
import torch
from scipy.optimize import linear_sum_assignment


def hungarian_match(cost: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """Minimum-cost one-to-one assignment for a (num_pred, num_gt) cost matrix.

    Returns (pred_idx, gt_idx) int64 tensors of length min(num_pred, num_gt), sorted by gt_idx so the
    result does not depend on how the predictions are ordered. Non-finite costs raise ValueError.
    """
    if cost.dim() != 2:
        raise ValueError(f"hungarian_match needs a 2-D cost matrix, got shape {tuple(cost.shape)}")
    device = cost.device
    if cost.shape[0] == 0 or cost.shape[1] == 0:
        empty = torch.zeros(0, dtype=torch.long, device=device)
        return empty, empty.clone()
    c = cost.detach().double().cpu().numpy()
    if not np.isfinite(c).all():
        raise ValueError("hungarian_match: the cost matrix holds NaN or inf")
    rows, cols = linear_sum_assignment(c)
    order = np.argsort(cols, kind="stable")
    return (
        torch.as_tensor(rows[order], dtype=torch.long, device=device),
        torch.as_tensor(cols[order], dtype=torch.long, device=device),
    )
