"""Soft Dice: zero for a perfect prediction, one for a disjoint one, a hand value in between."""

from __future__ import annotations

import pytest
import torch
import torch.nn.functional as F

from superad_losses.dice import dice_loss, dice_loss_from_probs


def test_perfect_prediction_scores_zero() -> None:
    target = torch.randint(0, 7, (2, 8, 8), generator=torch.Generator().manual_seed(0))
    probs = F.one_hot(target, 7).movedim(-1, 1).float()
    assert dice_loss_from_probs(probs, target).item() == pytest.approx(0.0, abs=1e-7)
    # Huge logits are the same prediction through softmax.
    assert dice_loss(probs * 1e4, target).item() == pytest.approx(0.0, abs=1e-6)


def test_disjoint_prediction_and_hand_value() -> None:
    target = torch.tensor([[0, 0, 1, 1]])
    wrong = F.one_hot(1 - target, 2).movedim(-1, 1).float()
    # Each class: inter 0, |P| + |Y| = 4, smooth 1e-6 -> per-class ~1.
    assert dice_loss_from_probs(wrong, target, smooth=1e-6).item() == pytest.approx(1.0, abs=1e-6)
    half = torch.full((1, 2, 4), 0.5)
    # Per class: inter 1, |P| = 2, |Y| = 2 -> 1 - (2 + 1) / (4 + 1) = 0.4.
    assert dice_loss_from_probs(half, target).item() == pytest.approx(0.4)


def test_mask_weights_and_errors() -> None:
    target = torch.tensor([[0, 1]])
    probs = torch.tensor([[[1.0, 1.0], [0.0, 0.0]]])  # right on pixel 0, wrong on pixel 1
    valid = torch.tensor([[True, False]])
    assert dice_loss_from_probs(probs, target, valid=valid).item() == pytest.approx(0.0, abs=1e-7)
    w = dice_loss_from_probs(probs, target, class_weights=torch.tensor([0.0, 1.0]))
    assert w.item() == pytest.approx(1 - 1 / 2)  # class 1: inter 0, |P| 0, |Y| 1 -> 1 - 1/2
    with pytest.raises(ValueError, match="target shape"):
        dice_loss(torch.zeros(1, 2, 3), torch.zeros(1, 4, dtype=torch.long))
    with pytest.raises(ValueError, match="class_weights"):
        dice_loss(torch.zeros(1, 2, 3), torch.zeros(1, 3, dtype=torch.long), class_weights=torch.ones(3))


def test_gradient_is_finite_for_extreme_logits_and_empty_masks() -> None:
    logits = (torch.randn(1, 7, 4, 4) * 1e5).requires_grad_()
    target = torch.zeros(1, 4, 4, dtype=torch.long)
    loss = dice_loss(logits, target, valid=torch.zeros(1, 4, 4, dtype=torch.bool))
    loss.backward()
    assert loss.item() == 0.0 and torch.isfinite(logits.grad).all()
