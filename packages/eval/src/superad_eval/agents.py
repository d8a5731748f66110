"""Baseline agents: constant velocity, the human (expert) log and PDM-Closed."""

from __future__ import annotations

import numpy as np

from superad_eval.scene_evaluator import SceneEvaluator
from superad_eval.types import TRAJECTORY_INTERVAL_S, TRAJECTORY_POSES, ScoringScene, Trajectory

AGENTS = ("constant-velocity", "human", "pdm-closed")


def constant_velocity_trajectory(scene: ScoringScene) -> Trajectory:
    """NAVSIM's ConstantVelocityAgent: straight ahead at the t = 0 speed |(vx, vy)|, heading 0."""
    speed = float(np.hypot(scene.ego_state[3], scene.ego_state[4]))
    t = np.arange(1, TRAJECTORY_POSES + 1) * TRAJECTORY_INTERVAL_S
    return Trajectory(np.stack([speed * t, np.zeros_like(t), np.zeros_like(t)], axis=1))


def human_trajectory(scene: ScoringScene) -> Trajectory:
    """The logged expert future (ValueError if the scene has none)."""
    if scene.human_trajectory is None:
        raise ValueError(f"ScoringScene {scene.token!r}: the human agent needs 'human_trajectory'")
    return scene.human_trajectory


def agent_trajectory(agent: str, evaluator: SceneEvaluator) -> Trajectory:
    """The named baseline's trajectory for the evaluator's scene (PDM-Closed reuses its cached plan)."""
    if agent == "constant-velocity":
        return constant_velocity_trajectory(evaluator.scene)
    if agent == "human":
        return human_trajectory(evaluator.scene)
    if agent == "pdm-closed":
        return evaluator.pdm_closed_trajectory()
    raise ValueError(f"unknown agent {agent!r}; choose one of {list(AGENTS)}")
