"""Planner-agnostic candidate scoring and selection (paper Sec. 3.1, last paragraphs; planner-spec 3.2, 6).

Modes (ScoringConfig.mode):
- `none`: the candidate with the highest confidence.
- `seg` / `seg_unc`: a score map read through `score_fn(points (B, M, 2)) -> (B, M)` in [0, 1] (the
  deterministic drivable probability, or S_safe) at dense samples along each path (and optionally the ego
  footprint); the path score is the minimum. A candidate with any sample below the mode's discard
  threshold is discarded; the rest are ranked by the combined score (ScoringConfig.combination). If all
  are discarded, ScoringConfig.fallback picks one (flagged in `all_discarded`).
- `vector_unc`: UncAD's rule-based test against predicted road boundaries (vector_scoring.py): the
  candidates with the fewest violations keep their confidence, the others are discarded.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import torch
import torch.nn.functional as F

from superad_contracts import BEVGrid
from superad_planning.config import MapSampling, ScoringConfig
from superad_planning.grid import sample_bev
from superad_planning.path_sampling import densify_paths, footprint_offsets, footprint_points
from superad_planning.vector_scoring import VectorMap, vector_violations

ScoreFn = Callable[[torch.Tensor], torch.Tensor]


@dataclass
class CandidateScores:
    """The selection and the per-candidate evidence behind it, batch B, K candidates."""

    chosen: torch.Tensor
    """(B, T, 3) the selected trajectory, ego frame."""
    chosen_index: torch.Tensor
    """(B,) int64 index of the selected candidate."""
    scores: torch.Tensor
    """(B, K) combined scores (`product`: in [0, 1], 0 when discarded; `log_weighted`: log space, -inf
    when discarded)."""
    valid: torch.Tensor
    """(B, K) bool, False for discarded candidates."""
    all_discarded: torch.Tensor
    """(B,) bool, True where every candidate was discarded and the fallback chose."""
    path_scores: torch.Tensor | None = None
    """(B, K) minimum of the score map along each path (`seg`, `seg_unc`), else None."""
    violations: torch.Tensor | None = None
    """(B, K) UncAD violation count (`vector_unc`), else None."""


def map_score_fn(
    score_map: torch.Tensor, grid: BEVGrid, outside_score: float = 0.5, sampling: MapSampling = "nearest"
) -> ScoreFn:
    """A score_fn reading a (B, H, W) map in [0, 1] on the contracts.md grid.

    `nearest` (default) reads the pixel containing each point, so a path that enters a non-drivable pixel
    sees its full value (the paper discards paths *intersecting* such pixels); `bilinear` blends the four
    nearest pixel centres. Off-grid points score `outside_score` (unknown rather than non-drivable).
    """
    if sampling not in ("nearest", "bilinear"):
        raise ValueError(f"map_score_fn: sampling must be 'nearest' or 'bilinear', got {sampling!r}")
    if score_map.dim() != 3 or tuple(score_map.shape[1:]) != (grid.height, grid.width):
        raise ValueError(
            f"map_score_fn: expected a (B, {grid.height}, {grid.width}) map, got {tuple(score_map.shape)}"
        )
    maps = score_map.unsqueeze(1)

    def score_fn(points_xy: torch.Tensor) -> torch.Tensor:
        values = sample_bev(
            maps, points_xy.to(maps.dtype), grid, padding_mode="border", mode=sampling
        ).squeeze(1)
        return torch.where(grid.contains(points_xy), values, torch.full_like(values, outside_score))

    return score_fn


def path_min_scores(trajectories: torch.Tensor, score_fn: ScoreFn, config: ScoringConfig) -> torch.Tensor:
    """(B, K) minimum of score_fn over dense samples of each candidate path (and footprint if enabled)."""
    points, headings = densify_paths(trajectories, config.path_step_m, config.max_samples_per_segment)
    if config.footprint:
        offsets = footprint_offsets(
            config.footprint_length, config.footprint_width, config.rear_axle_to_center
        )
        points = footprint_points(points, headings, offsets)
    b, k, m, _ = points.shape
    values = score_fn(points.reshape(b, k * m, 2))
    if not isinstance(values, torch.Tensor) or tuple(values.shape) != (b, k * m):
        got = tuple(values.shape) if isinstance(values, torch.Tensor) else type(values).__name__
        raise ValueError(f"score_fn must return a (B, M) = ({b}, {k * m}) tensor, got {got}")
    if not torch.isfinite(values).all() or float(values.min()) < 0.0 or float(values.max()) > 1.0:
        raise ValueError(
            f"score_fn must return finite values in [0, 1], got range "
            f"[{float(values.min())}, {float(values.max())}]"
        )
    return values.reshape(b, k, m).amin(dim=-1)


def combine(
    confidence_logits: torch.Tensor, path_scores: torch.Tensor, config: ScoringConfig
) -> torch.Tensor:
    """Combined candidate score from confidence logits and path scores (both (B, K))."""
    if config.combination == "product":
        return torch.sigmoid(confidence_logits) * path_scores.clamp_min(0.0) ** config.safety_weight
    return F.logsigmoid(confidence_logits) + config.safety_weight * path_scores.clamp_min(1e-12).log()


def score_candidates(
    trajectories: torch.Tensor,
    confidence_logits: torch.Tensor,
    config: ScoringConfig,
    score_fn: ScoreFn | None = None,
    vector_map: VectorMap | None = None,
) -> CandidateScores:
    """Score K candidates (B, K, T, 3) with confidence logits (B, K) and select one per sample."""
    if trajectories.dim() != 4 or trajectories.shape[-1] != 3:
        raise ValueError(
            f"score_candidates: trajectories must be (B, K, T, 3), got {tuple(trajectories.shape)}"
        )
    if tuple(confidence_logits.shape) != tuple(trajectories.shape[:2]):
        raise ValueError(
            f"score_candidates: confidence_logits {tuple(confidence_logits.shape)} do not match trajectories "
            f"{tuple(trajectories.shape[:2])}"
        )
    b, k = confidence_logits.shape
    empty = torch.zeros(b, dtype=torch.bool, device=trajectories.device)
    if config.mode == "none":
        scores = combine(confidence_logits, torch.ones_like(confidence_logits), config)
        index = confidence_logits.argmax(dim=1)
        return CandidateScores(
            _gather(trajectories, index), index, scores, torch.ones_like(scores, dtype=torch.bool), empty
        )
    if config.mode == "vector_unc":
        if vector_map is None:
            raise ValueError(
                "score_candidates: mode 'vector_unc' needs vector_map (map_points, map_scale, map_logits)"
            )
        violations = vector_violations(trajectories, vector_map, config)
        valid = violations == violations.amin(dim=1, keepdim=True)
        raw = combine(confidence_logits, torch.ones_like(confidence_logits), config)
        scores, index = _mask(raw, valid, config), _masked_argmax(raw, valid)
        return CandidateScores(
            _gather(trajectories, index), index, scores, valid, empty, violations=violations
        )
    if score_fn is None:
        raise ValueError(f"score_candidates: mode {config.mode!r} needs a score_fn")
    path = path_min_scores(trajectories, score_fn, config)
    threshold = config.seg_discard_below if config.mode == "seg" else config.seg_unc_discard_below
    valid = path >= threshold
    raw = combine(confidence_logits, path, config)
    scores, index = _mask(raw, valid, config), _masked_argmax(raw, valid)
    all_discarded = ~valid.any(dim=1)
    if bool(all_discarded.any()):
        if config.fallback == "best_path":
            # Least unsafe path; ties (e.g. several paths through the same bad pixel) go to confidence.
            best = path == path.amax(dim=1, keepdim=True)
            fallback = torch.where(
                best, confidence_logits, torch.full_like(confidence_logits, -torch.inf)
            ).argmax(1)
        else:
            fallback = confidence_logits.argmax(dim=1)
        index = torch.where(all_discarded, fallback, index)
    return CandidateScores(
        _gather(trajectories, index), index, scores, valid, all_discarded, path_scores=path
    )


def _mask(scores: torch.Tensor, valid: torch.Tensor, config: ScoringConfig) -> torch.Tensor:
    floor = 0.0 if config.combination == "product" else -torch.inf
    return torch.where(valid, scores, torch.full_like(scores, floor))


def _masked_argmax(scores: torch.Tensor, valid: torch.Tensor) -> torch.Tensor:
    return torch.where(valid, scores, torch.full_like(scores, -torch.inf)).argmax(dim=1)


def _gather(trajectories: torch.Tensor, index: torch.Tensor) -> torch.Tensor:
    return trajectories[torch.arange(trajectories.shape[0], device=index.device), index]
