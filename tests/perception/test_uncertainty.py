"""The S_safe read-out (Eq. 2-4): closed-form properties, MC vs quadrature, point queries vs full maps."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch

from superad_contracts import BEVGrid
from superad_perception.grid import cell_centers
from superad_perception.uncertainty import (
    drivable_prob_at,
    expected_probs,
    group_entropy,
    make_score_fn,
    positive_prob,
    safe_score,
    safe_score_at,
    uncertainty_maps,
)

GRID = BEVGrid(-16.0, 48.0, -32.0, 32.0, 2.0)


def _gauss_hermite_p1(m0: float, m1: float, s0: float, s1: float, nodes: int = 120) -> float:
    """E[softmax(mu + sigma eps)_1] for 2 classes: E[sigmoid(d)], d ~ N(m1 - m0, s0^2 + s1^2)."""
    x, w = np.polynomial.hermite_e.hermegauss(nodes)  # weight exp(-x^2 / 2)
    d = (m1 - m0) + math.sqrt(s0**2 + s1**2) * x
    return float(np.sum(w / (1 + np.exp(-d))) / math.sqrt(2 * math.pi))


def test_entropy_and_safe_score_closed_forms() -> None:
    p = torch.tensor([0.0, 1.0, 0.5, 0.25])
    h = group_entropy(p)
    expected_h = torch.tensor([0.0, 0.0, 1.0, -(0.25 * math.log2(0.25) + 0.75 * math.log2(0.75))])
    torch.testing.assert_close(h, expected_h, atol=1e-6, rtol=0)
    # S_safe = p_pos where H = 0, and 0.5 where p_pos = 0.5 (H = 1).
    s = safe_score(p)
    assert s[0].item() == pytest.approx(0.0, abs=1e-9) and s[1].item() == pytest.approx(1.0, abs=1e-9)
    assert s[2].item() == pytest.approx(0.5)
    torch.testing.assert_close(safe_score(p, torch.zeros(4)), p)


def test_safe_score_monotone_in_p_pos_at_fixed_entropy() -> None:
    p = torch.linspace(0, 1, 101)
    for h in (0.0, 0.3, 0.7, 0.99):
        s = safe_score(p, torch.full_like(p, h))
        assert (s.diff() > 0).all()
        assert s.min() >= 0 and s.max() <= 1


@pytest.mark.parametrize(
    "mu, sigma", [((0.3, -0.4), (0.8, 1.5)), ((2.0, 0.0), (0.1, 3.0)), ((-1.0, 1.0), (2.0, 2.0))]
)
def test_mc_expected_probs_converge_to_quadrature(
    mu: tuple[float, float], sigma: tuple[float, float]
) -> None:
    m = torch.tensor(mu).view(1, 2, 1, 1)
    s = torch.tensor(sigma).view(1, 2, 1, 1)
    exact = _gauss_hermite_p1(mu[0], mu[1], sigma[0], sigma[1])
    errors = []
    for t in (100, 100_000):
        gen = torch.Generator().manual_seed(3)
        p = expected_probs(m.double(), s.double(), samples=t, generator=gen)[0, 1, 0, 0].item()
        errors.append(abs(p - exact))
    assert errors[1] < 3e-3  # ~5 standard errors at T = 1e5
    assert errors[1] < errors[0] + 1e-3


def test_deterministic_mode_is_softmax_and_needs_no_noise() -> None:
    mu = torch.randn(2, 7, 4, 4)
    torch.testing.assert_close(expected_probs(mu, None), torch.softmax(mu, 1))
    torch.testing.assert_close(expected_probs(mu, torch.zeros_like(mu), samples=3), torch.softmax(mu, 1))


def test_positive_prob_sums_the_drivable_classes() -> None:
    p = torch.softmax(torch.randn(2, 7, 3, 3), 1)
    torch.testing.assert_close(positive_prob(p, (1, 3)), p[:, 1] + p[:, 3])
    with pytest.raises(ValueError, match="drivable"):
        positive_prob(p, (1, 7))


def test_seeded_read_out_is_reproducible_and_seed_dependent() -> None:
    mu, sigma = torch.randn(1, 7, 8, 8), torch.rand(1, 7, 8, 8) * 2
    a = uncertainty_maps(mu, sigma, 8, torch.Generator().manual_seed(1))
    b = uncertainty_maps(mu, sigma, 8, torch.Generator().manual_seed(1))
    c = uncertainty_maps(mu, sigma, 8, torch.Generator().manual_seed(2))
    assert torch.equal(a.s_safe, b.s_safe) and not torch.equal(a.s_safe, c.s_safe)


def test_point_queries_at_cell_centres_match_the_full_map() -> None:
    gen = torch.Generator().manual_seed(0)
    mu = torch.randn(2, 7, GRID.height, GRID.width, generator=gen) * 3
    sigma = torch.rand(2, 7, GRID.height, GRID.width, generator=gen)
    centers = cell_centers(GRID)  # (H, W, 2)
    rows, cols = torch.tensor([0, 5, 31, 17]), torch.tensor([0, 9, 31, 2])
    pts = centers[rows, cols][None].expand(2, -1, -1)
    full_det = uncertainty_maps(mu, None)
    torch.testing.assert_close(drivable_prob_at(mu, pts, GRID), full_det.p_pos[:, rows, cols])
    torch.testing.assert_close(safe_score_at(mu, None, pts, GRID), full_det.s_safe[:, rows, cols])
    # With noise, the same noise draws per point give the same values as the full map at those pixels.
    t = 64
    s_pts = safe_score_at(mu, sigma, pts, GRID, samples=t, generator=torch.Generator().manual_seed(5))
    s_ref = _reference_safe_at_pixels(mu[:, :, rows, cols], sigma[:, :, rows, cols], t, seed=5)
    torch.testing.assert_close(s_pts, s_ref)


def _reference_safe_at_pixels(mu_k: torch.Tensor, sigma_k: torch.Tensor, t: int, seed: int) -> torch.Tensor:
    """Eq. 2-4 written out directly on (B, K, M) logits with the same (T, B, M, K) noise layout."""
    mu_m, sigma_m = mu_k.transpose(1, 2), sigma_k.transpose(1, 2)  # (B, M, K)
    eps = torch.randn((t, *mu_m.shape), generator=torch.Generator().manual_seed(seed))
    p_bar = torch.softmax(mu_m + sigma_m * eps, dim=-1).mean(0)
    p = p_bar[..., 1] + p_bar[..., 3]
    pc = p.clamp(1e-12, 1 - 1e-12)
    h = -(pc * torch.log2(pc) + (1 - pc) * torch.log2(1 - pc))
    return p * (1 - h) + 0.5 * h


def test_bilinear_point_query_interpolates_between_centres() -> None:
    # mu linear in x: the bilinear sample at a midpoint is the mean of the neighbouring centres.
    mu = torch.zeros(1, 7, GRID.height, GRID.width)
    mu[:, 1] = torch.arange(GRID.height, dtype=torch.float32)[:, None]
    c0 = cell_centers(GRID)[4, 4]
    mid = (c0 + torch.tensor([1.0, 0.0]))[None, None]  # halfway to row 5
    p_mid = drivable_prob_at(mu, mid, GRID)
    expected = positive_prob(
        torch.softmax(torch.tensor([0, 4.5, 0, 0, 0, 0, 0.0]), 0)[None, :, None], class_dim=1
    )
    torch.testing.assert_close(p_mid, expected.view(1, 1))


def test_points_outside_the_grid_read_the_outside_value() -> None:
    mu = torch.full((1, 7, GRID.height, GRID.width), -5.0)
    mu[:, 1] = 10.0  # everything inside is confidently drivable
    pts = torch.tensor([[[0.0, 0.0], [100.0, 0.0], [0.0, -40.0], [47.9, 31.9]]])
    s = safe_score_at(mu, None, pts, GRID)
    assert s[0, 0].item() > 0.99 and s[0, 3].item() > 0.99
    assert s[0, 1].item() == 0.5 and s[0, 2].item() == 0.5
    assert drivable_prob_at(mu, pts, GRID, outside=0.0)[0, 1].item() == 0.0


def test_score_fn_is_reproducible_and_in_unit_interval() -> None:
    mu, sigma = torch.randn(2, 7, GRID.height, GRID.width), torch.rand(2, 7, GRID.height, GRID.width)
    fn = make_score_fn(mu, sigma, GRID, samples=6, seed=11)
    pts = torch.rand(2, 50, 2) * 60 - torch.tensor([10.0, 30.0])
    a, b = fn(pts), fn(pts)
    assert a.shape == (2, 50) and torch.equal(a, b)
    assert (a >= 0).all() and (a <= 1).all()
    det = make_score_fn(mu, None, GRID, mode="drivable")(pts)
    torch.testing.assert_close(det, drivable_prob_at(mu, pts, GRID))
    with pytest.raises(ValueError, match="mode"):
        make_score_fn(mu, sigma, GRID, mode="bogus")


def test_read_out_rejects_bad_inputs() -> None:
    mu = torch.zeros(1, 7, GRID.height, GRID.width)
    with pytest.raises(ValueError, match="points_xy"):
        safe_score_at(mu, None, torch.zeros(1, 5, 3), GRID)
    with pytest.raises(ValueError, match="grid"):
        drivable_prob_at(torch.zeros(1, 7, 8, 8), torch.zeros(1, 5, 2), GRID)
    with pytest.raises(ValueError, match="non-negative"):
        expected_probs(mu, -torch.ones_like(mu))
    with pytest.raises(ValueError, match="samples"):
        expected_probs(mu, torch.ones_like(mu), samples=0)


def test_gradients_reach_mu_and_sigma_through_the_read_out() -> None:
    mu = torch.randn(1, 7, GRID.height, GRID.width, requires_grad=True)
    sigma = (torch.rand(1, 7, GRID.height, GRID.width) + 0.1).requires_grad_()
    pts = torch.tensor([[[5.0, 3.0], [20.0, -7.0]]])
    safe_score_at(
        mu, sigma, pts, GRID, samples=16, generator=torch.Generator().manual_seed(0)
    ).sum().backward()
    assert mu.grad.abs().sum() > 0 and sigma.grad.abs().sum() > 0


def test_entropy_is_finite_with_finite_gradients_at_the_end_points() -> None:
    p = torch.tensor([0.0, 1e-30, 0.5, 1.0 - 1e-7, 1.0], requires_grad=True)
    h = group_entropy(p)
    h.sum().backward()
    assert torch.isfinite(h).all() and torch.isfinite(p.grad).all()
    assert h[0].item() == 0.0 and h[-1].item() == 0.0
