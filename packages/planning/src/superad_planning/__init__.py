"""SUPER-AD planner: anchors, truncated diffusion decoder, uncertainty-aware candidate scoring.

The names below are imported on first use (``superad_contracts.lazy``), so the app's config schema can
read `PlannerConfig` without importing torch. The grid lives in superad_contracts; it is re-exported
because DiffusionPlanner and the samplers take one.
"""

from __future__ import annotations

from superad_contracts.lazy import lazy_exports

__version__ = "0.1.0"

_EXPORTS = {
    "CENTERLINE_CLASS": "superad_planning.centerline",
    "SCORERS": "superad_planning.scoring",
    "BEVGrid": "superad_contracts",
    "CandidateScorer": "superad_planning.scoring",
    "CandidateScores": "superad_planning.scoring",
    "DiffusionPlanner": "superad_planning.model",
    "Evidence": "superad_planning.scoring",
    "LayerPrediction": "superad_planning.decoder",
    "PlannerConfig": "superad_planning.config",
    "PlannerInputs": "superad_planning.model",
    "PlannerOutput": "superad_planning.model",
    "ScoringConfig": "superad_planning.config",
    "ScoringEvidence": "superad_planning.scoring",
    "TrajectoryNormalizer": "superad_planning.scheduler",
    "TruncatedDDIM": "superad_planning.scheduler",
    "VectorMap": "superad_planning.scoring",
    "anchors_hash": "superad_planning.anchors",
    "centerline_distance_map": "superad_planning.centerline",
    "fit_anchors": "superad_planning.anchors",
    "load_anchors": "superad_planning.anchors",
    "map_score_fn": "superad_planning.scoring",
    "path_min_scores": "superad_planning.scoring",
    "read_trajectories": "superad_planning.anchors",
    "register_scorer": "superad_planning.scoring",
    "sample_bev": "superad_planning.grid",
    "save_anchors": "superad_planning.anchors",
    "score_candidates": "superad_planning.scoring",
    "to_grid_coords": "superad_planning.grid",
    "vector_violations": "superad_planning.scoring",
}
__all__ = list(_EXPORTS)
__getattr__, __dir__ = lazy_exports(__name__, _EXPORTS)
