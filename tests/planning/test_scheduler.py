"""Truncated DDIM: schedule values, exact inversion, DDIM consistency, truncated start, timesteps."""

from __future__ import annotations

import math

import pytest
import torch

from superad_planning import PlannerConfig, TrajectoryNormalizer, TruncatedDDIM


def _reference_abar(t: int) -> float:
    """abar_t from the scaled-linear betas, by an explicit product (independent of the vectorised code)."""
    prod = 1.0
    for s in range(t + 1):
        beta = (math.sqrt(1e-4) + s * (math.sqrt(0.02) - math.sqrt(1e-4)) / 999) ** 2
        prod *= 1.0 - beta
    return prod


@pytest.fixture
def sched() -> TruncatedDDIM:
    return TruncatedDDIM(PlannerConfig())


def test_schedule_matches_explicit_product_and_spec_table(sched: TruncatedDDIM) -> None:
    for t in (0, 8, 10, 49, 999):
        assert float(sched.alphas_cumprod[t]) == pytest.approx(_reference_abar(t), rel=1e-5)
    # planner-spec 1.4 table: sigma_8 = 0.0316, sigma_49 = 0.0943.
    assert math.sqrt(1 - float(sched.alphas_cumprod[8])) == pytest.approx(0.0316, abs=2e-4)
    assert math.sqrt(1 - float(sched.alphas_cumprod[49])) == pytest.approx(0.0943, abs=2e-4)


def test_noising_then_exact_inverse_recovers_clean_sample(sched: TruncatedDDIM) -> None:
    gen = torch.Generator().manual_seed(0)
    x0 = torch.rand(5, 20, 8, 2, generator=gen) * 2 - 1
    noise = torch.randn(x0.shape, generator=gen)
    t = torch.tensor([0, 7, 49, 500, 999])
    x_t = sched.add_noise(x0, noise, t)
    assert not torch.allclose(x_t, x0, atol=1e-3)
    torch.testing.assert_close(sched.recover_clean(x_t, noise, t), x0, atol=2e-4, rtol=0)


def test_ddim_step_with_true_clean_sample_lands_on_the_same_noise_path(sched: TruncatedDDIM) -> None:
    gen = torch.Generator().manual_seed(1)
    x0 = torch.rand(2, 20, 8, 2, generator=gen) * 1.8 - 0.9
    noise = torch.randn(x0.shape, generator=gen)
    x10 = sched.add_noise(x0, noise, torch.tensor([10, 10]))
    x4 = sched.step(x0, 10, x10, 4)
    torch.testing.assert_close(x4, sched.add_noise(x0, noise, torch.tensor([4, 4])), atol=1e-5, rtol=0)
    # Past the last step abar = 1: the step returns the clean sample itself.
    torch.testing.assert_close(sched.step(x0, 10, x10, -1), x0, atol=1e-6, rtol=0)
    with pytest.raises(ValueError, match="backwards"):
        sched.step(x0, 4, x10, 10)


def test_truncated_start_is_close_to_the_anchors(sched: TruncatedDDIM) -> None:
    gen = torch.Generator().manual_seed(2)
    anchors = torch.rand(64, 20, 8, 2, generator=gen) * 1.6 - 0.8
    start = sched.truncated_start(anchors, torch.randn(anchors.shape, generator=gen))
    # sqrt(abar_8) ~ 0.9995 and sigma_8 ~ 0.0316 in normalised units (~0.9 m along x).
    dev = start - anchors
    assert float(dev.std()) == pytest.approx(0.0316, rel=0.05)
    metres = sched.normalizer.denormalize(start) - sched.normalizer.denormalize(anchors)
    assert float(metres[..., 0].abs().mean()) < 1.0
    assert float(metres.abs().max()) < 6.0


def test_inference_timesteps_follow_diffusiondrive(sched: TruncatedDDIM) -> None:
    assert sched.inference_timesteps() == [10, 0]
    assert sched.inference_timesteps(20) == list(range(19, -1, -1))
    with pytest.raises(ValueError):
        sched.inference_timesteps(0)


def test_normalizer_constants_and_inverse() -> None:
    norm = TrajectoryNormalizer((-1.2, 55.7), (-20.0, 26.0))
    corners = torch.tensor([[-1.2, -20.0], [55.7, 26.0], [27.25, 3.0]])
    torch.testing.assert_close(norm.normalize(corners), torch.tensor([[-1.0, -1.0], [1.0, 1.0], [0.0, 0.0]]))
    pts = torch.randn(10, 2) * 20
    torch.testing.assert_close(norm.denormalize(norm.normalize(pts)), pts, atol=1e-4, rtol=0)
