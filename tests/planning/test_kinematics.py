"""Ego-anchored plans against brute-force integration: start state, reachable plans, headings."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch

from superad_planning.kinematics import KinematicConfig, KinematicProjection, ego_rollout

DT = 0.5


def brute_force_plan(v0: float, a0: float, a_lat: float, jerk: np.ndarray, h: float = 1e-4) -> np.ndarray:
    """(8, 3) poses from a point-mass integrated with Euler steps of h seconds: velocity starts at (v0, 0),
    acceleration at (a0, a_lat) plus the integral of the piecewise-constant jerk (8, 2); no rollout
    curvature (a_lat is only the initial lateral acceleration). Headings along the velocity."""
    n = int(round(8 * DT / h))
    pos, vel, acc = np.zeros(2), np.array([v0, 0.0]), np.array([a0, a_lat])
    out = []
    for i in range(n):
        j = jerk[min(int(i * h / DT), 7)]
        pos = pos + vel * h + acc * h * h / 2 + j * h**3 / 6
        vel = vel + acc * h + j * h * h / 2
        acc = acc + j * h
        if (i + 1) % int(round(DT / h)) == 0:
            out.append([*pos, math.atan2(vel[1], vel[0])])
    return np.array(out)


def status(v0: float, a0: float = 0.0, a_lat: float = 0.0) -> torch.Tensor:
    s = torch.zeros(1, 8)
    s[0, 1], s[0, 4], s[0, 6], s[0, 7] = 1.0, v0, a0, a_lat
    return s


def test_rollout_of_constant_speed_and_yaw_rate_is_the_exact_arc(trajectories_factory) -> None:
    """The rollout of (v, 0, 0, v * omega) is the unicycle arc, and projecting that arc changes nothing."""
    experts = torch.from_numpy(trajectories_factory(16, seed=5))
    speed = experts[:, 0, :2].norm(dim=-1) / DT  # chord/dt underestimates the arc speed by < 1e-3
    omega = experts[:, 0, 2] / DT
    ego = torch.zeros(16, 8)
    ego[:, 4], ego[:, 7] = speed, speed * omega
    pos, _ = ego_rollout(ego, 8, KinematicConfig())
    assert float((pos - experts[..., :2]).norm(dim=-1).max()) < 0.05
    plan = KinematicProjection(8, KinematicConfig())(experts[:, None, :, :2], ego)[:, 0]
    assert float((plan[..., :2] - experts[..., :2]).norm(dim=-1).max()) < 0.05
    assert float((plan[..., 2] - experts[..., 2]).abs().max()) < 0.01


def test_a_reachable_plan_is_recovered_and_its_headings_follow_its_velocity() -> None:
    """Proposals made by brute-force integration of jerks inside the bound come back almost unchanged."""
    rng = np.random.default_rng(0)
    projection = KinematicProjection(8, KinematicConfig(ridge=1e-4))
    for _ in range(6):
        # Speeds stay well above zero (v0 - 4 |a0| - 8 max|j| > 0), so the rollout never clamps.
        v0, a0, a_lat = rng.uniform(8, 12), rng.uniform(-0.5, 1.0), 0.0
        jerk = rng.uniform(-0.7, 0.7, (8, 2))
        truth = brute_force_plan(v0, a0, a_lat, jerk)
        # The rollout bends with a_lat; with a_lat = 0 it is straight, so the jerks alone make the shape.
        plan = projection(torch.tensor(truth[None, None, :, :2], dtype=torch.float32), status(v0, a0))[0, 0]
        # tanh shrinks a 0.7 m/s^3 jerk by (0.7 / 6)^2 / 3 ~ 0.5 %: a few centimetres after 4 s.
        assert float((plan[:, :2] - torch.tensor(truth[:, :2])).norm(dim=-1).max()) < 0.06
        assert float((plan[:, 2] - torch.tensor(truth[:, 2])).abs().max()) < 0.01


def test_any_proposal_starts_at_the_ego_state() -> None:
    """Wild proposals: the first pose moves only by the bounded jerk's reach from the ego's own rollout."""
    gen = torch.Generator().manual_seed(0)
    cfg = KinematicConfig()
    ego = torch.zeros(64, 8)
    ego[:, 4] = torch.rand(64, generator=gen) * 15
    ego[:, 6] = torch.rand(64, generator=gen) * 5 - 3
    ego[:, 7] = torch.rand(64, generator=gen) * 4 - 2
    proposals = torch.randn(64, 5, 8, 2, generator=gen) * 20
    plans = KinematicProjection(8, cfg)(proposals, ego)
    rollout, _ = ego_rollout(ego, 8, cfg)
    reach = math.hypot(cfg.forward_jerk_limit, cfg.jerk_limit) * DT**3 / 6
    assert float((plans[:, :, 0, :2] - rollout[:, None, 0]).norm(dim=-1).max()) <= reach + 1e-5
    assert torch.isfinite(plans).all()


def test_forward_and_lateral_jerks_have_their_own_bounds() -> None:
    """Wild proposals saturate both bounds: forward jerks reach forward_jerk_limit and lateral ones
    jerk_limit, never more."""
    gen = torch.Generator().manual_seed(1)
    cfg = KinematicConfig(forward_jerk_limit=2.0, jerk_limit=5.0)
    ego = torch.zeros(8, 8)
    ego[:, 4] = 10.0
    jerks = KinematicProjection(8, cfg).jerks(torch.randn(8, 5, 8, 2, generator=gen) * 30, ego)
    forward, lateral = jerks[..., 0].abs().max(), jerks[..., 1].abs().max()
    assert 1.9 < float(forward) <= 2.0 and 4.5 < float(lateral) <= 5.0


def test_a_stopped_car_keeps_its_heading_and_a_standstill_stays_put() -> None:
    projection = KinematicProjection(8, KinematicConfig())
    still = projection(torch.zeros(1, 1, 8, 2), status(0.0))[0, 0]
    torch.testing.assert_close(still, torch.zeros(8, 3))
    # A car braking to a stop: the headings stay near 0 (no flip by pi where the speed crosses zero).
    stop = torch.tensor([[3.0 * min(i, 3) for i in range(1, 9)]]).T
    proposal = torch.cat([stop, torch.zeros(8, 1)], dim=-1)[None, None]
    plan = projection(proposal, status(6.0, -2.0))[0, 0]
    assert float(plan[:, 2].abs().max()) < 1e-6


def test_gradients_reach_the_proposals() -> None:
    proposals = (torch.randn(2, 3, 8, 2) * 5).requires_grad_(True)
    ego = status(8.0, 0.5, 0.3).expand(2, 8)
    KinematicProjection(8, KinematicConfig())(proposals, ego)[..., :2].sum().backward()
    assert proposals.grad is not None and bool((proposals.grad.abs().sum(dim=(2, 3)) > 0).all())


@pytest.mark.parametrize(
    "field, value",
    [("jerk_limit", 0.0), ("forward_jerk_limit", -1.0), ("ridge", -1.0), ("substeps", 0), ("dt", -0.5)],
)
def test_bad_config_is_refused(field: str, value: float) -> None:
    with pytest.raises(ValueError, match=field):
        KinematicConfig(**{field: value})


def test_bad_shapes_are_refused() -> None:
    projection = KinematicProjection(8, KinematicConfig())
    with pytest.raises(ValueError, match="proposals"):
        projection(torch.zeros(1, 2, 7, 2), status(1.0))
    with pytest.raises(ValueError, match="ego_status"):
        projection(torch.zeros(2, 2, 8, 2), status(1.0))
