"""SUPER-AD's shared contracts (docs/contracts.md): the one BEV grid, class tables, splits, array layouts.

numpy only, so every package (torch-free ones included) may depend on it.
"""

from __future__ import annotations

from superad_contracts.grid import BEVGrid
from superad_contracts.labels import (
    AGENT_LABELS,
    BEV_CLASSES,
    DRIVABLE_CLASSES,
    MAP_LABELS,
    NUM_BEV_CLASSES,
)
from superad_contracts.layout import (
    ACCELERATION_SLICE,
    AGENT_BOX_DIM,
    COMMAND_SLICE,
    COMMANDS,
    EGO_STATUS_DIM,
    NUM_POSES,
    POSE_DIM,
    POSE_INTERVAL_S,
    VELOCITY_SLICE,
)
from superad_contracts.sample import ARRAY_FIELDS, SceneSample
from superad_contracts.splits import EVAL_SPLITS, SPLITS

__version__ = "0.1.0"

__all__ = [
    "ACCELERATION_SLICE",
    "AGENT_BOX_DIM",
    "AGENT_LABELS",
    "ARRAY_FIELDS",
    "BEV_CLASSES",
    "COMMANDS",
    "COMMAND_SLICE",
    "DRIVABLE_CLASSES",
    "EGO_STATUS_DIM",
    "EVAL_SPLITS",
    "MAP_LABELS",
    "NUM_BEV_CLASSES",
    "NUM_POSES",
    "POSE_DIM",
    "POSE_INTERVAL_S",
    "SPLITS",
    "VELOCITY_SLICE",
    "BEVGrid",
    "SceneSample",
]
