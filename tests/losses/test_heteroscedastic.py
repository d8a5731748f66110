"""L_perc (Eq. 1): CE at sigma = 0, converges to the exact -log E[softmax] (quadrature), trains sigma."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch
import torch.nn.functional as F

from superad_losses.heteroscedastic import mc_perception_loss


def _exact_loss_2class(m0: float, m1: float, s0: float, s1: float, y: int) -> float:
    """-log E[softmax(mu + sigma eps)_y] for 2 classes by Gauss-Hermite quadrature over d = x1 - x0."""
    x, w = np.polynomial.hermite_e.hermegauss(150)
    d = (m1 - m0) + math.sqrt(s0**2 + s1**2) * x
    p1 = float(np.sum(w / (1 + np.exp(-d))) / math.sqrt(2 * math.pi))
    return -math.log(p1 if y == 1 else 1 - p1)


def test_sigma_zero_equals_cross_entropy() -> None:
    gen = torch.Generator().manual_seed(0)
    mu = torch.randn(2, 7, 5, 6, generator=gen) * 4
    target = torch.randint(0, 7, (2, 5, 6), generator=gen)
    got = mc_perception_loss(mu, torch.zeros_like(mu), target, samples=5, generator=gen)
    torch.testing.assert_close(got, F.cross_entropy(mu, target))


@pytest.mark.parametrize(
    "case", [(0.5, -0.5, 1.0, 2.0, 0), (3.0, 0.0, 0.2, 0.1, 1), (-1.0, 2.0, 3.0, 3.0, 0)]
)
def test_mc_estimate_converges_to_quadrature(case: tuple) -> None:
    m0, m1, s0, s1, y = case
    exact = _exact_loss_2class(m0, m1, s0, s1, y)
    mu = torch.tensor([m0, m1], dtype=torch.float64).view(1, 2, 1)
    sigma = torch.tensor([s0, s1], dtype=torch.float64).view(1, 2, 1)
    target = torch.tensor([[y]])
    errs = []
    for t in (10, 200_000):
        got = mc_perception_loss(mu, sigma, target, samples=t, generator=torch.Generator().manual_seed(1))
        errs.append(abs(got.item() - exact))
    assert errs[1] < 5e-3 * max(1.0, exact)
    # Differs from the Jensen upper bound E[-log p] (what averaging CE over samples would give).
    eps = torch.randn(200_000, 2, generator=torch.Generator().manual_seed(2), dtype=torch.float64)
    x = torch.tensor([m0, m1], dtype=torch.float64) + torch.tensor([s0, s1], dtype=torch.float64) * eps
    jensen = -F.log_softmax(x, -1)[:, y].mean().item()
    assert jensen > exact + 1e-3 or s0 + s1 < 0.5


def test_gradients_reach_sigma_with_the_expected_sign() -> None:
    # A confidently wrong pixel: more logit noise raises the chance of the true class, so dL/dsigma < 0.
    mu = torch.tensor([[[4.0], [-4.0]]])
    sigma = torch.full_like(mu, 0.5).requires_grad_()
    mu.requires_grad_()
    loss = mc_perception_loss(
        mu, sigma, torch.tensor([[1]]), samples=256, generator=torch.Generator().manual_seed(0)
    )
    loss.backward()
    assert (sigma.grad < 0).all() and mu.grad.abs().sum() > 0
    # A confidently right pixel: noise only hurts, so dL/dsigma > 0.
    sigma2 = torch.full_like(mu, 0.5).requires_grad_()
    mc_perception_loss(mu.detach(), sigma2, torch.tensor([[0]]), samples=256).backward()
    assert (sigma2.grad > 0).all()


def test_ignore_mask_and_explicit_noise() -> None:
    mu = torch.randn(1, 3, 4)
    sigma = torch.rand(1, 3, 4)
    target = torch.tensor([[0, 1, 2, 1]])
    noise = torch.randn(6, 1, 3, 4, generator=torch.Generator().manual_seed(0))
    per = mc_perception_loss(mu, sigma, target, noise=noise, reduction="none")
    assert per.shape == (1, 4)
    valid = torch.tensor([[True, False, True, False]])
    masked = mc_perception_loss(mu, sigma, target, noise=noise, valid=valid)
    torch.testing.assert_close(masked, per[valid].mean())
    # Same seed -> same loss.
    a = mc_perception_loss(mu, sigma, target, samples=4, generator=torch.Generator().manual_seed(9))
    b = mc_perception_loss(mu, sigma, target, samples=4, generator=torch.Generator().manual_seed(9))
    assert torch.equal(a, b)


def test_extreme_inputs_stay_finite() -> None:
    mu = torch.tensor([[[1e4, -1e4], [-1e4, 1e4], [0.0, 0.0]]], requires_grad=True)  # (1, 3, 2)
    sigma = torch.tensor([[[0.0, 1e-30], [1e3, 0.0], [1e-8, 50.0]]], requires_grad=True)
    target = torch.tensor([[1, 0]])  # confidently wrong on both elements
    loss = mc_perception_loss(mu, sigma, target, samples=8, generator=torch.Generator().manual_seed(0))
    loss.backward()
    assert torch.isfinite(loss) and torch.isfinite(mu.grad).all() and torch.isfinite(sigma.grad).all()
    empty = mc_perception_loss(mu, sigma, target, valid=torch.zeros(1, 2, dtype=torch.bool))
    assert empty.item() == 0.0


def test_bad_inputs() -> None:
    mu = torch.zeros(1, 3, 2)
    with pytest.raises(ValueError, match="sigma shape"):
        mc_perception_loss(mu, torch.zeros(1, 3, 3), torch.zeros(1, 2, dtype=torch.long))
    with pytest.raises(ValueError, match="noise"):
        mc_perception_loss(mu, mu, torch.zeros(1, 2, dtype=torch.long), noise=torch.zeros(4, 1, 3))
    with pytest.raises(ValueError, match="samples"):
        mc_perception_loss(mu, mu, torch.zeros(1, 2, dtype=torch.long), samples=0)
