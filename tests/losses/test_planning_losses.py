"""Planning and lane losses against hand-computed references (superad_losses.planning)."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch

from superad_losses.planning import (
    center_loss,
    cls_loss,
    combined_logits,
    intent_loss,
    matched_lane_follow,
    positive_candidate_index,
    rank_loss,
    segment_distance,
    traj_loss,
)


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


def _segments(*polylines: np.ndarray) -> tuple[torch.Tensor, torch.Tensor]:
    """(1, S, 2, 2) segments of the polylines, padded with 3 zero rows, and their (1, S) mask."""
    segs = [np.stack([p[:-1], p[1:]], axis=1) for p in polylines]
    real = np.concatenate(segs) if segs else np.zeros((0, 2, 2))
    out = np.concatenate([real, np.zeros((3, 2, 2))])
    mask = np.arange(len(out)) < len(real)
    return torch.tensor(out[None], dtype=torch.float32), torch.tensor(mask[None])


#: A hand-built centerline: straight along x at y = 1.5, then a bend to the left (a lane change shape).
BEND = np.array([[-10.0, 1.5], [10.0, 1.5], [20.0, 4.0], [30.0, 5.0]])


def test_segment_distance_equals_shapely_on_a_hand_built_centerline() -> None:
    shapely = pytest.importorskip("shapely.geometry")
    segs, mask = _segments(BEND, np.array([[0.0, -6.0], [25.0, -6.0]]))
    pts = torch.tensor(
        np.random.default_rng(0).uniform([-15, -12], [40, 12], (1, 300, 2)), dtype=torch.float32
    )
    got = segment_distance(pts, segs, mask)[0].numpy()
    lines = shapely.MultiLineString([BEND.tolist(), [[0.0, -6.0], [25.0, -6.0]]])
    want = np.array([lines.distance(shapely.Point(*p)) for p in pts[0].tolist()])
    np.testing.assert_allclose(got, want, atol=1e-4)


def test_center_loss_over_candidates_equals_a_brute_force_mean() -> None:
    """Two candidates (B=1, K=2, T=8) against BEND: L_center is the mean over every (k, t) whose nearest
    expert pose follows its lane of the point-to-polyline distance, computed here with a Python loop."""
    shapely = pytest.importorskip("shapely.geometry")
    segs, mask = _segments(BEND)
    expert = torch.zeros(1, 8, 2)
    expert[0, :, 0] = torch.arange(1, 9) * 3.0
    expert[0, :, 1] = 1.5
    follow = torch.tensor([[True] * 5 + [False] * 3])  # the expert leaves the lane after 15 m
    pred = torch.zeros(1, 2, 8, 2)
    pred[0, 0, :, 0] = torch.arange(1, 9) * 3.0
    pred[0, 0, :, 1] = 2.5  # 1 m left of the line
    pred[0, 1, :, 0] = torch.arange(1, 9) * 2.0
    pred[0, 1, :, 1] = torch.linspace(-1.0, 3.0, 8)
    line = shapely.LineString(BEND.tolist())
    total, count = 0.0, 0
    for k in range(2):
        for t in range(8):
            p = pred[0, k, t].numpy()
            nearest = int(np.argmin(np.linalg.norm(expert[0].numpy() - p, axis=1)))
            if follow[0, nearest]:
                total += line.distance(shapely.Point(*p))
                count += 1
    loss = center_loss(pred, expert, follow, segs, mask)
    assert float(loss) == pytest.approx(total / count, abs=1e-5)
    pred.requires_grad_(True)
    center_loss(pred, expert, follow, segs, mask).backward()
    # On the straight part the gradient points straight at the line (-y for candidate 0, 1 m to the left).
    assert (pred.grad[0, 0, :3, 1] > 0).all() and pred.grad[0, 0, :3, 0].abs().max() < 1e-6
    assert pred.grad[0, 0, 6:].abs().max() == 0  # poses matched to expert poses that leave the lane


def test_center_loss_skips_samples_without_centerlines_and_non_following_poses() -> None:
    segs, mask = _segments(BEND)
    segs, mask = torch.cat([segs, torch.zeros_like(segs)]), torch.cat([mask, torch.zeros_like(mask)])
    expert = torch.zeros(2, 8, 2)
    expert[:, :, 0] = torch.arange(1, 9) * 1.0
    pred = expert.clone()
    pred[..., 1] = 3.5  # 2 m from the straight part
    follow = torch.ones(2, 8, dtype=torch.bool)  # sample 1 has no centerline: skipped, not inf / NaN
    assert float(center_loss(pred, expert, follow, segs, mask)) == pytest.approx(2.0, abs=1e-5)
    assert float(center_loss(pred, expert, torch.zeros_like(follow), segs, mask)) == 0.0


def test_intent_loss_over_candidates_matches_each_pose_to_its_nearest_expert_pose() -> None:
    expert = torch.zeros(1, 8, 2)
    expert[0, :, 0] = torch.arange(1, 9) * 2.0
    follow = torch.tensor([[True] * 4 + [False] * 4])
    pred = expert[:, None].repeat(1, 2, 1, 1)
    pred[0, 1] = expert[0, 0]  # candidate 1 stays at the first expert pose: every match says "follow"
    logits = torch.full((1, 2, 8), 20.0)  # M_pred = 1 everywhere
    # candidate 0 is wrong at its 4 non-following poses, candidate 1 never: 4 / 16.
    assert float(intent_loss(pred, logits, expert, follow)) == pytest.approx(4 / 16, abs=1e-6)


def test_shape_errors_name_the_argument() -> None:
    with pytest.raises(ValueError, match="trajectories"):
        traj_loss(torch.zeros(1, 8, 3), torch.zeros(1, 8, 3), torch.tensor([0]))
    with pytest.raises(ValueError, match="lane_follow"):
        intent_loss(
            torch.zeros(1, 8, 2), torch.zeros(1, 8), torch.zeros(1, 8, 2), torch.zeros(1, 7, dtype=torch.bool)
        )
    with pytest.raises(ValueError, match="segments"):
        center_loss(
            torch.zeros(1, 8, 2),
            torch.zeros(1, 8, 2),
            torch.zeros(1, 8, dtype=torch.bool),
            torch.zeros(1, 5, 2),
            torch.zeros(1, 5, dtype=torch.bool),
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
