"""The comfort penalty against hand-built motions: constant speed and turns are free, hard starts pay."""

from __future__ import annotations

import math

import pytest
import torch

from superad_losses.comfort import ComfortLimits, comfort_loss, comfort_signals

DT = 0.5
T = torch.arange(1, 9, dtype=torch.float64) * DT


def ego(v: float = 0.0, a: float = 0.0, a_lat: float = 0.0) -> torch.Tensor:
    s = torch.zeros(1, 8, dtype=torch.float64)
    s[0, 4], s[0, 6], s[0, 7] = v, a, a_lat
    return s


def straight(x: torch.Tensor) -> torch.Tensor:
    return torch.stack([x, torch.zeros_like(x), torch.zeros_like(x)], dim=-1)[None]


def test_constant_acceleration_is_measured_exactly() -> None:
    """x = v t + a t^2 / 2 from the car's own v and a: every acceleration sample is a, every jerk 0."""
    v, a = 8.0, -1.5
    s = comfort_signals(straight(v * T + a * T**2 / 2), ego(v, a), DT)
    torch.testing.assert_close(s["lon_accel"], torch.full((1, 8), a, dtype=torch.float64))
    torch.testing.assert_close(s["jerk"], torch.zeros(1, 7, dtype=torch.float64), atol=1e-9, rtol=0)
    assert float(comfort_loss(straight(v * T + a * T**2 / 2), ego(v, a))) == 0.0


def test_a_steady_turn_has_its_yaw_rate_and_lateral_acceleration() -> None:
    """A circle of radius r at speed v: yaw rate v / r and lateral acceleration about v^2 / r."""
    v, r = 6.0, 30.0
    phi = v * T / r
    plan = torch.stack([r * torch.sin(phi), r * (1 - torch.cos(phi)), phi], dim=-1)[None]
    s = comfort_signals(plan, ego(v, 0.0, v * v / r), DT)
    torch.testing.assert_close(s["yaw_rate"], torch.full((1, 8), v / r, dtype=torch.float64))
    # The chord-based speed is v * sinc(phi / 2): lateral acceleration within a percent of v^2 / r.
    assert float((s["lat_accel"] - v * v / r).abs().max()) < 0.01 * v * v / r
    assert float(comfort_loss(plan, ego(v, 0.0, v * v / r))) == 0.0


def test_a_plan_off_the_car_speed_pays_and_the_gradient_pulls_it_back() -> None:
    """The car drives 10 m/s, the plan starts as if at 5 m/s: an implied -10 m/s^2 step at t = 0."""
    plan = straight(5.0 * T).requires_grad_(True)
    loss = comfort_loss(plan, ego(10.0))
    lim = ComfortLimits()
    excess = -10.0 - 0.8 * lim.lon_accel[0]
    assert float(loss.detach()) >= excess**2 / 8 / 6 > 0
    loss.backward()
    assert float(plan.grad[0, 0, 0]) < 0  # moving the first pose forward lowers the loss


def test_yaw_is_wrapped() -> None:
    """Headings just either side of +-pi are a small turn, not a 2 pi spin."""
    heading = torch.tensor([math.pi - 0.01, -math.pi + 0.01] * 4, dtype=torch.float64)
    plan = torch.stack([-T * 5, torch.zeros(8, dtype=torch.float64), heading], dim=-1)[None]
    s = comfort_signals(plan, ego(5.0), DT)
    assert float(s["yaw_rate"][0, 1:].abs().max()) < 0.05


def test_bad_shapes_and_margin_are_refused() -> None:
    with pytest.raises(ValueError, match="plans"):
        comfort_loss(torch.zeros(1, 8, 2), ego())
    with pytest.raises(ValueError, match="ego_status"):
        comfort_loss(torch.zeros(2, 8, 3), ego())
    with pytest.raises(ValueError, match="margin"):
        comfort_loss(torch.zeros(1, 8, 3), ego(), margin=0.0)
