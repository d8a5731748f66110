"""NAVSIM PDMS / EPDMS evaluator for SUPER-AD (numpy, scipy, shapely; no torch)."""

from __future__ import annotations

from superad_eval.agents import Agent, PredictionsAgent, agent_names, make_agent, register_agent
from superad_eval.config import PDMClosedConfig, Protocol, ScorerConfig, SimulatorConfig, VehicleParameters
from superad_eval.evaluate import (
    EvaluationResult,
    TokenResult,
    attach_pdm_references,
    run_baseline,
    score_scenes,
    stage_two_weights,
)
from superad_eval.io import (
    load_predictions,
    load_scoring_dir,
    load_scoring_scenes,
    save_predictions,
    save_scoring_scenes,
)
from superad_eval.metric_set import DEFAULT_METRICS, Metric, MetricSet, ProposalContext, Role, Stage
from superad_eval.results import ResultsTable
from superad_eval.scene_evaluator import SceneEvaluator, SceneScore
from superad_eval.types import LaneGraph, MapLayer, MapPolygon, PDMReference, ScoringScene, Trajectory

__version__ = "0.1.0"

__all__ = [
    "PDMReference",
    "Agent",
    "PredictionsAgent",
    "agent_names",
    "make_agent",
    "register_agent",
    "DEFAULT_METRICS",
    "Metric",
    "MetricSet",
    "ProposalContext",
    "Role",
    "Stage",
    "EvaluationResult",
    "PDMClosedConfig",
    "Protocol",
    "ResultsTable",
    "SceneEvaluator",
    "SceneScore",
    "ScorerConfig",
    "SimulatorConfig",
    "TokenResult",
    "VehicleParameters",
    "attach_pdm_references",
    "run_baseline",
    "score_scenes",
    "stage_two_weights",
    "MapLayer",
    "LaneGraph",
    "MapPolygon",
    "ScoringScene",
    "Trajectory",
    "load_predictions",
    "load_scoring_dir",
    "load_scoring_scenes",
    "save_predictions",
    "save_scoring_scenes",
]
