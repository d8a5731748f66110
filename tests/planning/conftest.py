"""Shared builders for the planning tests: synthetic expert trajectories, a tiny planner and its inputs."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from superad_planning import BEVGrid, DiffusionPlanner, PlannerConfig, PlannerInputs


def synthetic_trajectories(n: int, seed: int = 0) -> np.ndarray:
    """(n, 8, 3) plausible expert futures: forward speed 2-12 m/s, constant yaw rate, ego frame."""
    rng = np.random.default_rng(seed)
    speed = rng.uniform(2.0, 12.0, n)
    yaw_rate = rng.uniform(-0.25, 0.25, n)
    t = np.arange(1, 9) * 0.5
    heading = yaw_rate[:, None] * t
    # Integrate the unicycle in fine steps so the poses are consistent with their headings.
    fine = np.linspace(0, 4.0, 801)[1:]
    h_f = yaw_rate[:, None] * fine
    dx = np.cumsum(speed[:, None] * np.cos(h_f) * 0.005, axis=1)
    dy = np.cumsum(speed[:, None] * np.sin(h_f) * 0.005, axis=1)
    idx = (t / 0.005).astype(int) - 1
    return np.stack([dx[:, idx], dy[:, idx], heading], axis=-1).astype(np.float32)


@pytest.fixture
def grid() -> BEVGrid:
    return BEVGrid(x_min=-16.0, x_max=48.0, y_min=-32.0, y_max=32.0, resolution=2.0)


@pytest.fixture
def tiny_config() -> PlannerConfig:
    return PlannerConfig(
        num_anchors=6,
        feature_channels=16,
        d_model=32,
        num_heads=4,
        ffn_dim=64,
        point_embed_dim=32,
        dropout=0.0,
    )


@pytest.fixture
def anchors(tiny_config: PlannerConfig) -> np.ndarray:
    from superad_planning import fit_anchors

    return fit_anchors(synthetic_trajectories(200), k=tiny_config.num_anchors, seed=0)


@pytest.fixture
def planner(tiny_config: PlannerConfig, grid: BEVGrid, anchors: np.ndarray) -> DiffusionPlanner:
    torch.manual_seed(0)
    return DiffusionPlanner(tiny_config, grid, anchors)


def ego_status_of(trajectories: torch.Tensor) -> torch.Tensor:
    """(B, 8) ego status a synthetic constant-speed, constant-yaw-rate future (B, 8, 3) starts from.

    Command "straight", velocity (v, 0) with v the first segment's length over 0.5 s, acceleration
    (0, v * yaw rate) with the yaw rate from the first heading.
    """
    speed = trajectories[:, 0, :2].norm(dim=-1) / 0.5
    yaw_rate = trajectories[:, 0, 2] / 0.5
    status = torch.zeros(trajectories.shape[0], 8)
    status[:, 1] = 1.0
    status[:, 4] = speed
    status[:, 7] = speed * yaw_rate
    return status


def make_inputs(
    config: PlannerConfig,
    grid: BEVGrid,
    batch: int = 2,
    seed: int = 0,
    ego_status: torch.Tensor | None = None,
) -> PlannerInputs:
    """Random perception tensors; the ego status is random unless given (then it must be (batch, 8))."""
    gen = torch.Generator().manual_seed(seed)
    return PlannerInputs(
        bev_features=torch.randn(batch, config.feature_channels, grid.height, grid.width, generator=gen),
        agent_queries=torch.randn(batch, 30, config.feature_channels, generator=gen),
        ego_status=(
            torch.randn(batch, config.ego_status_dim, generator=gen) if ego_status is None else ego_status
        ),
    )


@pytest.fixture
def inputs(tiny_config: PlannerConfig, grid: BEVGrid) -> PlannerInputs:
    return make_inputs(tiny_config, grid)


@pytest.fixture
def trajectories_factory():
    """The synthetic_trajectories builder (tests cannot import conftest under importlib mode)."""
    return synthetic_trajectories


@pytest.fixture
def inputs_factory():
    """The make_inputs builder."""
    return make_inputs


@pytest.fixture
def ego_status_factory():
    """The ego_status_of builder."""
    return ego_status_of
