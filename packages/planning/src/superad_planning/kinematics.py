"""Ego-anchored, kinematically smooth candidates: the car's own rollout plus integrated, bounded jerk.

A candidate must start where and how fast the car is: at t = 0 its position is the rear axle (origin),
its velocity is (v0, 0) along the ego heading and its acceleration is the ego's (a0 along, a_lat
across). Every candidate is therefore

    p(t) = r(t) + o(t),

r the ego's kinematic rollout (constant longitudinal acceleration a0 and constant curvature
kappa0 = a_lat / v0^2, speed clamped at 0: a braking car stops rather than reverses), and o an offset
made of piecewise-constant jerk j_m (x, y) over the T pose intervals, integrated three times from zero.
o and its first two derivatives vanish at t = 0, so the plan's start matches the ego state to second
order whatever the decoder predicts. The decoder still predicts a free (x, y) proposal (the diffusion
denoises waypoints, as DiffusionDrive); `KinematicProjection` fits the jerks to the proposal's offset
from the rollout by ridge least squares (a fixed linear map, so gradients reach every candidate), bounds
each jerk component with `limit * tanh(j / limit)` (`forward_jerk_limit` along x, `jerk_limit` along y),
and integrates. Headings are the
direction of the plan's own velocity (consistent with the path by construction), held where the plan's
forward speed drops below `heading_min_speed` (a stopped car keeps its heading), and a pose that would
lie behind the previous one stays at the previous one (a braking plan stops instead of reversing).

Shapes: ego_status (B, 8) as contracts.md (command 4, velocity (vx, vy), acceleration (ax, ay), ego
frame); proposals (B, K, T, 2) metres; plans (B, K, T, 3) (x, y metres, heading radians) at
t = dt, 2 dt, ..., T dt.
"""

from __future__ import annotations

import torch
from torch import nn

# KinematicConfig lives with the other planner configs (torch-free, so a config can be checked
# without torch); re-exported here beside the projection it configures.
from superad_planning.config import KinematicConfig

#: ego_status columns (contracts.md): velocity (vx, vy) then acceleration (ax, ay).
VELOCITY = slice(4, 6)
ACCELERATION = slice(6, 8)


def jerk_response(num_poses: int, dt: float) -> tuple[torch.Tensor, torch.Tensor]:
    """(G, H), each (T, T): position and velocity at t_k = k dt from unit jerk over interval m.

    Interval m spans [(m - 1) dt, m dt]; after it ends the jerk has left acceleration dt, velocity
    dt^2 / 2 and position dt^3 / 6, which then grow as a constant-acceleration motion.
    """
    k = torch.arange(1, num_poses + 1, dtype=torch.float64)[:, None]
    m = torch.arange(1, num_poses + 1, dtype=torch.float64)[None, :]
    after = (k - m) * dt  # time since interval m ended; < 0 where it has not ended by t_k
    pos = dt**3 / 6 + dt**2 / 2 * after + dt * after**2 / 2
    vel = dt**2 / 2 + dt * after
    started = after >= 0
    return torch.where(started, pos, 0.0), torch.where(started, vel, 0.0)


def ego_rollout(
    ego_status: torch.Tensor, num_poses: int, config: KinematicConfig
) -> tuple[torch.Tensor, torch.Tensor]:
    """The ego's own motion: (positions (B, T, 2), velocities (B, T, 2)) at t = dt .. T dt, ego frame.

    Constant acceleration a0 = ax along the heading (speed clamped at 0) and constant curvature
    kappa0 = ay / max(v0, floor)^2 (bounded), integrated with the midpoint rule in `substeps` steps.
    """
    if ego_status.dim() != 2 or ego_status.shape[1] < ACCELERATION.stop:
        raise ValueError(f"ego_rollout: ego_status must be (B, 8), got {tuple(ego_status.shape)}")
    status = ego_status.to(torch.float32)
    v0 = status[:, VELOCITY].norm(dim=-1)
    a0 = status[:, ACCELERATION.start]
    a_lat = status[:, ACCELERATION.start + 1]
    c = config
    kappa = (a_lat / v0.clamp_min(c.curvature_speed_floor) ** 2).clamp(-c.max_curvature, c.max_curvature)
    n = num_poses * c.substeps
    h = c.dt / c.substeps
    t_mid = (torch.arange(n, dtype=status.dtype, device=status.device) + 0.5) * h  # (n,)
    speed_mid = (v0[:, None] + a0[:, None] * t_mid).clamp_min(0.0)  # (B, n)
    # Heading advances by v * kappa; its value at each midpoint is the arc length so far times kappa.
    arc_end = torch.cumsum(speed_mid * h, dim=1)
    arc_mid = arc_end - speed_mid * h / 2
    yaw_mid = kappa[:, None] * arc_mid
    step = torch.stack([torch.cos(yaw_mid), torch.sin(yaw_mid)], dim=-1) * (speed_mid * h)[..., None]
    pos = torch.cumsum(step, dim=1)
    ends = torch.arange(1, num_poses + 1, device=status.device) * c.substeps - 1
    t_end = ends.to(status.dtype).add(1) * h
    speed_end = (v0[:, None] + a0[:, None] * t_end).clamp_min(0.0)
    yaw_end = kappa[:, None] * arc_end[:, ends]
    vel = torch.stack([torch.cos(yaw_end), torch.sin(yaw_end)], dim=-1) * speed_end[..., None]
    return pos[:, ends], vel


class KinematicProjection(nn.Module):
    """Proposals (B, K, T, 2) + ego_status (B, 8) -> ego-anchored smooth plans (B, K, T, 3); no weights."""

    def __init__(self, num_poses: int, config: KinematicConfig) -> None:
        super().__init__()
        self.config = config
        self.num_poses = num_poses
        g, h = jerk_response(num_poses, config.dt)
        fit = torch.linalg.solve(g.T @ g + config.ridge * torch.eye(num_poses, dtype=g.dtype), g.T)
        # Buffers (not parameters): fixed maps, moved with the module, never trained.
        self.register_buffer("position_response", g.float(), persistent=False)
        self.register_buffer("velocity_response", h.float(), persistent=False)
        self.register_buffer("jerk_fit", fit.float(), persistent=False)

    def jerks(self, proposals: torch.Tensor, ego_status: torch.Tensor) -> torch.Tensor:
        """(B, K, T, 2) bounded jerks (m/s^3, ego x / y) that best move the rollout onto the proposals."""
        self._check(proposals, ego_status)
        rollout, _ = ego_rollout(ego_status, self.num_poses, self.config)
        offset = proposals.float() - rollout[:, None]
        raw = torch.einsum("mk,bnkc->bnmc", self.jerk_fit, offset)
        c = self.config
        limit = torch.tensor([c.forward_jerk_limit, c.jerk_limit], dtype=raw.dtype, device=raw.device)
        return limit * torch.tanh(raw / limit)

    def integrate(self, jerks: torch.Tensor, ego_status: torch.Tensor) -> torch.Tensor:
        """Plans (B, K, T, 3) from jerks (B, K, T, 2) on top of the ego rollout."""
        rollout, rollout_vel = ego_rollout(ego_status, self.num_poses, self.config)
        xy = rollout[:, None] + torch.einsum("km,bnmc->bnkc", self.position_response, jerks)
        vel = rollout_vel[:, None] + torch.einsum("km,bnmc->bnkc", self.velocity_response, jerks)
        heading = self._headings(vel)
        return torch.cat([self._no_reversing(xy, heading[..., 0]), heading], dim=-1)

    def forward(self, proposals: torch.Tensor, ego_status: torch.Tensor) -> torch.Tensor:
        """Plans (B, K, T, 3): ego-anchored, jerk-bounded, headings along the velocity."""
        return self.integrate(self.jerks(proposals, ego_status), ego_status)

    def _headings(self, vel: torch.Tensor) -> torch.Tensor:
        """(B, K, T, 1) heading of each pose's velocity, the previous one kept below heading_min_speed."""
        heading = torch.atan2(vel[..., 1], vel[..., 0])
        prev = torch.zeros_like(heading[..., 0])  # the ego's own heading at t = 0
        out = []
        for k in range(heading.shape[-1]):
            direction = torch.stack([torch.cos(prev), torch.sin(prev)], dim=-1)
            forward = (vel[..., k, :] * direction).sum(-1)
            prev = torch.where(forward >= self.config.heading_min_speed, heading[..., k], prev)
            out.append(prev)
        return torch.stack(out, dim=-1)[..., None]

    @staticmethod
    def _no_reversing(xy: torch.Tensor, heading: torch.Tensor) -> torch.Tensor:
        """(B, K, T, 2) poses where a pose behind the previous one (along its heading) stays there.

        A jerk-integrated plan cannot stop exactly (its acceleration would have to jump to 0), so a plan
        braking to a standstill overshoots into reversing; the car stops at its furthest point instead.
        """
        prev = torch.zeros_like(xy[..., 0, :])
        prev_heading = torch.zeros_like(heading[..., 0])
        out = []
        for k in range(xy.shape[-2]):
            direction = torch.stack([torch.cos(prev_heading), torch.sin(prev_heading)], dim=-1)
            ahead = ((xy[..., k, :] - prev) * direction).sum(-1, keepdim=True) > 0
            prev = torch.where(ahead, xy[..., k, :], prev)
            prev_heading = heading[..., k]
            out.append(prev)
        return torch.stack(out, dim=-2)

    def _check(self, proposals: torch.Tensor, ego_status: torch.Tensor) -> None:
        if proposals.dim() != 4 or proposals.shape[2:] != (self.num_poses, 2):
            raise ValueError(
                f"KinematicProjection: proposals must be (B, K, {self.num_poses}, 2), "
                f"got {tuple(proposals.shape)}"
            )
        if ego_status.dim() != 2 or ego_status.shape[0] != proposals.shape[0]:
            raise ValueError(
                f"KinematicProjection: ego_status must be ({proposals.shape[0]}, 8), "
                f"got {tuple(ego_status.shape)}"
            )
