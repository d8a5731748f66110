"""Perception metrics over a whole split: BEV IoU per class, ECE and AUROC of the drivable probability.

Accumulated batch by batch: a summed confusion matrix for IoU, and per-pixel (p_pos, drivable target,
entropy, correct) for ECE and AUROC, which need every pixel at once. The maps are the batch's one
read-out (``DrivingOutput.maps``, sigma per ``superad.config.uses_sigma``), not a second computation.
"""

from __future__ import annotations

import math

import torch

from superad.config import SuperADConfig
from superad_contracts import BEV_CLASSES
from superad_perception.metrics import (
    auroc,
    confusion_matrix,
    expected_calibration_error,
    group_iou_from_confusion,
    iou_from_confusion,
    is_drivable,
    uncertainty_error_auroc,
)
from superad_perception.uncertainty import UncertaintyMaps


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
    def update(self, maps: UncertaintyMaps, bev_semantic: torch.Tensor) -> None:
        """Add a batch: its read-out (B, K, H, W) p-bar etc. against the target classes (B, H, W)."""
        target = bev_semantic.cpu()
        pred = maps.p_bar.cpu().argmax(dim=1)
        self.confusion += confusion_matrix(pred, target, self.cfg.perception.num_classes)
        self._p_pos.append(maps.p_pos.cpu().flatten())
        self._drivable.append(is_drivable(target, self.cfg.perception.drivable_classes).flatten())
        self._entropy.append(maps.entropy.cpu().flatten())
        self._pred.append(pred.flatten())
        self._target.append(target.flatten())

    def compute(self) -> dict[str, float]:
        """``mIoU`` (mean over classes present), ``IoU_<class>``, ``ECE``, ``AUROC`` (p_pos vs drivable)
        and ``AUROC_unc`` (H_group as a detector of misclassified pixels); NaN where undefined.

        Two group IoUs beside the per-class ones: ``IoU_road_surface`` (road and centerline as one
        class) and ``IoU_drivable`` (the config's drivable group, what p_pos and S_safe sum). The
        centerline is painted over the road as its own class (0.5 m stripes, a quarter of the asphalt
        in navtrain), so ``IoU_road`` counts a perfect asphalt map that does not draw the stripes as
        ~0.75; the surface IoU is what the map knows about where the road is.
        """
        if not self._p_pos:
            raise ValueError("PerceptionMetrics.compute: no batch was added")
        iou = iou_from_confusion(self.confusion)
        present = iou[~torch.isnan(iou)]
        out = {"mIoU": float(present.mean()) if present.numel() else math.nan}
        for name, value in zip(BEV_CLASSES, iou.tolist()):
            out[f"IoU_{name}"] = float(value)
        surface = (BEV_CLASSES.index("road"), BEV_CLASSES.index("centerline"))
        out["IoU_road_surface"] = group_iou_from_confusion(self.confusion, surface)
        out["IoU_drivable"] = group_iou_from_confusion(self.confusion, self.cfg.perception.drivable_classes)
        p_pos, drivable = torch.cat(self._p_pos), torch.cat(self._drivable)
        out["ECE"] = float(expected_calibration_error(p_pos, drivable).ece)
        out["AUROC"] = float(auroc(p_pos, drivable))
        out["AUROC_unc"] = float(
            uncertainty_error_auroc(torch.cat(self._entropy), torch.cat(self._pred), torch.cat(self._target))
        )
        return out
