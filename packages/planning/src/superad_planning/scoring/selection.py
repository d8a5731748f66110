"""The selection every scorer returns, and the shared rules for combining, discarding and falling back."""

from __future__ import annotations

from dataclasses import dataclass

import torch
import torch.nn.functional as F

from superad_planning.config import ScoringConfig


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
    """(B, K) minimum of the score map along each path (map scorers), else None."""
    violations: torch.Tensor | None = None
    """(B, K) UncAD violation count (`vector_unc`), else None."""

    def check(self, scorer_name: str, b: int, k: int, t: int) -> None:
        """Raise ValueError naming the scorer unless every field has the documented shape."""
        shapes = {
            "chosen": (b, t, 3),
            "chosen_index": (b,),
            "scores": (b, k),
            "valid": (b, k),
            "all_discarded": (b,),
            "path_scores": (b, k),
            "violations": (b, k),
        }
        for name, shape in shapes.items():
            value = getattr(self, name)
            if value is None and name in ("path_scores", "violations"):
                continue
            if not isinstance(value, torch.Tensor) or tuple(value.shape) != shape:
                got = tuple(value.shape) if isinstance(value, torch.Tensor) else type(value).__name__
                raise ValueError(
                    f"scorer {scorer_name!r} returned CandidateScores.{name} {got}, expected {shape}"
                )


def combine(
    confidence_logits: torch.Tensor, path_scores: torch.Tensor, config: ScoringConfig
) -> torch.Tensor:
    """Combined candidate score from confidence logits and path scores (both (B, K))."""
    if config.combination == "product":
        return torch.sigmoid(confidence_logits) * path_scores.clamp_min(0.0) ** config.safety_weight
    return F.logsigmoid(confidence_logits) + config.safety_weight * path_scores.clamp_min(1e-12).log()


def confidence_only(confidence_logits: torch.Tensor, config: ScoringConfig) -> torch.Tensor:
    """The combined score of candidates without map evidence (path score 1 for every candidate)."""
    return combine(confidence_logits, torch.ones_like(confidence_logits), config)


def mask_discarded(scores: torch.Tensor, valid: torch.Tensor, config: ScoringConfig) -> torch.Tensor:
    """Discarded candidates score the combination's floor: 0 (`product`) or -inf (`log_weighted`)."""
    floor = 0.0 if config.combination == "product" else -torch.inf
    return torch.where(valid, scores, torch.full_like(scores, floor))


def masked_argmax(scores: torch.Tensor, valid: torch.Tensor) -> torch.Tensor:
    """(B,) index of the best valid candidate (index 0 when none is valid: callers fall back)."""
    return torch.where(valid, scores, torch.full_like(scores, -torch.inf)).argmax(dim=1)


def gather(trajectories: torch.Tensor, index: torch.Tensor) -> torch.Tensor:
    """(B, T, 3) the candidate `index` (B,) of every sample of (B, K, T, 3)."""
    return trajectories[torch.arange(trajectories.shape[0], device=index.device), index]


def select_above_threshold(
    trajectories: torch.Tensor,
    confidence_logits: torch.Tensor,
    path: torch.Tensor,
    discard_below: float,
    config: ScoringConfig,
) -> CandidateScores:
    """The map scorers' rule: discard candidates whose path score (B, K) is below `discard_below`, rank
    the rest by the combined score, and let `config.fallback` choose where every candidate is discarded."""
    valid = path >= discard_below
    raw = combine(confidence_logits, path, config)
    scores, index = mask_discarded(raw, valid, config), masked_argmax(raw, valid)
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
    return CandidateScores(gather(trajectories, index), index, scores, valid, all_discarded, path_scores=path)
