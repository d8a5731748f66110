"""SUPER-AD losses: MC-sampled perception loss, focal, dice, detection, Laplace NLL.

The planning and lane losses live in `superad_losses.planning` (owned by the planning area); this
module does not import it, so import it directly. The planning candidate classification loss can
reuse `sigmoid_focal_loss` (binary/sigmoid focal, soft targets, alpha optional).
"""

from __future__ import annotations

from superad_losses.bev import BEVLossWeights, bev_loss
from superad_losses.detection import DetectionLoss, detection_loss
from superad_losses.dice import dice_loss, dice_loss_from_probs
from superad_losses.focal import sigmoid_focal_loss, softmax_focal_loss
from superad_losses.heteroscedastic import mc_perception_loss
from superad_losses.inputs import BEVPrediction, BEVTargets, VectorMapPrediction, VectorMapTargets
from superad_losses.matching import hungarian_match
from superad_losses.reduction import masked_reduce
from superad_losses.vector_map import VectorMapLoss, VectorMapLossWeights, laplace_nll, vector_map_loss

__version__ = "0.1.0"

__all__ = [
    "BEVLossWeights",
    "BEVPrediction",
    "BEVTargets",
    "DetectionLoss",
    "VectorMapLoss",
    "VectorMapLossWeights",
    "VectorMapPrediction",
    "VectorMapTargets",
    "bev_loss",
    "detection_loss",
    "dice_loss",
    "dice_loss_from_probs",
    "hungarian_match",
    "laplace_nll",
    "masked_reduce",
    "mc_perception_loss",
    "sigmoid_focal_loss",
    "softmax_focal_loss",
    "vector_map_loss",
]
