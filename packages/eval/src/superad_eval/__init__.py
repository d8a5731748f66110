"""NAVSIM PDMS / EPDMS evaluator for SUPER-AD (numpy, scipy, shapely; no torch).

The names below are imported on first use (``superad_eval.lazy``): a config module that needs only
``superad_eval.config`` or the agent registry does not pay for scipy.
"""

from __future__ import annotations

from superad_eval.lazy import lazy_exports

__version__ = "0.1.0"

_EXPORTS = {
    "PDMReference": "superad_eval.types",
    "Agent": "superad_eval.agents",
    "PredictionsAgent": "superad_eval.agents",
    "agent_names": "superad_eval.agents",
    "make_agent": "superad_eval.agents",
    "register_agent": "superad_eval.agents",
    "DEFAULT_METRICS": "superad_eval.metric_set",
    "Metric": "superad_eval.metric_set",
    "MetricSet": "superad_eval.metric_set",
    "ProposalContext": "superad_eval.metric_set",
    "Role": "superad_eval.metric_set",
    "Stage": "superad_eval.metric_set",
    "EvaluationResult": "superad_eval.evaluate",
    "PDMClosedConfig": "superad_eval.config",
    "Protocol": "superad_eval.config",
    "ReactiveTrafficConfig": "superad_eval.config",
    "ResultsTable": "superad_eval.results",
    "SceneEvaluator": "superad_eval.scene_evaluator",
    "SceneScore": "superad_eval.scene_evaluator",
    "ScorerConfig": "superad_eval.config",
    "SimulatorConfig": "superad_eval.config",
    "TokenResult": "superad_eval.evaluate",
    "Traffic": "superad_eval.config",
    "VehicleParameters": "superad_eval.config",
    "attach_pdm_references": "superad_eval.evaluate",
    "run_baseline": "superad_eval.evaluate",
    "score_scenes": "superad_eval.evaluate",
    "stage_two_weights": "superad_eval.evaluate",
    "MapLayer": "superad_eval.types",
    "LaneGraph": "superad_eval.types",
    "MapPolygon": "superad_eval.types",
    "ScoringScene": "superad_eval.types",
    "Trajectory": "superad_eval.types",
    "load_predictions": "superad_eval.io",
    "load_scoring_dir": "superad_eval.io",
    "load_scoring_scenes": "superad_eval.io",
    "save_predictions": "superad_eval.io",
    "save_scoring_scenes": "superad_eval.io",
}
__all__ = list(_EXPORTS)
__getattr__, __dir__ = lazy_exports(__name__, _EXPORTS)
