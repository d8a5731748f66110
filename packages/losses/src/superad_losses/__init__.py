"""SUPER-AD losses: MC-sampled perception loss, focal, dice, detection, Laplace NLL.

The planning and lane losses live in `superad_losses.planning` (owned by the planning area); this
module does not import it, so import it directly. The planning candidate classification loss can
reuse `sigmoid_focal_loss` (binary/sigmoid focal, soft targets, alpha optional).

The names below are imported on first use (``superad_contracts.lazy``).
"""

from __future__ import annotations

from superad_contracts.lazy import lazy_exports

__version__ = "0.1.0"

_EXPORTS = {
    "BEVLossWeights": "superad_losses.bev",
    "BEVPrediction": "superad_losses.inputs",
    "BEVTargets": "superad_losses.inputs",
    "DetectionLoss": "superad_losses.detection",
    "VectorMapLoss": "superad_losses.vector_map",
    "VectorMapLossWeights": "superad_losses.vector_map",
    "VectorMapPrediction": "superad_losses.inputs",
    "VectorMapTargets": "superad_losses.inputs",
    "bev_loss": "superad_losses.bev",
    "detection_loss": "superad_losses.detection",
    "dice_loss": "superad_losses.dice",
    "dice_loss_from_probs": "superad_losses.dice",
    "hungarian_match": "superad_losses.matching",
    "laplace_nll": "superad_losses.vector_map",
    "masked_reduce": "superad_losses.reduction",
    "mc_perception_loss": "superad_losses.heteroscedastic",
    "sigmoid_focal_loss": "superad_losses.focal",
    "softmax_focal_loss": "superad_losses.focal",
    "vector_map_loss": "superad_losses.vector_map",
}
__all__ = list(_EXPORTS)
__getattr__, __dir__ = lazy_exports(__name__, _EXPORTS)
