"""Consecutive frames of one log: plans built the planner's way from each frame's own ego state pass EC."""

from __future__ import annotations

import numpy as np
import torch

from superad.config import load_config
from superad_eval.comfort import extended_comfort
from superad_eval.scene_evaluator import SceneEvaluator
from superad_eval.types import Trajectory
from superad_planning.kinematics import KinematicProjection
from superad_scenes.generate import generate_scene

#: navhard logs of the smoke world whose two stage-1 frames are used. Log 1 is left out: its current
#: frame turns right at 0.98 rad/s once projected (the yaw-rate limit is 0.95), so its plan fails HC
#: and EC with it, whatever the noise; that is comfort, not frame-to-frame consistency.
LOGS = (0, 2, 3)


def _pairs(logs: tuple[int, ...]) -> list[tuple]:
    """(previous, current) navhard stage-1 frames 0.5 s apart, one pair per log (8 tokens a log)."""
    cfg = load_config("smoke", variant="full")
    out = []
    for log in logs:
        prev = generate_scene("navhard", 8 * log, 0, cfg.scenes)
        now = generate_scene("navhard", 8 * log + 1, 0, cfg.scenes)
        assert now[1].previous_token == prev[1].token
        out.append((prev, now))
    return out


def test_plans_of_two_frames_half_a_second_apart_pass_extended_comfort() -> None:
    """Each frame's plan is the kinematic projection, from that frame's ego state, of the log's motion
    seen from it plus the planner's fixed inference noise at the strength a trained decoder leaves
    (30 % of the t = 8 start noise): the same draw in both frames, as the model now uses. EC passes on
    every pair; the same noise drawn afresh per call (the earlier inference) fails some."""
    cfg = load_config("smoke", variant="full")
    projection = KinematicProjection(8, cfg.planner.kinematics)
    # sigma_8 ~ 0.9 m along x, 0.73 m along y (planner-spec 1.4).
    scale = torch.tensor([0.9, 0.73]) * 0.3
    fixed = torch.randn(8, 2, generator=torch.Generator().manual_seed(0)) * scale
    fresh = torch.Generator().manual_seed(1)

    def plan(sample, noise: torch.Tensor) -> Trajectory:
        proposal = torch.from_numpy(sample.trajectory[None, None, :, :2]) + noise
        poses = projection(proposal, torch.from_numpy(sample.ego_status[None]))[0, 0]
        return Trajectory.from_array(poses.double().numpy())

    passed_fixed, passed_fresh = [], []
    for (s_prev, sc_prev), (s_now, sc_now) in _pairs(LOGS):
        gap = sc_now.timestamp_s - sc_prev.timestamp_s
        assert abs(gap - 0.5) < 1e-9
        draws = (
            (lambda: fixed, passed_fixed),
            (lambda: torch.randn(8, 2, generator=fresh) * scale, passed_fresh),
        )
        for noise_of, passed in draws:
            prev = SceneEvaluator(sc_prev).evaluate(plan(s_prev, noise_of())).states
            now = SceneEvaluator(sc_now).evaluate(plan(s_now, noise_of())).states
            passed.append(extended_comfort(now, prev, gap))
    assert all(v == 1.0 for v in passed_fixed), passed_fixed
    assert np.mean(passed_fresh) < 1.0, passed_fresh
