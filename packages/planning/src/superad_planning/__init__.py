"""SUPER-AD planner: anchors, truncated diffusion decoder, uncertainty-aware candidate scoring."""

# The grid lives in superad_contracts; re-exported because DiffusionPlanner and the samplers take one.
from superad_contracts import BEVGrid
from superad_planning.anchors import anchors_hash, fit_anchors, load_anchors, read_trajectories, save_anchors
from superad_planning.centerline import CENTERLINE_CLASS, centerline_distance_map
from superad_planning.config import PlannerConfig, ScoringConfig
from superad_planning.decoder import LayerPrediction
from superad_planning.grid import sample_bev, to_grid_coords
from superad_planning.model import DiffusionPlanner, PlannerInputs, PlannerOutput
from superad_planning.scheduler import TrajectoryNormalizer, TruncatedDDIM
from superad_planning.scoring import (
    SCORERS,
    CandidateScorer,
    CandidateScores,
    Evidence,
    ScoringEvidence,
    VectorMap,
    map_score_fn,
    path_min_scores,
    register_scorer,
    score_candidates,
    vector_violations,
)

__version__ = "0.1.0"

__all__ = [
    "CENTERLINE_CLASS",
    "SCORERS",
    "BEVGrid",
    "CandidateScorer",
    "CandidateScores",
    "DiffusionPlanner",
    "Evidence",
    "LayerPrediction",
    "PlannerConfig",
    "PlannerInputs",
    "PlannerOutput",
    "ScoringConfig",
    "ScoringEvidence",
    "TrajectoryNormalizer",
    "TruncatedDDIM",
    "VectorMap",
    "anchors_hash",
    "centerline_distance_map",
    "fit_anchors",
    "load_anchors",
    "map_score_fn",
    "path_min_scores",
    "read_trajectories",
    "register_scorer",
    "sample_bev",
    "save_anchors",
    "score_candidates",
    "to_grid_coords",
    "vector_violations",
]
