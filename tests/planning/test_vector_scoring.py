"""UncAD-style vector_unc scoring on hand-built boundaries."""

from __future__ import annotations

import math

import pytest
import torch

from superad_planning import ScoringConfig, ScoringEvidence, VectorMap, score_candidates, vector_violations
from superad_planning.scoring import VectorUncScorer


def _straight(y: float) -> torch.Tensor:
    x = torch.arange(1, 9, dtype=torch.float32) * 2.0
    return torch.stack([x, torch.full_like(x, y), torch.zeros_like(x)], dim=-1)


def _lane_change(y_end: float) -> torch.Tensor:
    x = torch.arange(1, 9, dtype=torch.float32) * 2.0
    return torch.stack([x, torch.linspace(y_end / 8, y_end, 8), torch.zeros_like(x)], dim=-1)


def _boundary(y: float, scale: float, logit: float = 5.0, p: int = 20) -> tuple[torch.Tensor, ...]:
    """One road boundary along x at lateral y (points (1, 1, P, 2)), Laplace scales and class logits."""
    x = torch.linspace(-5.0, 40.0, p)
    pts = torch.stack([x, torch.full_like(x, y)], dim=-1)[None, None]
    return pts, torch.full_like(pts, scale), torch.tensor([[[logit, -5.0]]])


def test_crossing_a_confident_boundary_loses_to_staying_in_lane() -> None:
    vm = VectorMap(*_boundary(3.0, 0.2))
    traj = torch.stack([_straight(0.0), _lane_change(7.0)])[None]
    logits = torch.tensor([[-1.0, 2.0]])  # the crossing candidate is more confident
    res = score_candidates(traj, logits, ScoringConfig(mode="vector_unc"), ScoringEvidence(vector_map=vm))
    # One crossing plus an uncertain collision (it passes through the 0.2 m ellipses: NLL < 0 < 2.5).
    assert res.violations.tolist() == [[0.0, 2.0]]
    assert res.valid.tolist() == [[True, False]] and res.chosen_index.tolist() == [0]


def test_low_score_boundaries_are_ignored() -> None:
    vm = VectorMap(*_boundary(3.0, 0.2, logit=-3.0))
    traj = torch.stack([_straight(0.0), _lane_change(7.0)])[None]
    res = score_candidates(
        traj, torch.tensor([[-1.0, 2.0]]), ScoringConfig(mode="vector_unc"), ScoringEvidence(vector_map=vm)
    )
    assert res.violations.tolist() == [[0.0, 0.0]] and res.chosen_index.tolist() == [1]


def test_uncertain_map_collision_matches_the_laplace_nll_rule() -> None:
    """A boundary 0.8 m beside the path with scale 1: inside the ellipse, NLL = 2 log 2 + 0.8 < 2.5."""
    scorer = VectorUncScorer(crossing_distance=0.0)
    near = vector_violations(_straight(0.0)[None, None], VectorMap(*_boundary(0.8, 1.0)), scorer)
    assert 2 * math.log(2.0) + 0.8 < 2.5
    assert near.tolist() == [[1.0]]
    # Scale 1.5: still inside (0.8 / 1.5 < 1) but NLL = 2 log 3 + 0.53 > 2.5, so no collision.
    wide = vector_violations(_straight(0.0)[None, None], VectorMap(*_boundary(0.8, 1.5)), scorer)
    assert wide.tolist() == [[0.0]]
    # Far outside every ellipse: nothing.
    far = vector_violations(_straight(0.0)[None, None], VectorMap(*_boundary(10.0, 1.0)), scorer)
    assert far.tolist() == [[0.0]]


def test_vector_map_shapes_are_checked() -> None:
    pts, scale, logits = _boundary(3.0, 1.0)
    with pytest.raises(ValueError, match="map_scale"):
        vector_violations(_straight(0.0)[None, None], VectorMap(pts, scale[..., :1], logits))
    with pytest.raises(ValueError, match="vector_map"):
        score_candidates(_straight(0.0)[None, None], torch.zeros(1, 1), ScoringConfig(mode="vector_unc"))


def test_near_pass_counts_as_crossing_within_the_distance_only() -> None:
    """A sharp boundary 1 m beside the path: no intersection and no ellipse hit, only the near-pass rule."""
    vm = VectorMap(*_boundary(1.0, 0.02))
    traj = _straight(0.0)[None, None]
    assert vector_violations(traj, vm).tolist() == [[1.0]]
    close_only = VectorUncScorer(crossing_distance=0.5)
    assert vector_violations(traj, vm, close_only).tolist() == [[0.0]]


def test_counts_do_not_depend_on_how_the_batch_is_sliced(monkeypatch: pytest.MonkeyPatch) -> None:
    """vector_violations works one scene and a slice of candidates at a time; the counts must equal one
    whole-batch evaluation (slice larger than the batch) bit for bit, with path samples spaced by the
    batch's longest segment in both."""
    from superad_planning.scoring import boundaries

    g = torch.Generator().manual_seed(3)
    b, k, t, e, p = 5, 7, 8, 12, 6
    steps = torch.linspace(0.5, 4.0, t)
    traj = torch.zeros(b, k, t, 3)
    traj[..., 0] = (torch.rand(b, k, 1, generator=g) * 14 + 1) * steps
    traj[..., 1] = torch.randn(b, k, 1, generator=g) * 0.4 * steps**2
    start = torch.rand(b, e, 1, 2, generator=g) * torch.tensor([60.0, 30.0]) - torch.tensor([10.0, 15.0])
    points = start + torch.linspace(0, 12, p)[:, None] * torch.tensor([1.0, 0.2])
    vmap = VectorMap(points, torch.rand(b, e, p, 2, generator=g) * 2 + 0.1, torch.randn(b, e, 2, generator=g))

    monkeypatch.setattr(boundaries, "_CHUNK_ELEMENTS", 1 << 40)
    whole = vector_violations(traj, vmap)
    assert whole.sum() > 0 and (whole == 0).any()  # the scene exercises both outcomes
    for elements in (1, 700, 5000):
        monkeypatch.setattr(boundaries, "_CHUNK_ELEMENTS", elements)
        assert torch.equal(vector_violations(traj, vmap), whole)
