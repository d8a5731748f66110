"""Metrics against brute-force references: IoU by hand, ECE per bin, AUROC by pair counting."""

from __future__ import annotations

import itertools
import math

import pytest
import torch

from superad_perception.metrics import (
    auroc,
    confusion_matrix,
    expected_calibration_error,
    group_iou_from_confusion,
    iou_from_confusion,
    is_drivable,
    per_class_iou,
    uncertainty_error_auroc,
)


def test_per_class_iou_hand_built() -> None:
    target = torch.tensor([[0, 0, 1, 1], [2, 2, 1, 0]])
    pred = torch.tensor([[0, 1, 1, 1], [2, 0, 1, 0]])
    iou = per_class_iou(pred, target, num_classes=4)
    # class 0: tp 2 (0,0),(1,3); fp 1 (1,1); fn 1 (0,1) -> 2/4. class 1: tp 3, fp 1 -> 3/4. class 2: 1/2.
    assert iou[:3].tolist() == pytest.approx([0.5, 0.75, 0.5])
    assert math.isnan(iou[3].item())  # absent from both


def test_iou_respects_the_valid_mask_and_checks_ranges() -> None:
    target = torch.tensor([0, 1, 1])
    pred = torch.tensor([1, 1, 1])
    valid = torch.tensor([False, True, True])
    assert per_class_iou(pred, target, 2, valid)[1].item() == 1.0
    with pytest.raises(ValueError, match="classes"):
        per_class_iou(torch.tensor([5]), torch.tensor([0]), 2)


def test_ece_matches_a_per_bin_hand_computation() -> None:
    p = torch.tensor([0.05, 0.05, 0.95, 0.95, 0.55, 0.55, 0.55, 0.55])
    y = torch.tensor([0, 1, 1, 1, 1, 0, 0, 0]).bool()
    res = expected_calibration_error(p, y, n_bins=10)
    # bins: [0, .1): conf .05 freq .5; [.9, 1]: conf .95 freq 1; [.5, .6): conf .55 freq .25.
    expected = (2 * abs(0.05 - 0.5) + 2 * abs(0.95 - 1.0) + 4 * abs(0.55 - 0.25)) / 8
    assert res.ece == pytest.approx(expected)
    assert res.bin_count[0] == 2 and res.bin_count[5] == 4 and res.bin_count[9] == 2
    assert math.isnan(res.bin_confidence[1])


def test_ece_is_zero_for_a_calibrated_predictor() -> None:
    # Per bin, the predicted probability equals the observed frequency exactly.
    p = torch.tensor([0.25] * 4 + [0.75] * 4)
    y = torch.tensor([1, 0, 0, 0, 1, 1, 1, 0]).bool()
    assert expected_calibration_error(p, y, n_bins=4).ece == pytest.approx(0.0, abs=1e-12)
    with pytest.raises(ValueError, match=r"\[0, 1\]"):
        expected_calibration_error(torch.tensor([1.5]), torch.tensor([True]))


def _pairwise_auroc(scores: list[float], labels: list[bool]) -> float:
    pos = [s for s, y in zip(scores, labels) if y]
    neg = [s for s, y in zip(scores, labels) if not y]
    wins = sum(1.0 if a > b else 0.5 if a == b else 0.0 for a, b in itertools.product(pos, neg))
    return wins / (len(pos) * len(neg))


def test_auroc_equals_pair_counting_with_ties() -> None:
    gen = torch.Generator().manual_seed(0)
    scores = torch.randint(0, 5, (60,), generator=gen).float()  # many ties
    labels = torch.rand(60, generator=gen) > 0.6
    assert auroc(scores, labels) == pytest.approx(_pairwise_auroc(scores.tolist(), labels.tolist()))
    assert auroc(torch.tensor([0.1, 0.9]), torch.tensor([False, True])) == 1.0
    assert math.isnan(auroc(torch.tensor([0.1, 0.9]), torch.tensor([True, True])))


def test_uncertainty_auroc_ranks_errors() -> None:
    target = torch.tensor([1, 1, 0, 0, 3])
    pred = torch.tensor([1, 0, 0, 2, 3])
    entropy = torch.tensor([0.1, 0.9, 0.2, 0.8, 0.05])  # high exactly on the two errors
    assert uncertainty_error_auroc(entropy, pred, target) == 1.0
    assert is_drivable(torch.tensor([0, 1, 2, 3, 4])).tolist() == [False, True, False, True, False]


def test_group_iou_matches_a_brute_force_count_on_random_maps() -> None:
    gen = torch.Generator().manual_seed(3)
    target = torch.randint(0, 7, (4, 16, 16), generator=gen)
    pred = torch.randint(0, 7, (4, 16, 16), generator=gen)
    cm = confusion_matrix(pred, target, 7)
    for group in ((1, 3), (1, 3, 5, 6), (0,), (2, 4)):
        in_t, in_p = torch.isin(target, torch.tensor(group)), torch.isin(pred, torch.tensor(group))
        brute = (in_t & in_p).sum().item() / (in_t | in_p).sum().item()
        assert group_iou_from_confusion(cm, group) == pytest.approx(brute, abs=1e-12)
    # One class as a group is that class's IoU.
    assert group_iou_from_confusion(cm, (2,)) == pytest.approx(iou_from_confusion(cm)[2].item(), abs=1e-12)


def test_an_asphalt_map_without_stripes_is_perfect_on_the_surface_and_capped_on_road() -> None:
    # Three lanes of road (1) with one-pixel centerline stripes (3); the prediction paints all as road.
    target = torch.zeros(1, 8, 12, dtype=torch.long)
    target[:, :, 2:10] = 1
    target[:, :, (3, 6, 9)] = 3
    pred = torch.where(target > 0, 1, 0)
    cm = confusion_matrix(pred, target, 7)
    assert group_iou_from_confusion(cm, (1, 3)) == 1.0
    assert iou_from_confusion(cm)[1].item() == pytest.approx(5 / 8)
    assert math.isnan(group_iou_from_confusion(cm, (4,)))
    with pytest.raises(ValueError, match="class indices below 7"):
        group_iou_from_confusion(cm, (7,))
