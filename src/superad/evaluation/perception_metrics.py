"""Perception metrics over a whole split: BEV IoU per class, ECE and AUROC of the drivable probability.

Accumulated batch by batch: a summed confusion matrix for IoU, and per-pixel (p_pos, drivable target,
entropy, correct) for ECE and AUROC, which need every pixel at once. The read-out uses the variant's own
probabilities: MC p-bar with sigma for uncertainty variants, softmax(mu) for the deterministic ones.
"""

from __future__ import annotations

import math

import torch

from superad.config import SuperADConfig
from superad_contracts import BEV_CLASSES
from superad_perception import PerceptionOutput
from superad_perception.metrics import (
    auroc,
    confusion_matrix,
    expected_calibration_error,
    iou_from_confusion,
    is_drivable,
    uncertainty_error_auroc,
)
from superad_perception.uncertainty import uncertainty_maps


class PerceptionMetrics:
    """Accumulates one split's perception metrics; ``compute()`` returns them keyed by metric name."""

    def __init__(self, cfg: SuperADConfig) -> None:
        self.cfg = cfg
        k = cfg.perception.num_classes
        self.confusion = torch.zeros(k, k, dtype=torch.int64)
        self._p_pos: list[torch.Tensor] = []
        self._drivable: list[torch.Tensor] = []
        self._entropy: list[torch.Tensor] = []
        self._pred: list[torch.Tensor] = []
        self._target: list[torch.Tensor] = []

    @torch.no_grad()
    def update(
        self, perception: PerceptionOutput, bev_semantic: torch.Tensor, generator: torch.Generator
    ) -> None:
        """Add a batch: perception maps (B, K, H, W) against the target classes ``bev_semantic`` (B, H, W)."""
        sigma = perception.seg_sigma if self.cfg.variant.seg_uncertainty else None
        maps = uncertainty_maps(
            perception.seg_mu.float().cpu(),
            None if sigma is None else sigma.float().cpu(),
            samples=self.cfg.perception.mc_samples,
            generator=generator,
            drivable=self.cfg.perception.drivable_classes,
        )
        target = bev_semantic.cpu()
        pred = maps.p_bar.argmax(dim=1)
        self.confusion += confusion_matrix(pred, target, self.cfg.perception.num_classes)
        self._p_pos.append(maps.p_pos.flatten())
        self._drivable.append(is_drivable(target, self.cfg.perception.drivable_classes).flatten())
        self._entropy.append(maps.entropy.flatten())
        self._pred.append(pred.flatten())
        self._target.append(target.flatten())

    def compute(self) -> dict[str, float]:
        """``mIoU`` (mean over classes present), ``IoU_<class>``, ``ECE``, ``AUROC`` (p_pos vs drivable)
        and ``AUROC_unc`` (H_group as a detector of misclassified pixels); NaN where undefined."""
        if not self._p_pos:
            raise ValueError("PerceptionMetrics.compute: no batch was added")
        iou = iou_from_confusion(self.confusion)
        present = iou[~torch.isnan(iou)]
        out = {"mIoU": float(present.mean()) if present.numel() else math.nan}
        for name, value in zip(BEV_CLASSES, iou.tolist()):
            out[f"IoU_{name}"] = float(value)
        p_pos, drivable = torch.cat(self._p_pos), torch.cat(self._drivable)
        out["ECE"] = float(expected_calibration_error(p_pos, drivable).ece)
        out["AUROC"] = float(auroc(p_pos, drivable))
        out["AUROC_unc"] = float(
            uncertainty_error_auroc(torch.cat(self._entropy), torch.cat(self._pred), torch.cat(self._target))
        )
        return out
