"""The driving model's plans start at the ego state on real scenes, whatever the weights."""

from __future__ import annotations

import numpy as np
import torch

from superad.config import load_config
from superad.modeling.driving_model import DrivingModel
from superad.scene_data.batch import collate_samples
from superad_planning.kinematics import KinematicProjection
from superad_scenes.generate import generate_scene

DT = 0.5


def _scenes(n: int) -> list:
    cfg = load_config("smoke", variant="full")
    return [generate_scene(split, i, 0, cfg.scenes)[0] for split in ("navtest", "navhard") for i in range(n)]


def test_the_expert_futures_are_nearly_reachable_plans() -> None:
    """Projecting the expert's own future onto the ego-anchored plans moves it by centimetres on average:
    the jerk bound and the ridge keep the planner able to drive as the expert does."""
    cfg = load_config("smoke", variant="full")
    batch = collate_samples(_scenes(10))
    expert = batch.trajectory
    plan = KinematicProjection(8, cfg.planner.kinematics)(expert[:, None, :, :2], batch.ego_status)[:, 0]
    err = (plan[..., :2] - expert[..., :2]).norm(dim=-1)
    assert float(err.mean()) < 0.15, err.mean(dim=1)
    assert float((plan[..., 2] - expert[..., 2]).abs().mean()) < 0.05


def test_every_candidate_starts_at_the_ego_speed_on_a_small_cache() -> None:
    """navtest and navhard scenes of the smoke world, an untrained model: the speed implied by every
    candidate's first waypoint (|p1| / 0.5 s) is within 0.3 m/s of the car's own speed carried through
    that half second by its current acceleration (v0 + a0 * 0.25 s; the world's a0 reaches 3 m/s^2, so
    a plan that honours it differs from v0 itself by up to 0.75 m/s there, as the expert does)."""
    cfg = load_config("smoke", variant="full")
    samples = _scenes(6)
    batch = collate_samples(samples)
    experts = batch.trajectory.numpy()
    anchors = np.stack([experts[i % len(samples)] for i in range(cfg.planner.num_anchors)])
    torch.manual_seed(0)
    model = DrivingModel(cfg, anchors).eval()
    out = model.plan(batch, generator=torch.Generator().manual_seed(0))
    ego = batch.ego_status.double()
    v0 = ego[:, 4:6].norm(dim=-1)
    a0 = ego[:, 6]
    expected = (v0 + a0 * DT / 2).clamp_min(0.0)
    assert bool((v0 + a0 * DT > 0).all()), "a token stops within the first interval; pick others"
    first = out.planner.trajectories[:, :, 0, :2].double().norm(dim=-1) / DT  # (B, K)
    gap = (first - expected[:, None]).abs()
    assert float(gap.max()) < 0.3, gap.max(dim=1).values
    chosen = out.selection.chosen[:, 0, :2].double().norm(dim=-1) / DT
    assert float((chosen - expected).abs().max()) < 0.3
