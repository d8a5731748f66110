"""Scoring what the model predicts: the NAVSIM protocol per split, perception metrics, the per-epoch
validation callback and the end-of-training evaluation. Sits above ``scene_data`` and ``modeling``."""

from superad.evaluation.split_scorer import SplitScorer

__all__ = ["SplitScorer"]
