"""Procedural driving world with NAVSIM's data contract: maps, traffic, expert, rendered cameras.

The names below are imported on first use (``superad_contracts.lazy``), so reading `SceneConfig` does not
load the renderer. The grid, tables and SceneSample live in superad_contracts; they are re-exported
because this package's API hands them out (SceneConfig.bev, SceneCache items).
"""

from __future__ import annotations

from superad_contracts.lazy import lazy_exports

__version__ = "0.1.0"

_EXPORTS = {
    "AGENT_LABELS": "superad_contracts",
    "BEV_CLASSES": "superad_contracts",
    "COMMANDS": "superad_contracts",
    "FORMAT_VERSION": "superad_scenes.config",
    "MAP_LABELS": "superad_contracts",
    "SPLITS": "superad_contracts",
    "BEVGrid": "superad_contracts",
    "CameraSpec": "superad_scenes.config",
    "DegradationConfig": "superad_scenes.config",
    "DegradationOverride": "superad_scenes.config",
    "SceneConfig": "superad_scenes.config",
    "SceneCache": "superad_scenes.cache",
    "SceneSample": "superad_contracts",
    "build_cache": "superad_scenes.cache",
    "generate_sample": "superad_scenes.generate",
    "generate_scene": "superad_scenes.generate",
    "profile": "superad_scenes.config",
}
__all__ = list(_EXPORTS)
__getattr__, __dir__ = lazy_exports(__name__, _EXPORTS)
