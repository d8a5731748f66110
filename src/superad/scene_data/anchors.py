"""The planner's k-means anchors of a run, fitted on the navtrain expert trajectories of its cache."""

from __future__ import annotations

import numpy as np

from superad.config import SuperADConfig
from superad.scene_data.cache import open_cache
from superad_planning.anchors import fit_anchors


def anchors_for(cfg: SuperADConfig) -> np.ndarray:
    """(K, 8, 3) float32 anchors: k-means (K = ``planner.num_anchors``, seeded by ``seed``) of navtrain.

    A pure function of the scene cache and the config: the same config gives the same anchors.
    """
    trajectories = open_cache(cfg).trajectories("navtrain")
    return fit_anchors(trajectories, k=cfg.planner.num_anchors, seed=cfg.seed)
