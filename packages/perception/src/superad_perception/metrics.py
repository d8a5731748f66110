"""Perception metrics: per-class IoU, ECE of p_pos vs drivable ground truth, AUROC of uncertainty vs errors.

All take torch tensors (any device), work on flattened pixels and return plain Python numbers or
CPU tensors, so they can be accumulated over an epoch by concatenating inputs or summing counts.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import torch

from superad_contracts import DRIVABLE_CLASSES


def confusion_matrix(
    pred: torch.Tensor, target: torch.Tensor, num_classes: int, valid: torch.Tensor | None = None
) -> torch.Tensor:
    """(K, K) int64 counts, rows = target class, columns = predicted class, over valid elements."""
    if pred.shape != target.shape:
        raise ValueError(f"pred shape {tuple(pred.shape)} != target shape {tuple(target.shape)}")
    p, t = pred.reshape(-1).long(), target.reshape(-1).long()
    if valid is not None:
        keep = valid.reshape(-1).bool()
        p, t = p[keep], t[keep]
    for name, x in (("pred", p), ("target", t)):
        if x.numel() and (int(x.min()) < 0 or int(x.max()) >= num_classes):
            raise ValueError(f"{name} classes must lie in [0, {num_classes})")
    idx = t * num_classes + p
    return torch.bincount(idx.cpu(), minlength=num_classes * num_classes).view(num_classes, num_classes)


def per_class_iou(
    pred: torch.Tensor, target: torch.Tensor, num_classes: int = 7, valid: torch.Tensor | None = None
) -> torch.Tensor:
    """IoU (K,) float64 per class = TP / (TP + FP + FN); NaN where a class is absent from both."""
    return iou_from_confusion(confusion_matrix(pred, target, num_classes, valid))


def iou_from_confusion(cm: torch.Tensor) -> torch.Tensor:
    """IoU (K,) from a (K, K) confusion matrix (target rows, predicted columns); NaN for empty classes."""
    cm = cm.double()
    tp = cm.diag()
    union = cm.sum(0) + cm.sum(1) - tp
    return torch.where(union > 0, tp / union.clamp_min(1), torch.full_like(tp, float("nan")))


def group_iou_from_confusion(cm: torch.Tensor, group: Sequence[int]) -> float:
    """IoU of a set of classes taken as one (e.g. road and centerline: the asphalt) from a (K, K)
    confusion matrix (target rows, predicted columns); NaN when neither side has the group.

    A pixel counts as a hit when both its target and its prediction lie in the group, whichever
    classes they are: a centerline pixel predicted as road is on the road surface.
    """
    k = cm.shape[0]
    idx = sorted(set(group))
    if not idx or idx[0] < 0 or idx[-1] >= k:
        raise ValueError(f"group_iou_from_confusion: group {tuple(group)} must be class indices below {k}")
    cm = cm.double()
    inter = cm[idx][:, idx].sum()
    union = cm[idx].sum() + cm[:, idx].sum() - inter
    return float(inter / union) if union > 0 else math.nan


@dataclass(frozen=True)
class CalibrationResult:
    """Expected calibration error and its reliability diagram (the paper's Fig. 1b)."""

    ece: float
    """Sum over bins of (bin weight) * |accuracy - confidence|."""
    bin_edges: tuple[float, ...]
    """n_bins + 1 edges in [0, 1]."""
    bin_confidence: tuple[float, ...]
    """Mean predicted p_pos per bin (NaN for empty bins)."""
    bin_frequency: tuple[float, ...]
    """Observed fraction of drivable pixels per bin (NaN for empty bins)."""
    bin_count: tuple[int, ...]
    """Pixels per bin."""


def expected_calibration_error(
    p_pos: torch.Tensor, drivable_gt: torch.Tensor, n_bins: int = 15, valid: torch.Tensor | None = None
) -> CalibrationResult:
    """ECE of the binary drivable probability against ground truth, with equal-width bins on [0, 1].

    Args:
        p_pos: (...) predicted drivable probability in [0, 1].
        drivable_gt: (...) bool (or 0/1) ground truth, e.g. `is_drivable(bev_semantic)`.
        n_bins: number of equal-width bins (last bin closed at 1).
        valid: optional (...) mask of pixels to count.
    """
    if p_pos.shape != drivable_gt.shape:
        raise ValueError(f"p_pos shape {tuple(p_pos.shape)} != drivable_gt shape {tuple(drivable_gt.shape)}")
    if n_bins < 1:
        raise ValueError(f"n_bins must be >= 1, got {n_bins}")
    p, y = _flat_valid(p_pos, drivable_gt, valid)
    y = y.double()
    if p.numel() and (p.min() < 0 or p.max() > 1):
        raise ValueError("p_pos must lie in [0, 1]")
    edges = torch.linspace(0, 1, n_bins + 1, dtype=torch.float64)
    which = torch.clamp((p * n_bins).long(), max=n_bins - 1)
    count = torch.bincount(which, minlength=n_bins).double()
    conf_sum = torch.bincount(which, weights=p, minlength=n_bins)
    acc_sum = torch.bincount(which, weights=y, minlength=n_bins)
    nonempty = count > 0
    conf = torch.where(nonempty, conf_sum / count.clamp_min(1), torch.full_like(count, float("nan")))
    freq = torch.where(nonempty, acc_sum / count.clamp_min(1), torch.full_like(count, float("nan")))
    total = count.sum()
    gap = (conf_sum - acc_sum).abs()  # count * |conf - freq|
    ece = float(gap.sum() / total) if total > 0 else float("nan")
    return CalibrationResult(
        ece=ece,
        bin_edges=tuple(edges.tolist()),
        bin_confidence=tuple(conf.tolist()),
        bin_frequency=tuple(freq.tolist()),
        bin_count=tuple(int(c) for c in count.tolist()),
    )


def auroc(scores: torch.Tensor, labels: torch.Tensor, valid: torch.Tensor | None = None) -> float:
    """Area under the ROC curve of `scores` ranking positive `labels` above negatives (ties count 1/2).

    Computed exactly as the Mann-Whitney U statistic with average ranks; NaN when one class is empty.
    """
    if scores.shape != labels.shape:
        raise ValueError(f"scores shape {tuple(scores.shape)} != labels shape {tuple(labels.shape)}")
    s, y = _flat_valid(scores, labels, valid)
    y = y.bool()
    n_pos = int(y.sum())
    n_neg = y.numel() - n_pos
    if n_pos == 0 or n_neg == 0:
        return float("nan")
    ranks = _average_ranks(s)
    u = ranks[y].sum() - n_pos * (n_pos + 1) / 2
    return float(u / (n_pos * n_neg))


def _flat_valid(
    values: torch.Tensor, labels: torch.Tensor, valid: torch.Tensor | None
) -> tuple[torch.Tensor, torch.Tensor]:
    """Flattened float64 values and labels on the CPU, restricted to the valid elements."""
    v = values.detach().reshape(-1).double().cpu()
    y = labels.detach().reshape(-1).cpu()
    if valid is not None:
        keep = valid.detach().reshape(-1).bool().cpu()
        v, y = v[keep], y[keep]
    return v, y


def _average_ranks(x: torch.Tensor) -> torch.Tensor:
    """1-based ranks of x with ties sharing their average rank (float64)."""
    order = torch.argsort(x, stable=True)
    sorted_x = x[order]
    n = x.numel()
    # Group boundaries of equal values; each group's average rank is (first + last) / 2 (1-based).
    new_group = torch.ones(n, dtype=torch.bool)
    new_group[1:] = sorted_x[1:] != sorted_x[:-1]
    group_id = torch.cumsum(new_group.long(), 0) - 1
    starts = torch.nonzero(new_group).squeeze(1)
    ends = torch.cat([starts[1:], torch.tensor([n])]) - 1
    avg = (starts + ends).double() / 2 + 1
    ranks = torch.empty(n, dtype=torch.float64)
    ranks[order] = avg[group_id]
    return ranks


def is_drivable(bev_semantic: torch.Tensor, drivable: Sequence[int] = DRIVABLE_CLASSES) -> torch.Tensor:
    """Bool mask of pixels whose class is in the drivable set (contracts.md default: road, centerline)."""
    return torch.isin(bev_semantic, torch.tensor(list(drivable), device=bev_semantic.device))


def uncertainty_error_auroc(
    entropy: torch.Tensor, pred: torch.Tensor, target: torch.Tensor, valid: torch.Tensor | None = None
) -> float:
    """AUROC of the uncertainty (e.g. H_group) as a detector of misclassified pixels (pred != target)."""
    return auroc(entropy, pred != target, valid)
