"""`none`: the candidate with the highest confidence (no map evidence)."""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING, ClassVar

from superad_planning.config import ScoringConfig
from superad_planning.scoring.evidence import Evidence, ScoringEvidence
from superad_planning.scoring.registry import register_scorer

# torch and the tensor helpers are imported inside score(): the registry is filled when the scoring
# package loads, and ScoringConfig checks its mode against it, so registering must not import torch.
if TYPE_CHECKING:
    import torch

    from superad_planning.scoring.selection import CandidateScores


@register_scorer
@dataclass(frozen=True)
class ConfidenceScorer:
    """Argmax of the confidence logits; every candidate stays valid."""

    name: ClassVar[str] = "none"
    evidence: ClassVar[Evidence] = Evidence.NOTHING

    def score(
        self,
        trajectories: torch.Tensor,
        confidence_logits: torch.Tensor,
        evidence: ScoringEvidence,
        config: ScoringConfig,
    ) -> CandidateScores:
        """The most confident candidate; scores are the combination with a path score of 1."""
        import torch

        from superad_planning.scoring.selection import CandidateScores, confidence_only, gather

        scores = confidence_only(confidence_logits, config)
        index = confidence_logits.argmax(dim=1)
        empty = torch.zeros(confidence_logits.shape[0], dtype=torch.bool, device=trajectories.device)
        valid = torch.ones_like(scores, dtype=torch.bool)
        return CandidateScores(gather(trajectories, index), index, scores, valid, empty)
