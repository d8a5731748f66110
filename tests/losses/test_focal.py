"""Focal losses: reduce to cross-entropy at gamma = 0, down-weight easy examples, stay finite."""

from __future__ import annotations

import math

import pytest
import torch
import torch.nn.functional as F

from superad_losses.focal import sigmoid_focal_loss, softmax_focal_loss


def test_softmax_focal_gamma0_no_alpha_is_cross_entropy() -> None:
    g = torch.Generator().manual_seed(0)
    logits = torch.randn(3, 7, 6, 5, generator=g) * 3
    target = torch.randint(0, 7, (3, 6, 5), generator=g)
    got = softmax_focal_loss(logits, target, gamma=0.0, alpha=None)
    torch.testing.assert_close(got, F.cross_entropy(logits, target))


def test_sigmoid_focal_gamma0_no_alpha_is_bce() -> None:
    g = torch.Generator().manual_seed(1)
    logits = torch.randn(50, generator=g) * 4
    targets = (torch.rand(50, generator=g) > 0.5).float()
    got = sigmoid_focal_loss(logits, targets, gamma=0.0, alpha=None)
    torch.testing.assert_close(got, F.binary_cross_entropy_with_logits(logits, targets))


def test_sigmoid_focal_matches_hand_formula() -> None:
    # p = sigmoid(0.5), positive target: -alpha (1 - p)^2 log p.
    p = 1 / (1 + math.exp(-0.5))
    expected = -0.25 * (1 - p) ** 2 * math.log(p)
    got = sigmoid_focal_loss(torch.tensor([0.5]), torch.tensor([1.0]), gamma=2.0, alpha=0.25)
    assert got.item() == pytest.approx(expected, rel=1e-6)


def test_focal_downweights_easy_examples_relative_to_ce() -> None:
    easy, hard = torch.tensor([[4.0, -4.0]]), torch.tensor([[0.1, 0.0]])
    target = torch.tensor([0])
    ratio_easy = softmax_focal_loss(easy, target) / F.cross_entropy(easy, target)
    ratio_hard = softmax_focal_loss(hard, target) / F.cross_entropy(hard, target)
    assert ratio_easy < 1e-3 < ratio_hard


def test_softmax_focal_alpha_and_mask() -> None:
    logits = torch.zeros(1, 2, 2)  # two elements, each p_y = 0.5
    target = torch.tensor([[0, 1]])
    alpha = torch.tensor([1.0, 3.0])
    valid = torch.tensor([[True, False]])
    got = softmax_focal_loss(logits, target, gamma=0.0, alpha=alpha, valid=valid)
    assert got.item() == pytest.approx(math.log(2))  # only class-0 element counts, weight 1
    none = softmax_focal_loss(logits, target, gamma=0.0, alpha=alpha, reduction="none")
    torch.testing.assert_close(none, torch.tensor([[math.log(2), 3 * math.log(2)]]))


def test_extreme_and_empty_inputs_are_finite_with_gradients() -> None:
    logits = torch.tensor([[[1e6], [-1e6], [0.0]]], requires_grad=True)  # (1, 3, 1)
    target = torch.tensor([[1]])
    loss = softmax_focal_loss(logits, target)
    loss.backward()
    assert torch.isfinite(loss) and torch.isfinite(logits.grad).all()
    empty = softmax_focal_loss(
        torch.randn(2, 7, 3, 3),
        torch.zeros(2, 3, 3, dtype=torch.long),
        valid=torch.zeros(2, 3, 3, dtype=torch.bool),
    )
    assert empty.item() == 0.0
    x = torch.tensor([1e4, -1e4], requires_grad=True)
    s = sigmoid_focal_loss(x, torch.tensor([0.0, 1.0]))
    s.backward()
    assert torch.isfinite(s) and torch.isfinite(x.grad).all()


def test_bad_inputs_raise_clear_errors() -> None:
    with pytest.raises(ValueError, match="target shape"):
        softmax_focal_loss(torch.zeros(2, 3, 4), torch.zeros(2, 5, dtype=torch.long))
    with pytest.raises(ValueError, match=r"\[0, 3\)"):
        softmax_focal_loss(torch.zeros(1, 3, 2), torch.tensor([[0, 3]]))
    with pytest.raises(TypeError, match="integer"):
        softmax_focal_loss(torch.zeros(1, 3, 2), torch.zeros(1, 2))
    with pytest.raises(ValueError, match="alpha"):
        sigmoid_focal_loss(torch.zeros(2), torch.zeros(2), alpha=1.5)
    with pytest.raises(ValueError, match="logits"):
        sigmoid_focal_loss(torch.zeros(2), torch.zeros(3))
