"""SUPER-AD camera-only BEV perception: backbone, BEV encoder, uncertainty heads, S_safe read-out."""

from __future__ import annotations

# The grid and class table live in superad_contracts; re-exported because PerceptionConfig.grid and the
# seg channels are in their terms.
from superad_contracts import BEV_CLASSES, BEVGrid
from superad_perception.config import PerceptionConfig
from superad_perception.model import BEVPerception, PerceptionOutput

__version__ = "0.1.0"

__all__ = [
    "BEV_CLASSES",
    "BEVGrid",
    "BEVPerception",
    "PerceptionConfig",
    "PerceptionOutput",
]
