"""Readers of NAVSIM / OpenScene / nuPlan on-disk data and their conversion to SUPER-AD's types.

numpy, opencv, shapely, superad-contracts and superad-eval only: no torch, no navsim, no nuplan-devkit
(the optional NAVSIM agent adapter, `superad.evaluation.navsim_agent` in the app, is the one module
that imports navsim, lazily).
"""

from __future__ import annotations

from superad_navsim.logs import CAMERA_NAMES, LogFrame, read_log
from superad_navsim.nuplan_map import MapCache, NuPlanMap, find_map_file
from superad_navsim.sample import SampleConfig, to_scene_sample
from superad_navsim.scene_filter import SceneFilter, read_scene_filter_yaml, read_token_list
from superad_navsim.scenes import NavsimPaths, NavsimScene, load_scenes, scenes_of_log
from superad_navsim.scoring import to_scoring_scene

__version__ = "0.1.0"

__all__ = [
    "CAMERA_NAMES",
    "LogFrame",
    "MapCache",
    "NavsimPaths",
    "NavsimScene",
    "NuPlanMap",
    "SampleConfig",
    "SceneFilter",
    "find_map_file",
    "load_scenes",
    "read_log",
    "read_scene_filter_yaml",
    "read_token_list",
    "scenes_of_log",
    "to_scene_sample",
    "to_scoring_scene",
    "__version__",
]
