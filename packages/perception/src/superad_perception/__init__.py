"""SUPER-AD camera-only BEV perception: backbone, BEV encoder, uncertainty heads, S_safe read-out.

The names below are imported on first use (``superad_contracts.lazy``), so the app's config schema can
read `PerceptionConfig` without importing torch. The grid and class table live in superad_contracts;
they are re-exported because PerceptionConfig.grid and the seg channels are in their terms.
"""

from __future__ import annotations

from superad_contracts.lazy import lazy_exports

__version__ = "0.1.0"

_EXPORTS = {
    "BEV_CLASSES": "superad_contracts",
    "BEVGrid": "superad_contracts",
    "BEVPerception": "superad_perception.model",
    "PerceptionConfig": "superad_perception.config",
    "PerceptionOutput": "superad_perception.model",
}
__all__ = list(_EXPORTS)
__getattr__, __dir__ = lazy_exports(__name__, _EXPORTS)
