"""SUPER-AD camera-only BEV perception: backbone, BEV encoder, uncertainty heads, S_safe read-out."""

from __future__ import annotations

from superad_perception.config import BEV_CLASSES, PROFILES, PerceptionConfig, profile
from superad_perception.grid import BEVGrid
from superad_perception.model import BEVPerception, PerceptionOutput

__version__ = "0.1.0"

__all__ = [
    "BEV_CLASSES",
    "PROFILES",
    "BEVGrid",
    "BEVPerception",
    "PerceptionConfig",
    "PerceptionOutput",
    "profile",
]
