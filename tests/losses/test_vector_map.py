"""Laplace NLL against torch.distributions, direction-free polyline matching, extreme scales."""

from __future__ import annotations

import pytest
import torch

from superad_losses.inputs import VectorMapPrediction, VectorMapTargets
from superad_losses.vector_map import VectorMapLossWeights, laplace_nll, vector_map_loss


def _loss(points, scale, logits, polylines, labels, mask, **weights):
    """vector_map_loss on plain tensors, in the order of the typed inputs' fields."""
    return vector_map_loss(
        VectorMapPrediction(points, scale, logits),
        VectorMapTargets(polylines, labels, mask),
        VectorMapLossWeights(**weights),
    )


def test_laplace_nll_matches_torch_distributions() -> None:
    gen = torch.Generator().manual_seed(0)
    mu, target = torch.randn(50, generator=gen), torch.randn(50, generator=gen)
    b = torch.rand(50, generator=gen) + 0.05
    ref = -torch.distributions.Laplace(mu, b).log_prob(target)
    torch.testing.assert_close(laplace_nll(mu, b, target, reduction="none"), ref)


def test_scale_to_zero_is_floored_and_finite() -> None:
    mu = torch.zeros(3, requires_grad=True)
    b = torch.tensor([0.0, 1e-30, 1.0], requires_grad=True)
    loss = laplace_nll(mu, b, torch.tensor([1.0, 0.0, 0.5]))
    loss.backward()
    assert torch.isfinite(loss) and torch.isfinite(mu.grad).all() and torch.isfinite(b.grad).all()


def _line(x0: float, y: float, p: int) -> torch.Tensor:
    return torch.stack([torch.linspace(x0, x0 + 10, p), torch.full((p,), y)], -1)


def test_matching_finds_reversed_polylines_and_is_permutation_invariant() -> None:
    p = 5
    gt = torch.stack([_line(0, 0, p), _line(0, 5, p), _line(20, -3, p)])[None]  # (1, 3, P, 2)
    labels = torch.tensor([[0, 1, 0]])
    mask = torch.ones(1, 3, dtype=torch.bool)
    # Predictions: gt[2] reversed, gt[0], a far-away decoy, gt[1]; all with unit scale.
    pred = torch.stack([gt[0, 2].flip(0), gt[0, 0], _line(100, 100, p), gt[0, 1]])[None]
    scale = torch.ones_like(pred)
    logits = torch.zeros(1, 4, 2)
    out = _loss(pred, scale, logits, gt, labels, mask)
    pi, gi, rev = out.matches[0]
    assert gi.tolist() == [0, 1, 2] and pi.tolist() == [1, 3, 0] and rev.tolist() == [False, False, True]
    # Exact matches: NLL per coordinate = log(2 * 1) + 0.
    assert out.nll.item() == pytest.approx(torch.log(torch.tensor(2.0)).item(), abs=1e-6)
    perm = torch.tensor([2, 0, 3, 1])
    shuffled = _loss(pred[:, perm], scale[:, perm], logits[:, perm], gt, labels, mask)
    torch.testing.assert_close(shuffled.total, out.total)
    strict = _loss(pred, scale, logits, gt, labels, mask, allow_reverse=False)
    assert strict.nll.item() > out.nll.item()


def test_class_targets_follow_the_matches() -> None:
    p = 4
    gt = torch.stack([_line(0, 0, p), _line(0, 9, p)])[None]
    labels, mask = torch.tensor([[1, 0]]), torch.ones(1, 2, dtype=torch.bool)
    pred = torch.stack([gt[0, 0], gt[0, 1], _line(50, 50, p)])[None]
    good = torch.tensor([[[-9.0, 9.0], [9.0, -9.0], [-9.0, -9.0]]])
    bad = -good
    lg = _loss(pred, torch.ones_like(pred), good, gt, labels, mask)
    lb = _loss(pred, torch.ones_like(pred), bad, gt, labels, mask, cost_cls=0.0)
    assert lg.cls.item() < 1e-3 < lb.cls.item()


def test_empty_targets_and_bad_shapes() -> None:
    pred = torch.randn(2, 4, 5, 2, requires_grad=True)
    scale = torch.rand(2, 4, 5, 2).requires_grad_()
    logits = torch.randn(2, 4, 2, requires_grad=True)
    out = _loss(
        pred,
        scale,
        logits,
        torch.zeros(2, 3, 5, 2),
        torch.zeros(2, 3, dtype=torch.long),
        torch.zeros(2, 3, dtype=torch.bool),
    )
    out.total.backward()
    assert out.nll.item() == 0.0 and torch.isfinite(out.total)
    with pytest.raises(ValueError, match="target.polylines"):
        _loss(
            pred,
            scale,
            logits,
            torch.zeros(2, 3, 6, 2),
            torch.zeros(2, 3, dtype=torch.long),
            torch.zeros(2, 3, dtype=torch.bool),
        )
    with pytest.raises(ValueError, match="target.labels"):
        _loss(
            pred,
            scale,
            logits,
            torch.zeros(2, 3, 5, 2),
            torch.full((2, 3), 5),
            torch.ones(2, 3, dtype=torch.bool),
        )
