"""Procedural driving world with NAVSIM's data contract: maps, traffic, expert, rendered cameras."""

from __future__ import annotations

# The grid, tables and SceneSample live in superad_contracts; they are re-exported here because this
# package's API hands them out (SceneConfig.bev, SceneCache items).
from superad_contracts import AGENT_LABELS, BEV_CLASSES, COMMANDS, MAP_LABELS, SPLITS, BEVGrid, SceneSample
from superad_scenes.cache import SceneCache, build_cache
from superad_scenes.config import FORMAT_VERSION, CameraSpec, DegradationConfig, SceneConfig, profile
from superad_scenes.generate import generate_sample, generate_scene

__version__ = "0.1.0"

__all__ = [
    "AGENT_LABELS",
    "BEV_CLASSES",
    "COMMANDS",
    "FORMAT_VERSION",
    "MAP_LABELS",
    "SPLITS",
    "BEVGrid",
    "CameraSpec",
    "DegradationConfig",
    "SceneConfig",
    "SceneCache",
    "SceneSample",
    "build_cache",
    "generate_sample",
    "generate_scene",
    "profile",
]
