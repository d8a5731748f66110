"""``SplitScorer``: the NAVSIM-protocol scores of one scene cache's splits, for the model and the baselines.

The validation callback, the end-of-training evaluation and ``superad evaluate`` are handed one; the
DataModule only loads data. The protocol itself (metric names, the baseline cache files and their lock)
is ``evaluation.protocol``.
"""

from __future__ import annotations

from collections.abc import Mapping

import numpy as np

from superad.config import SuperADConfig
from superad.evaluation.protocol import baseline_scores, evaluate_predictions, score_predictions
from superad.scene_data.cache import OpenCache
from superad_eval.evaluate import EvaluationResult


class SplitScorer:
    """Scores trajectories predicted on a split of ``cache`` (built from ``cfg``), and its baselines."""

    def __init__(self, cfg: SuperADConfig, cache: OpenCache) -> None:
        self.cfg = cfg
        self.cache = cache
        """The scene cache whose scoring scenes are scored (read lazily, split by split)."""

    def score(self, split: str, trajectories: Mapping[str, np.ndarray]) -> dict[str, float]:
        """NAVSIM-protocol metrics (``EPDMS``, ``NC``, ...) of the trajectories (token -> (8, 3) ego frame)
        predicted on ``split``; every scene of the split needs one."""
        return score_predictions(self.cfg, self.cache, split, trajectories)

    def evaluate(self, split: str, trajectories: Mapping[str, np.ndarray]) -> EvaluationResult:
        """The full evaluation of the trajectories predicted on ``split``: the aggregate ``score``
        gives, plus the per-token and per-unit rows (``units``: tokens, or two-stage groups)."""
        return evaluate_predictions(self.cfg, self.cache, split, trajectories)

    def baselines(self, split: str) -> dict[str, dict[str, float]]:
        """Method -> metrics of the configured baselines and the human on ``split`` (cached per cache)."""
        return baseline_scores(self.cfg, self.cache, split)
