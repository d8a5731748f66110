"""The rule shared by the map scorers: minimum map score along each path, discard below a threshold."""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING, ClassVar

from superad_planning.config import ScoringConfig
from superad_planning.scoring.evidence import Evidence, ScoringEvidence

# torch and the tensor helpers are imported inside score(): the registry is filled when the scoring
# package loads, and ScoringConfig checks its mode against it, so registering must not import torch.
if TYPE_CHECKING:
    import torch

    from superad_planning.scoring.selection import CandidateScores


@dataclass(frozen=True)
class MapThresholdScorer:
    """Base of a map scorer: path score s = min of the evidence map along the path (and footprint); a
    candidate with s < `discard_below` is discarded, the rest ranked by the combined score
    (`ScoringConfig.combination`), `ScoringConfig.fallback` choosing when all are discarded.

    Subclasses set `name`, `evidence` (a map kind) and the default threshold.
    """

    name: ClassVar[str]
    evidence: ClassVar[Evidence]

    discard_below: float = 0.5
    """A candidate is discarded if any path sample scores below this."""

    def __post_init__(self) -> None:
        if not 0.0 <= self.discard_below <= 1.0:
            raise ValueError(
                f"scorer {self.name!r}: discard_below must lie in [0, 1], got {self.discard_below}"
            )

    def score(
        self,
        trajectories: torch.Tensor,
        confidence_logits: torch.Tensor,
        evidence: ScoringEvidence,
        config: ScoringConfig,
    ) -> CandidateScores:
        """Select by the thresholded minimum of the evidence map along each candidate's path."""
        from superad_planning.scoring.paths import path_min_scores
        from superad_planning.scoring.selection import select_above_threshold

        path = path_min_scores(trajectories, evidence.need_score_fn(self.name, self.evidence), config)
        return select_above_threshold(trajectories, confidence_logits, path, self.discard_below, config)
