"""L_BEV: the total is the weighted sum of the terms; zero weights skip terms; deterministic mode is CE."""

from __future__ import annotations

import pytest
import torch
import torch.nn.functional as F

from superad_losses.bev import BEVLossWeights, bev_loss
from superad_losses.inputs import BEVPrediction, BEVTargets


def _batch(gen: torch.Generator):
    mu = torch.randn(2, 7, 6, 6, generator=gen)
    sigma = torch.rand(2, 7, 6, 6, generator=gen)
    sem = torch.randint(0, 7, (2, 6, 6), generator=gen)
    boxes = torch.randn(2, 30, 5, generator=gen)
    logits = torch.randn(2, 30, generator=gen)
    gt = torch.randn(2, 30, 5, generator=gen)
    mask = torch.zeros(2, 30, dtype=torch.bool)
    mask[:, :3] = True
    return mu, sigma, sem, boxes, logits, gt, mask


def _typed(mu, sigma, sem, boxes, logits, gt, mask) -> tuple[BEVPrediction, BEVTargets]:
    return BEVPrediction(mu, sigma, boxes, logits), BEVTargets(sem, gt, mask)


def test_total_is_the_weighted_sum() -> None:
    args = _batch(torch.Generator().manual_seed(0))
    w = BEVLossWeights(perc=0.5, focal=2.0, dice=3.0, det=0.25)
    terms = bev_loss(*_typed(*args), w, generator=torch.Generator().manual_seed(1))
    expected = 0.5 * terms["perc"] + 2.0 * terms["focal"] + 3.0 * terms["dice"] + 0.25 * terms["det"]
    torch.testing.assert_close(terms["total"], expected)
    assert all(torch.isfinite(v) for v in terms.values())


def test_zero_weights_skip_terms_and_deterministic_mode_is_cross_entropy() -> None:
    mu, _, sem, boxes, logits, gt, mask = _batch(torch.Generator().manual_seed(0))
    pred, target = _typed(mu, None, sem, boxes, logits, gt, mask)
    terms = bev_loss(pred, target, BEVLossWeights(focal=0, dice=0, det=0))
    assert set(terms) == {"perc", "total"}
    torch.testing.assert_close(terms["perc"], F.cross_entropy(mu, sem))


def test_map_term_needs_its_targets() -> None:
    args = _batch(torch.Generator().manual_seed(0))
    with pytest.raises(ValueError, match="map"):
        bev_loss(*_typed(*args), BEVLossWeights(map=1.0))


def test_every_loss_dataclass_field_has_a_docstring(repo_root) -> None:
    import ast

    src_dir = repo_root / "packages/losses/src/superad_losses"
    for name in ("bev.py", "detection.py", "vector_map.py", "inputs.py"):
        tree = ast.parse((src_dir / name).read_text())
        for cls in (n for n in tree.body if isinstance(n, ast.ClassDef)):
            for i, node in enumerate(cls.body):
                if isinstance(node, ast.AnnAssign):
                    nxt = cls.body[i + 1] if i + 1 < len(cls.body) else None
                    assert isinstance(nxt, ast.Expr) and isinstance(nxt.value, ast.Constant), (
                        f"{name}: {cls.name}.{node.target.id} has no docstring"
                    )


def test_seg_class_weights_weigh_the_focal_and_dice_terms_per_class() -> None:
    """Brute force: focal = mean over pixels of w_y (1 - p_y)^gamma (-log p_y); Dice = the w-weighted mean
    (weights normalised) of the per-class Dice terms; L_perc is unweighted."""
    mu, sigma, sem, boxes, logits, gt, mask = _batch(torch.Generator().manual_seed(0))
    weights = (1.0, 2.0, 2.0, 3.0, 10.0, 7.0, 0.0)
    w = BEVLossWeights(seg_class_weights=weights)
    terms = bev_loss(
        *_typed(mu, sigma, sem, boxes, logits, gt, mask), w, generator=torch.Generator().manual_seed(1)
    )
    plain = bev_loss(
        *_typed(mu, sigma, sem, boxes, logits, gt, mask), generator=torch.Generator().manual_seed(1)
    )
    p = torch.softmax(mu, 1)
    p_y = p.gather(1, sem[:, None]).squeeze(1)
    wt = torch.tensor(weights)
    torch.testing.assert_close(terms["focal"], (wt[sem] * (1 - p_y) ** 2 * -p_y.log()).mean())
    onehot = F.one_hot(sem, 7).movedim(-1, 1).float()
    inter, denom = (p * onehot).sum((0, 2, 3)), p.sum((0, 2, 3)) + onehot.sum((0, 2, 3))
    per_class = 1 - (2 * inter + 1) / (denom + 1)
    torch.testing.assert_close(terms["dice"], (per_class * wt / wt.sum()).sum())
    torch.testing.assert_close(terms["perc"], plain["perc"])
    with pytest.raises(ValueError, match="seg_class_weights"):
        bev_loss(
            *_typed(mu, sigma, sem, boxes, logits, gt, mask), BEVLossWeights(seg_class_weights=(1.0, 2.0))
        )
