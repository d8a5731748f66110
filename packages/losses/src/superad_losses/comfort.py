"""A differentiable comfort penalty on one plan per sample: what NAVSIM's history comfort (HC) judges.

HC fails a plan whose (tracked) motion exceeds nuPlan's limits on longitudinal acceleration, lateral
acceleration, jerk, yaw rate or yaw acceleration. Here those quantities come from finite differences of
the plan's poses at `dt`, with the car's own state prepended: the pose one step in the past under its
current velocity and acceleration (ego_status), and the current pose (the origin, heading 0), so a plan
that starts off the car's speed is penalised for the acceleration it implies. Each signal pays the
squared excess over `margin` times its limit; the loss is the mean over signals and samples.

Shapes: plans (B, T, 3) ego frame (x, y metres; heading radians) at t = dt .. T dt; ego_status (B, 8)
as contracts.md (velocity at 4:6, acceleration at 6:8).
"""

from __future__ import annotations

from dataclasses import dataclass

import torch


@dataclass(frozen=True)
class ComfortLimits:
    """nuPlan / NAVSIM comfort bounds (`pdm_comfort_metrics`), the thresholds HC applies."""

    lon_accel: tuple[float, float] = (-4.05, 2.40)
    """Longitudinal acceleration range, m/s^2."""
    lat_accel: float = 4.89
    """|lateral acceleration| bound, m/s^2."""
    jerk: float = 8.37
    """|jerk| (vector magnitude) bound, m/s^3."""
    lon_jerk: float = 4.13
    """|longitudinal jerk| bound, m/s^3."""
    yaw_rate: float = 0.95
    """|yaw rate| bound, rad/s."""
    yaw_accel: float = 1.93
    """|yaw acceleration| bound, rad/s^2."""


def _wrap(angle: torch.Tensor) -> torch.Tensor:
    return torch.atan2(torch.sin(angle), torch.cos(angle))


def comfort_signals(
    plans: torch.Tensor, ego_status: torch.Tensor, dt: float = 0.5
) -> dict[str, torch.Tensor]:
    """Finite-difference motion of the car's past step, its present and the plan, each (B, n) per signal.

    Accelerations sit at t = 0 .. (T - 1) dt (lon / lat along each pose's heading), jerks at
    dt / 2 .. , yaw rates at dt / 2 .., yaw accelerations at dt ...
    """
    if plans.dim() != 3 or plans.shape[-1] != 3:
        raise ValueError(f"comfort_signals: plans must be (B, T, 3), got {tuple(plans.shape)}")
    if ego_status.dim() != 2 or ego_status.shape[0] != plans.shape[0] or ego_status.shape[1] < 8:
        raise ValueError(
            f"comfort_signals: ego_status must be ({plans.shape[0]}, 8), got {tuple(ego_status.shape)}"
        )
    ego = ego_status.to(plans)
    vel, acc = ego[:, 4:6], ego[:, 6:8]
    past = -vel * dt + acc * dt * dt / 2
    xy = torch.cat([past[:, None], torch.zeros_like(past)[:, None], plans[..., :2]], dim=1)  # (B, T+2, 2)
    heading = torch.cat([torch.zeros_like(plans[:, :1, 2]), plans[..., 2]], dim=1)  # (B, T+1) at 0 .. T dt
    speed_vec = (xy[:, 1:] - xy[:, :-1]) / dt  # (B, T+1) at -dt/2 ..
    accel_vec = (speed_vec[:, 1:] - speed_vec[:, :-1]) / dt  # (B, T) at 0 .. (T-1) dt
    h = heading[:, :-1]
    forward = torch.stack([torch.cos(h), torch.sin(h)], dim=-1)
    left = torch.stack([-torch.sin(h), torch.cos(h)], dim=-1)
    lon = (accel_vec * forward).sum(-1)
    jerk_vec = (accel_vec[:, 1:] - accel_vec[:, :-1]) / dt
    yaw_rate = _wrap(heading[:, 1:] - heading[:, :-1]) / dt
    return {
        "lon_accel": lon,
        "lat_accel": (accel_vec * left).sum(-1),
        "jerk": jerk_vec.norm(dim=-1),
        "lon_jerk": (lon[:, 1:] - lon[:, :-1]) / dt,
        "yaw_rate": yaw_rate,
        "yaw_accel": (yaw_rate[:, 1:] - yaw_rate[:, :-1]) / dt,
    }


def comfort_loss(
    plans: torch.Tensor,
    ego_status: torch.Tensor,
    dt: float = 0.5,
    limits: ComfortLimits | None = None,
    margin: float = 0.8,
) -> torch.Tensor:
    """Mean squared excess of every comfort signal over margin x its limit (0 for a comfortable plan)."""
    if not 0 < margin <= 1:
        raise ValueError(f"comfort_loss: margin must lie in (0, 1], got {margin}")
    lim = limits or ComfortLimits()
    s = comfort_signals(plans, ego_status, dt)
    lo, hi = lim.lon_accel
    excess = [
        torch.relu(s["lon_accel"] - margin * hi) + torch.relu(margin * lo - s["lon_accel"]),
        torch.relu(s["lat_accel"].abs() - margin * lim.lat_accel),
        torch.relu(s["jerk"] - margin * lim.jerk),
        torch.relu(s["lon_jerk"].abs() - margin * lim.lon_jerk),
        torch.relu(s["yaw_rate"].abs() - margin * lim.yaw_rate),
        torch.relu(s["yaw_accel"].abs() - margin * lim.yaw_accel),
    ]
    return torch.stack([e.square().mean() for e in excess]).mean()
