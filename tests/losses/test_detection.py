"""Hungarian detection loss: optimal matching (vs brute force), permutation invariance, empty targets."""

from __future__ import annotations

import itertools
import math

import pytest
import torch

from superad_losses.detection import box_l1, detection_loss, wrap_angle
from superad_losses.matching import hungarian_match


def _random_boxes(n: int, gen: torch.Generator) -> torch.Tensor:
    xy = torch.rand(n, 2, generator=gen) * 40 - 10
    heading = torch.rand(n, 1, generator=gen) * 2 * math.pi - math.pi
    size = torch.rand(n, 2, generator=gen) * 4 + 0.5
    return torch.cat([xy, heading, size], -1)


def test_hungarian_is_optimal_against_brute_force() -> None:
    gen = torch.Generator().manual_seed(0)
    for _ in range(5):
        cost = torch.rand(6, 4, generator=gen)
        pi, gi = hungarian_match(cost)
        best = min(
            sum(cost[p, g].item() for p, g in zip(perm, range(4)))
            for perm in itertools.permutations(range(6), 4)
        )
        assert cost[pi, gi].sum().item() == pytest.approx(best)
        assert gi.tolist() == sorted(gi.tolist())


def test_hungarian_rejects_nan_and_handles_empty() -> None:
    with pytest.raises(ValueError, match="NaN"):
        hungarian_match(torch.tensor([[float("nan")]]))
    pi, gi = hungarian_match(torch.zeros(5, 0))
    assert pi.numel() == 0 and gi.numel() == 0


def test_loss_is_invariant_to_permuting_predictions() -> None:
    gen = torch.Generator().manual_seed(1)
    b, q, g = 2, 30, 30
    pred = _random_boxes(b * q, gen).view(b, q, 5)
    logits = torch.randn(b, q, generator=gen)
    gt = _random_boxes(b * g, gen).view(b, g, 5)
    mask = torch.zeros(b, g, dtype=torch.bool)
    mask[0, :7], mask[1, :2] = True, True
    base = detection_loss(pred, logits, gt, mask)
    perm = torch.randperm(q, generator=gen)
    shuffled = detection_loss(pred[:, perm], logits[:, perm], gt, mask)
    torch.testing.assert_close(shuffled.total, base.total)
    torch.testing.assert_close(shuffled.box, base.box)
    # The matching moves with the predictions.
    for (p0, g0), (p1, g1) in zip(base.matches, shuffled.matches):
        assert torch.equal(g0, g1) and torch.equal(perm[p1], p0)


def test_perfect_predictions_have_zero_box_loss_and_low_cls_loss() -> None:
    gen = torch.Generator().manual_seed(2)
    gt = _random_boxes(30, gen).view(1, 30, 5)
    mask = torch.zeros(1, 30, dtype=torch.bool)
    mask[0, :4] = True
    pred = torch.cat([gt[:, [3, 1, 0, 2]], _random_boxes(26, gen).view(1, 26, 5) + 100], 1)
    logits = torch.full((1, 30), -20.0)
    logits[0, :4] = 20.0
    out = detection_loss(pred, logits, gt, mask)
    assert out.box.item() == pytest.approx(0.0, abs=1e-6)
    assert out.cls.item() < 1e-6
    assert sorted(out.matches[0][0].tolist()) == [0, 1, 2, 3]


def test_heading_is_compared_on_the_circle() -> None:
    a = torch.tensor([0.0, 0.0, math.pi - 0.01, 4.0, 2.0])
    b = torch.tensor([0.0, 0.0, -math.pi + 0.01, 4.0, 2.0])
    assert box_l1(a, b).item() == pytest.approx(0.02 / 5, abs=1e-6)
    assert wrap_angle(torch.tensor(3 * math.pi)).abs().item() == pytest.approx(math.pi)


def test_empty_targets_and_extreme_logits_are_finite() -> None:
    pred = _random_boxes(30, torch.Generator().manual_seed(3)).view(1, 30, 5).requires_grad_()
    logits = (torch.randn(1, 30) * 1e4).requires_grad_()
    gt = torch.zeros(1, 30, 5)
    mask = torch.zeros(1, 30, dtype=torch.bool)
    for gamma in (None, 2.0):
        out = detection_loss(pred, logits, gt, mask, focal_gamma=gamma)
        out.total.backward()
        assert torch.isfinite(out.total) and out.box.item() == 0.0
        assert torch.isfinite(logits.grad).all()


def test_bad_shapes_are_named() -> None:
    with pytest.raises(ValueError, match="pred_boxes"):
        detection_loss(
            torch.zeros(1, 30, 4), torch.zeros(1, 30), torch.zeros(1, 30, 5), torch.zeros(1, 30).bool()
        )
    with pytest.raises(ValueError, match="gt_mask"):
        detection_loss(torch.zeros(1, 30, 5), torch.zeros(1, 30), torch.zeros(1, 30, 5), torch.zeros(1, 30))
