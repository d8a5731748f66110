"""NAVSIM PDMS / EPDMS evaluator for SUPER-AD (numpy, scipy, shapely; no torch)."""

from __future__ import annotations

from superad_eval.io import (
    load_predictions,
    load_scoring_dir,
    load_scoring_scenes,
    save_predictions,
    save_scoring_scenes,
)
from superad_eval.types import MapLayer, MapPolygon, ScoringScene, Trajectory

__version__ = "0.1.0"

__all__ = [
    "MapLayer",
    "MapPolygon",
    "ScoringScene",
    "Trajectory",
    "load_predictions",
    "load_scoring_dir",
    "load_scoring_scenes",
    "save_predictions",
    "save_scoring_scenes",
]
