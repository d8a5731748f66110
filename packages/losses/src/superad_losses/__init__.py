"""SUPER-AD losses: MC-sampled perception loss, focal, dice, detection, Laplace NLL.

The planning and lane losses live in `superad_losses.planning` (owned by the planning area); this
module does not import it, so import it directly.
"""

from __future__ import annotations

from superad_losses.focal import sigmoid_focal_loss, softmax_focal_loss
from superad_losses.reduction import masked_reduce

__version__ = "0.1.0"

__all__ = ["masked_reduce", "sigmoid_focal_loss", "softmax_focal_loss"]
