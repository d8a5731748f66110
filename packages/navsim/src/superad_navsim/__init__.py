"""Readers of NAVSIM / OpenScene / nuPlan on-disk data and their conversion to SUPER-AD's types.

numpy, opencv, shapely, superad-contracts and superad-eval only: no torch, no navsim, no nuplan-devkit
(the optional NAVSIM agent adapter, `superad.evaluation.navsim_agent` in the app, is the one module
that imports navsim, lazily). The names below are imported on first use (``superad_contracts.lazy``).
"""

from __future__ import annotations

from superad_contracts.lazy import lazy_exports

__version__ = "0.1.0"

_EXPORTS = {
    "CAMERA_NAMES": "superad_navsim.logs",
    "LogFrame": "superad_navsim.logs",
    "MapCache": "superad_navsim.nuplan_map",
    "NavsimPaths": "superad_navsim.scenes",
    "NavsimScene": "superad_navsim.scenes",
    "NuPlanMap": "superad_navsim.nuplan_map",
    "SampleConfig": "superad_navsim.sample",
    "SceneFilter": "superad_navsim.scene_filter",
    "find_map_file": "superad_navsim.nuplan_map",
    "load_scenes": "superad_navsim.scenes",
    "read_log": "superad_navsim.logs",
    "read_scene_filter_yaml": "superad_navsim.scene_filter",
    "read_token_list": "superad_navsim.scene_filter",
    "scenes_of_log": "superad_navsim.scenes",
    "to_scene_sample": "superad_navsim.sample",
    "to_scoring_scene": "superad_navsim.scoring",
}
__all__ = list(_EXPORTS) + ["__version__"]
__getattr__, __dir__ = lazy_exports(__name__, _EXPORTS)
