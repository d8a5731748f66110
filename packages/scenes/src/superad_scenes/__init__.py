"""Procedural driving world with NAVSIM's data contract: maps, traffic, expert, rendered cameras."""

from __future__ import annotations

from superad_scenes.cache import SceneCache, build_cache
from superad_scenes.config import FORMAT_VERSION, SPLITS, CameraSpec, DegradationConfig, SceneConfig, profile
from superad_scenes.generate import generate_sample, generate_scene
from superad_scenes.grid import BEVGrid
from superad_scenes.sample import AGENT_LABELS, BEV_CLASSES, COMMANDS, MAP_LABELS, SceneSample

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
