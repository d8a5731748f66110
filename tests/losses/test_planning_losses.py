"""Planning and lane losses against hand-computed references (superad_losses.planning)."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch

from superad_contracts import BEVGrid
from superad_losses.planning import (
    center_loss,
    cls_loss,
    combined_logits,
    intent_loss,
    matched_lane_follow,
    positive_candidate_index,
    rank_loss,
    traj_loss,
)

GRID = BEVGrid(-16.0, 48.0, -32.0, 32.0, 1.0)  # cpu grid: 64 x 64


def _line_map(col: int) -> torch.Tensor:
    """Distance (metres) to a centerline along column `col` (constant y), i.e. |c - col| per pixel."""
    cols = torch.arange(64, dtype=torch.float32)
    return (cols - col).abs().expand(64, 64).clone()


def _col_centre_y(col: int) -> float:
    return GRID.y_min + col + 0.5


def test_positive_is_the_anchor_nearest_the_expert() -> None:
    anchors = torch.zeros(3, 8, 3)
    anchors[1, :, 1] = 2.0
    anchors[2, :, 1] = -5.0
    expert = torch.zeros(2, 8, 3)
    expert[0, :, 1] = 1.6
    expert[1, :, 1] = -3.0
    assert positive_candidate_index(anchors, expert).tolist() == [1, 2]


def test_combined_logits_are_the_logit_of_the_product() -> None:
    c = torch.tensor([[-3.0, 0.0, 2.5, 8.0]])
    s = torch.tensor([[0.9, 0.5, 0.2, 1.0]])
    z = combined_logits(c, s, safety_weight=2.0)
    torch.testing.assert_close(torch.sigmoid(z), torch.sigmoid(c) * s**2, rtol=1e-5, atol=1e-6)
    torch.testing.assert_close(combined_logits(c, torch.ones_like(c)), c, rtol=1e-4, atol=1e-4)
    assert combined_logits(c) is c


def test_cls_loss_is_focal_with_one_hot_positive() -> None:
    logits = torch.tensor([[1.0, -2.0, 0.5]])
    loss = cls_loss(logits, torch.tensor([2]))
    ref = 0.0
    for k, x in enumerate(logits[0].tolist()):
        p = 1 / (1 + math.exp(-x))
        y = 1.0 if k == 2 else 0.0
        pt = p if y else 1 - p
        ref += (0.25 if y else 0.75) * (1 - pt) ** 2 * -math.log(pt)
    assert float(loss) == pytest.approx(ref / 3, rel=1e-5)
    # A low path score on the positive raises the loss (its combined score is lower).
    assert float(cls_loss(logits, torch.tensor([2]), torch.tensor([[1.0, 1.0, 0.2]]))) > float(loss)


def test_traj_loss_is_l1_on_the_positive_only() -> None:
    traj = torch.zeros(1, 3, 8, 3)
    traj[0, 1] = 1.0
    traj[0, 2] = 100.0
    expert = torch.zeros(1, 8, 3)
    assert float(traj_loss(traj, expert, torch.tensor([1]))) == pytest.approx(1.0)
    assert float(traj_loss(traj, expert, torch.tensor([0]))) == pytest.approx(0.0)


def test_rank_loss_orders_candidates_by_distance() -> None:
    expert = torch.zeros(1, 8, 3)
    traj = torch.zeros(1, 3, 8, 3)
    traj[0, 1, :, 1] = 3.0
    traj[0, 2, :, 1] = 6.0  # distances 0, 3, 6: order 0 > 1 > 2
    right = torch.tensor([[4.0, 0.0, -4.0]])
    wrong = -right
    l_right, l_wrong = rank_loss(right, traj, expert), rank_loss(wrong, traj, expert)
    sp = lambda v: math.log1p(math.exp(v))  # noqa: E731
    assert float(l_right) == pytest.approx((sp(-4) + sp(-8) + sp(-4)) / 3, rel=1e-5)
    assert float(l_wrong) == pytest.approx((sp(4) + sp(8) + sp(4)) / 3, rel=1e-5)
    # Pairs closer than the margin do not count: with a 4 m margin only (0, 2) remains.
    assert float(rank_loss(right, traj, expert, margin_m=4.0)) == pytest.approx(sp(-8), rel=1e-5)


def test_intent_loss_zero_when_masks_agree_after_nearest_matching() -> None:
    expert = torch.zeros(1, 8, 3)
    expert[0, :, 0] = torch.arange(1, 9) * 2.0
    follow = torch.tensor([[True, True, True, True, False, False, False, True]])
    perm = torch.tensor([7, 6, 5, 4, 3, 2, 1, 0])
    pred = expert[:, perm, :2] + 0.1  # the same poses, listed backwards
    agree = torch.where(follow[:, perm], 20.0, -20.0)
    assert float(intent_loss(pred, agree, expert[..., :2], follow)) < 1e-6
    # Index-wise pairing would be wrong here: the unpermuted logits disagree at 6 poses.
    naive = torch.where(follow, 20.0, -20.0)
    assert float(intent_loss(pred, naive, expert[..., :2], follow)) == pytest.approx(6 / 8, abs=1e-6)
    assert matched_lane_follow(pred, expert[..., :2], follow).tolist() == follow[:, perm].float().tolist()


def test_center_loss_zero_on_line_grows_with_distance_and_points_toward_it() -> None:
    col = 36
    maps = _line_map(col)[None]
    y0 = _col_centre_y(col)
    expert = torch.zeros(1, 8, 3)
    expert[0, :, 0] = torch.arange(1, 9) * 2.0
    expert[0, :, 1] = y0
    follow = torch.ones(1, 8, dtype=torch.bool)
    values = []
    for offset in (0.0, 0.5, 1.0, 2.0, 3.5):
        pred = expert[..., :2].clone()
        pred[..., 1] += offset
        values.append(float(center_loss(pred, expert[..., :2], follow, maps, GRID)))
    assert values[0] == pytest.approx(0.0, abs=1e-6)
    np.testing.assert_allclose(values, [0.0, 0.5, 1.0, 2.0, 3.5], atol=1e-5)
    for offset in (-2.3, 1.7):
        pred = expert[..., :2].clone()
        pred[..., 1] += offset
        pred.requires_grad_(True)
        center_loss(pred, expert[..., :2], follow, maps, GRID).backward()
        step = -pred.grad[0, :, 1]
        assert (torch.sign(step) == -math.copysign(1.0, offset)).all()
        assert pred.grad[0, :, 0].abs().max() < 1e-6


def test_center_loss_respects_the_follow_mask_and_missing_centerlines() -> None:
    maps = torch.stack([_line_map(36), torch.full((64, 64), float("nan"))])
    expert = torch.zeros(2, 8, 3)
    expert[:, :, 0] = torch.arange(1, 9) * 2.0
    pred = expert[..., :2].clone()
    pred[..., 1] = _col_centre_y(36) + 2.0
    expert_xy = pred.clone()
    follow = torch.zeros(2, 8, dtype=torch.bool)
    follow[0, :4] = True
    follow[1] = True  # no centerline in sample 1: skipped, not NaN
    loss = center_loss(pred, expert_xy, follow, maps, GRID)
    assert float(loss) == pytest.approx(2.0, abs=1e-5)
    none = center_loss(pred, expert_xy, torch.zeros_like(follow), maps, GRID)
    assert float(none) == 0.0
    partly = maps.clone()
    partly[0, 0, 0] = float("nan")
    with pytest.raises(ValueError, match="partly"):
        center_loss(pred, expert_xy, follow, partly, GRID)


def test_shape_errors_name_the_argument() -> None:
    with pytest.raises(ValueError, match="trajectories"):
        traj_loss(torch.zeros(1, 8, 3), torch.zeros(1, 8, 3), torch.tensor([0]))
    with pytest.raises(ValueError, match="lane_follow"):
        intent_loss(
            torch.zeros(1, 8, 2), torch.zeros(1, 8), torch.zeros(1, 8, 2), torch.zeros(1, 7, dtype=torch.bool)
        )
    with pytest.raises(ValueError, match="distance_maps"):
        center_loss(
            torch.zeros(1, 8, 2),
            torch.zeros(1, 8, 2),
            torch.zeros(1, 8, dtype=torch.bool),
            torch.zeros(64, 64),
            GRID,
        )


def test_soft_traj_loss_is_the_anchor_softmax_weighted_l1() -> None:
    """Three candidates whose anchors sit 0, 2 and 4 m from the expert: weights e^0, e^-1, e^-2 (tau 2)."""
    from superad_losses.planning import soft_traj_loss

    expert = torch.zeros(1, 8, 3)
    anchors = torch.zeros(3, 8, 3)
    anchors[1, :, 1], anchors[2, :, 1] = 2.0, 4.0
    candidates = torch.zeros(1, 3, 8, 3)
    candidates[0, 0, :, 0], candidates[0, 1, :, 0], candidates[0, 2, :, 0] = 3.0, 6.0, 9.0
    w = torch.tensor([1.0, math.exp(-1.0), math.exp(-2.0)])
    w = w / w.sum()
    l1 = torch.tensor([3.0, 6.0, 9.0]) / 3  # mean over (8, 3): only x is off
    expected = float((w * l1).sum())
    assert float(soft_traj_loss(candidates, expert, anchors, 2.0)) == pytest.approx(expected, rel=1e-6)
    with pytest.raises(ValueError, match="temperature"):
        soft_traj_loss(candidates, expert, anchors, 0.0)
