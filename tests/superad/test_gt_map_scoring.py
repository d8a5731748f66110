"""The `seg` scorer on ground-truth maps: an expert plan through where a car stood at t = 0, running off
the grid, is neither discarded nor capped under the configured rules (hand-built maps)."""

from __future__ import annotations

from dataclasses import replace

import torch

from superad.config import load_config
from superad_contracts import BEV_CLASSES, DRIVABLE_CLASSES
from superad_perception.metrics import is_drivable
from superad_perception.uncertainty import safe_score
from superad_planning.scoring import ScoringEvidence, path_min_scores

ROAD, WALKWAY, VEHICLE = (BEV_CLASSES.index(n) for n in ("road", "walkway", "vehicle"))


def _path_score(semantic: torch.Tensor, expert: torch.Tensor, cfg, drivable) -> float:
    s_map = safe_score(is_drivable(semantic[None], drivable).float())
    scoring = cfg.planner.scoring
    evidence = ScoringEvidence.from_map(s_map, cfg.perception.grid, scoring)
    return float(path_min_scores(expert[None, None], evidence.score_fn, scoring))


def _corridor(cfg) -> torch.Tensor:
    """A 10 m wide road along x through the whole grid (walkway elsewhere)."""
    g = cfg.perception.grid
    y = g.y_min + (torch.arange(g.width) + 0.5) * g.resolution
    semantic = torch.full((g.height, g.width), WALKWAY)
    semantic[:, y.abs() < 5.0] = ROAD
    return semantic


def _straight(speed: float) -> torch.Tensor:
    x = torch.arange(1, 9, dtype=torch.float32) * 0.5 * speed
    return torch.stack([x, torch.zeros_like(x), torch.zeros_like(x)], dim=-1)


def test_a_car_standing_ahead_at_t0_does_not_discard_the_expert() -> None:
    cfg = load_config("cpu", variant="full")
    g = cfg.perception.grid
    semantic = _corridor(cfg)
    x = g.x_min + (torch.arange(g.height) + 0.5) * g.resolution
    y = g.y_min + (torch.arange(g.width) + 0.5) * g.resolution
    car = (x[:, None] > 12.0) & (x[:, None] < 17.0) & (y[None].abs() < 1.6)
    semantic[car] = VEHICLE  # the lead car's t = 0 box, which the expert drives through 2 s later
    expert = _straight(8.0)
    threshold = cfg.planner.scoring.scorer().discard_below
    assert _path_score(semantic, expert, cfg, cfg.perception.drivable_classes) > 0.99
    # The static-only group (the earlier default) reads the car's cells as non-drivable and discards it.
    assert _path_score(semantic, expert, cfg, DRIVABLE_CLASSES) < threshold


def test_an_expert_running_off_the_grid_is_not_capped_but_one_leaving_the_road_is_discarded() -> None:
    cfg = load_config("cpu", variant="full")
    semantic = _corridor(cfg)
    fast = _straight(16.0)  # ends at x = 64 m, past the 48 m edge
    assert float(fast[-1, 0]) > cfg.perception.grid.x_max
    assert _path_score(semantic, fast, cfg, cfg.perception.drivable_classes) > 0.99
    # A plan whose left corners reach the walkway (|y| >= 5) on the grid.
    drift = fast.clone()
    drift[:, 1] = torch.linspace(1.0, 8.0, 8)  # y = 4 at x = 32 m: corners at 5.15
    assert _path_score(semantic, drift, cfg, cfg.perception.drivable_classes) < 0.1


def _road_raster(cfg, half_width: float) -> torch.Tensor:
    """A straight road |y| < half_width rasterised as the scenes raster does: a pixel is road when its
    centre is inside, so the painted edge (at a whole metre here) sits inside the true one."""
    g = cfg.perception.grid
    y = g.y_min + (torch.arange(g.width) + 0.5) * g.resolution
    semantic = torch.full((g.height, g.width), WALKWAY)
    semantic[:, y.abs() < half_width] = ROAD
    return semantic


def test_an_expert_hugging_the_kerb_stays_but_one_over_it_is_discarded() -> None:
    """True road edge at y = 5.4 m, painted edge at 5 m (1 m pixels). An expert 4 m left of the axis has
    its left corners at 5.15 m: on the road, in a walkway pixel. The footprint margin keeps it; a plan
    whose corners overhang the true edge by 0.55 m is still discarded."""
    cfg = load_config("cpu", variant="full")
    scoring = cfg.planner.scoring
    semantic = _road_raster(cfg, 5.4)
    threshold = scoring.scorer().discard_below
    hugging = _straight(8.0)
    hugging[:, 1] = 4.0
    assert 4.0 + scoring.footprint_width / 2 < 5.4  # the true box is on the road
    assert _path_score(semantic, hugging, cfg, cfg.perception.drivable_classes) > 0.99
    exact = replace(cfg, planner=replace(cfg.planner, scoring=replace(scoring, footprint_margin=0.0)))
    assert _path_score(semantic, hugging, exact, exact.perception.drivable_classes) < threshold
    over = _straight(8.0)
    over[:, 1] = 4.8  # corners at 5.95 m
    assert _path_score(semantic, over, cfg, cfg.perception.drivable_classes) < threshold
