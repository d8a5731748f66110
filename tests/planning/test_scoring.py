"""Candidate scoring on hand-built score maps: discard, uncertainty, path density, footprint, fallbacks."""

from __future__ import annotations

import math

import pytest
import torch

from superad_planning import (
    BEVGrid,
    ScoringConfig,
    ScoringEvidence,
    map_score_fn,
    path_min_scores,
    score_candidates,
)

GRID = BEVGrid(x_min=-16.0, x_max=48.0, y_min=-32.0, y_max=32.0, resolution=1.0)


def _straight(y: float, speed: float = 4.0) -> torch.Tensor:
    """(8, 3) constant-speed path parallel to x at lateral offset y (reaching y over the first pose)."""
    x = torch.arange(1, 9, dtype=torch.float32) * 0.5 * speed
    return torch.stack([x, torch.full_like(x, y), torch.zeros_like(x)], dim=-1)


def _pixel(x: float, y: float) -> tuple[int, int]:
    return int((x - GRID.x_min) // GRID.resolution), int((y - GRID.y_min) // GRID.resolution)


def _s_safe(p_pos: torch.Tensor) -> torch.Tensor:
    """Paper Eq. (S_safe): p (1 - H) + 0.5 H, H the binary entropy in bits (independent reference)."""
    p = p_pos.clamp(1e-7, 1 - 1e-7)
    h = -(p * p.log2() + (1 - p) * (1 - p).log2())
    return p * (1 - h) + 0.5 * h


def _drivable_map(value: float = 0.99) -> torch.Tensor:
    return torch.full((1, GRID.height, GRID.width), value)


def test_none_mode_reproduces_argmax_confidence() -> None:
    gen = torch.Generator().manual_seed(0)
    traj = torch.randn(5, 20, 8, 3, generator=gen)
    logits = torch.randn(5, 20, generator=gen)
    res = score_candidates(traj, logits, ScoringConfig(mode="none"))
    assert torch.equal(res.chosen_index, logits.argmax(1))
    torch.testing.assert_close(res.chosen, traj[torch.arange(5), logits.argmax(1)])
    assert res.valid.all() and not res.all_discarded.any()


def test_candidate_through_a_non_drivable_pixel_is_discarded() -> None:
    p = _drivable_map()
    r, c = _pixel(10.0, 3.5)
    p[0, r, c] = 0.001  # one confidently non-drivable pixel on the left candidate's axle path
    traj = torch.stack([_straight(3.5), _straight(-3.5)])[None]
    logits = torch.tensor([[3.0, -1.0]])  # the left one is far more confident
    res = score_candidates(
        traj,
        logits,
        ScoringConfig(mode="seg", footprint="axle"),
        ScoringEvidence(map_score_fn(_s_safe(p), GRID)),
    )
    assert res.valid.tolist() == [[False, True]]
    assert res.chosen_index.tolist() == [1]
    assert res.scores[0, 0] == 0.0 and res.scores[0, 1] > 0.0
    assert not res.all_discarded.any()
    # Without that pixel the confident candidate wins.
    clean = score_candidates(
        traj,
        logits,
        ScoringConfig(mode="seg", footprint="axle"),
        ScoringEvidence(map_score_fn(_s_safe(_drivable_map()), GRID)),
    )
    assert clean.chosen_index.tolist() == [0]


def test_raising_uncertainty_along_a_path_lowers_its_score_toward_half() -> None:
    """A drivable logit margin of 3 with growing logit std: p-bar -> 0.5 by MC, S_safe -> 0.5 from above."""
    eps = torch.randn(4000, generator=torch.Generator().manual_seed(0))
    traj = _straight(0.0)[None, None]
    logits = torch.zeros(1, 1)
    scores, paths = [], []
    for sigma in (0.0, 2.0, 5.0, 20.0, 200.0):
        p_bar = torch.sigmoid(3.0 + sigma * eps).mean()
        m = _drivable_map(0.99)
        rows = slice(_pixel(0.0, 0.0)[0], _pixel(32.0, 0.0)[0] + 1)
        m[0, rows, :] = p_bar
        res = score_candidates(
            traj, logits, ScoringConfig(mode="seg"), ScoringEvidence(map_score_fn(_s_safe(m), GRID))
        )
        paths.append(float(res.path_scores[0, 0]))
        scores.append(float(res.scores[0, 0]))
    assert all(a > b for a, b in zip(paths, paths[1:])), paths
    assert all(a > b for a, b in zip(scores, scores[1:])), scores
    assert paths[-1] == pytest.approx(0.5, abs=0.03) and min(paths) >= 0.5
    assert paths[0] == pytest.approx(float(_s_safe(torch.sigmoid(torch.tensor(3.0)))), abs=1e-4)


def test_path_sampling_catches_a_thin_strip_between_waypoints() -> None:
    p = _drivable_map()
    r, _ = _pixel(9.0, 0.0)
    p[0, r, :] = 0.0  # a one-pixel row (x in [9, 10)) across the whole road
    s_map = _s_safe(p)
    traj = _straight(0.0, speed=8.0)[None, None]  # waypoints at x = 4, 8, 12, ...: none inside the strip
    fn = map_score_fn(s_map, GRID)
    waypoint_only = fn(traj[0, :, :, :2])
    assert float(waypoint_only.min()) > 0.9  # reading only the waypoints would miss it
    res = score_candidates(traj, torch.zeros(1, 1), ScoringConfig(mode="seg"), ScoringEvidence(fn))
    assert float(res.path_scores[0, 0]) < 0.1
    assert not res.valid[0, 0] and res.all_discarded[0]


def test_all_discarded_uses_the_defined_fallback() -> None:
    p = _drivable_map()
    p[0, _pixel(6.0, 0.0)[0], :] = 0.0  # blocks every path hard
    p[0, _pixel(6.0, 0.0)[0], _pixel(0.0, 3.5)[1]] = 0.03  # slightly less bad where the left path crosses
    traj = torch.stack([_straight(0.0), _straight(3.5), _straight(-3.5)])[None]
    logits = torch.tensor([[2.0, 0.0, 1.0]])
    fn = map_score_fn(_s_safe(p), GRID)
    best = score_candidates(
        traj, logits, ScoringConfig(mode="seg", footprint="axle", fallback="best_path"), ScoringEvidence(fn)
    )
    assert best.all_discarded.tolist() == [True] and best.chosen_index.tolist() == [1]
    conf = score_candidates(
        traj, logits, ScoringConfig(mode="seg", footprint="axle", fallback="confidence"), ScoringEvidence(fn)
    )
    assert conf.chosen_index.tolist() == [0]


def test_the_discard_threshold_is_a_scorer_field_and_scores_combine_by_product() -> None:
    p = _drivable_map(0.9)
    p[0, _pixel(8.0, 3.5)[0], _pixel(8.0, 3.5)[1]] = 0.4
    p[0, _pixel(8.0, -3.5)[0], _pixel(8.0, -3.5)[1]] = 0.6
    traj = torch.stack([_straight(3.5), _straight(-3.5)])[None]
    logits = torch.tensor([[0.5, 0.2]])
    at_half = ScoringConfig(mode="seg", footprint="axle", params={"seg": {"discard_below": 0.5}})
    res = score_candidates(traj, logits, at_half, ScoringEvidence(map_score_fn(p, GRID)))
    assert res.valid.tolist() == [[False, True]]
    torch.testing.assert_close(res.path_scores[0, 1], torch.tensor(0.6))
    torch.testing.assert_close(res.scores[0, 1], torch.sigmoid(torch.tensor(0.2)) * 0.6)


def test_log_weighted_combination_orders_like_the_product() -> None:
    gen = torch.Generator().manual_seed(3)
    traj = torch.stack([_straight(y) for y in (-6.0, -3.0, 0.0, 3.0, 6.0)])[None]
    m = torch.rand(1, GRID.height, GRID.width, generator=gen) * 0.5 + 0.5
    logits = torch.randn(1, 5, generator=gen)
    fn = map_score_fn(m, GRID)
    prod = score_candidates(
        traj, logits, ScoringConfig(mode="seg", footprint="axle", safety_weight=2.0), ScoringEvidence(fn)
    )
    logw = score_candidates(
        traj,
        logits,
        ScoringConfig(mode="seg", footprint="axle", safety_weight=2.0, combination="log_weighted"),
        ScoringEvidence(fn),
    )
    assert torch.equal(prod.scores.argsort(), logw.scores.argsort())
    torch.testing.assert_close(logw.scores.exp(), prod.scores, rtol=1e-5, atol=1e-7)


def test_footprint_sampling_sees_obstacles_beside_the_rear_axle_path() -> None:
    p = _drivable_map()
    # A non-drivable column y in [-1, 0) beside the path: the ego box (2.3 m wide, 1.8 m after the
    # default 0.25 m margin) overlaps it.
    p[0, :, _pixel(0.0, -0.5)[1]] = 0.0
    traj = _straight(0.0)[None, None]
    fn = map_score_fn(_s_safe(p), GRID)
    axle_only = path_min_scores(traj, fn, ScoringConfig(mode="seg", footprint="axle"))
    corners = path_min_scores(traj, fn, ScoringConfig(mode="seg"))
    outline = path_min_scores(traj, fn, ScoringConfig(mode="seg", footprint="outline"))
    assert float(axle_only) > 0.9 and float(corners) < 0.1 and float(outline) < 0.1


def test_the_default_footprint_is_the_four_corners_dac_judges() -> None:
    """A single bad pixel under one corner of the box at the end pose (and nowhere near the rear axle's
    path) discards the path: the score is the min over the swept corners (the exact box, margin 0)."""
    cfg = ScoringConfig(mode="seg", footprint_margin=0.0)
    traj = _straight(0.0)[None, None]
    end_x = float(traj[0, 0, -1, 0])
    front_left = (end_x + cfg.rear_axle_to_center + cfg.footprint_length / 2, cfg.footprint_width / 2)
    p = _drivable_map(1.0)
    r, c = _pixel(*front_left)
    p[0, r, c] = 0.0
    fn = map_score_fn(_s_safe(p), GRID)
    assert float(path_min_scores(traj, fn, cfg)) < 0.1
    assert float(path_min_scores(traj, fn, ScoringConfig(mode="seg", footprint="axle"))) > 0.9


def test_the_footprint_margin_pulls_the_corners_in() -> None:
    """The path ends at x = 16 m, so the exact box's front-left corner is at (20.05, 1.15): in pixel
    x [20, 21), y [1, 2), which is made non-drivable. Pulled in by 0.25 m the corner sweeps y = 0.90 < 1
    and x <= 19.80 < 20, so it never enters that pixel."""
    traj = _straight(0.0)[None, None]
    exact = ScoringConfig(mode="seg", footprint_margin=0.0)
    front = float(traj[0, 0, -1, 0]) + exact.rear_axle_to_center + exact.footprint_length / 2
    left = exact.footprint_width / 2
    assert (int(front), int(left)) == (20, 1)
    p = _drivable_map(1.0)
    p[0, _pixel(front, left)[0], _pixel(front, left)[1]] = 0.0
    fn = map_score_fn(_s_safe(p), GRID)
    assert float(path_min_scores(traj, fn, exact)) < 0.1
    assert float(path_min_scores(traj, fn, ScoringConfig(mode="seg", footprint_margin=0.25))) > 0.9
    with pytest.raises(ValueError, match="footprint_margin"):
        ScoringConfig(mode="seg", footprint_margin=1.2)


def test_off_grid_samples_do_not_cap_a_long_path_by_default() -> None:
    """The default off-grid rule: samples past the grid never lower the min, so a drivable path that runs
    off the grid keeps its on-grid score; outside_score = 0.5 (the old rule) caps it at 0.5."""
    p = _drivable_map(1.0)
    traj = _straight(0.0, speed=20.0)[None, None]  # ends at x = 80 m, past the grid's far edge
    assert float(traj[0, 0, -1, 0]) > GRID.x_max
    fn = map_score_fn(_s_safe(p), GRID, outside_score=ScoringConfig().outside_score)
    assert float(path_min_scores(traj, fn, ScoringConfig(mode="seg"))) == pytest.approx(1.0, abs=1e-4)
    capped = map_score_fn(_s_safe(p), GRID, outside_score=0.5)
    assert float(path_min_scores(traj, capped, ScoringConfig(mode="seg"))) == pytest.approx(0.5, abs=1e-4)


def test_off_grid_samples_are_unknown_not_non_drivable() -> None:
    far = torch.tensor([[[100.0, 0.0], [0.0, -50.0]]])
    values = map_score_fn(torch.zeros(1, GRID.height, GRID.width), GRID, outside_score=0.5)(far)
    torch.testing.assert_close(values, torch.full((1, 2), 0.5))


def test_score_fn_contract_is_enforced() -> None:
    traj = _straight(0.0)[None, None]
    with pytest.raises(ValueError, match=r"\[0, 1\]"):
        score_candidates(
            traj, torch.zeros(1, 1), ScoringConfig(mode="seg"), ScoringEvidence(lambda pts: pts[..., 0])
        )
    with pytest.raises(ValueError, match=r"\(B, M\)"):
        score_candidates(traj, torch.zeros(1, 1), ScoringConfig(mode="seg"), ScoringEvidence(lambda pts: pts))
    with pytest.raises(ValueError, match="score_fn"):
        score_candidates(traj, torch.zeros(1, 1), ScoringConfig(mode="seg"))
    with pytest.raises(ValueError, match="confidence_logits"):
        score_candidates(traj, torch.zeros(1, 2), ScoringConfig(mode="none"))


def test_dense_samples_are_no_farther_apart_than_the_step() -> None:
    from superad_planning.path_sampling import densify_paths

    traj = torch.stack([_straight(0.0, speed=20.0), _straight(5.0, speed=3.0)])[None]
    pts, heads = densify_paths(traj, step_m=0.25, max_per_segment=64)
    gaps = (pts[:, :, 1:] - pts[:, :, :-1]).norm(dim=-1)
    assert float(gaps.max()) <= 0.25 + 1e-5
    torch.testing.assert_close(pts[:, :, 0], torch.zeros(1, 2, 2))
    torch.testing.assert_close(pts[:, :, -1], traj[:, :, -1, :2])
    # Heading interpolation takes the short way round the +-pi cut.
    wrap = torch.tensor([[[[1.0, 0.0, 3.0], [2.0, 0.0, -3.0]] + [[2.0, 0.0, -3.0]] * 6]])
    _, h = densify_paths(wrap, 0.5, 4)
    assert float(torch.cos(h[0, 0, 3] - math.pi)) > 0.999  # midpoint of the 3 -> -3 segment
