"""`vector_unc`: UncAD's test against predicted road boundaries with Laplace scales (planner-spec 3.2).

Per candidate, violations = (number of confident boundary polylines the path crosses or passes closer
than `crossing_distance`) + 1 if it has an uncertain map collision: some path sample w lies inside a
boundary point's Laplace ellipse ((w - mu)^2 / b^2 summed over x, y <= 1) with
NLL = sum_j log(2 b_j) + |w_j - mu_j| / b_j below `nll_threshold`. The candidates with the fewest
violations keep their confidence, the others are discarded. Agent collisions (UncAD's third term) need
predicted agent futures, which this planner does not have, so they are left out.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING, ClassVar

from superad_planning.config import ScoringConfig
from superad_planning.scoring.evidence import Evidence, ScoringEvidence
from superad_planning.scoring.registry import register_scorer

# torch, the tensor helpers and the violation count (boundaries.py) are imported inside score(): the
# registry is filled when the scoring package loads, and ScoringConfig checks its mode against it, so
# registering must not import torch.
if TYPE_CHECKING:
    import torch

    from superad_planning.scoring.selection import CandidateScores


@register_scorer
@dataclass(frozen=True)
class VectorUncScorer:
    """UncAD's rule-based test; the fields are its thresholds (UncAD's values where it has them)."""

    name: ClassVar[str] = "vector_unc"
    evidence: ClassVar[Evidence] = Evidence.VECTOR_MAP

    boundary_class: int = 0
    """The map class index of road boundaries (contracts.md: 0)."""
    score_threshold: float = 0.5
    """Boundaries with sigmoid(logit) below this are ignored (UncAD SparseDrive: 0.5)."""
    nll_threshold: float = 2.5
    """A candidate has an uncertain map collision if a path sample inside a boundary point's Laplace
    ellipse has NLL below this (UncAD: 2.5)."""
    path_step_m: float = 1.0
    """Sample spacing (metres) along paths for the ellipse and near-pass tests; coarser than
    `ScoringConfig.path_step_m` because boundary crossings are caught exactly by segment intersection."""
    crossing_distance: float = 1.4
    """A path passing a boundary polyline closer than this (metres) counts as crossing it."""
    min_laplace_scale: float = 1e-3
    """Laplace scales are clamped to at least this (metres) before division."""

    def __post_init__(self) -> None:
        if not self.path_step_m > 0:
            raise ValueError(f"scorer 'vector_unc': path_step_m must be > 0, got {self.path_step_m}")
        if not 0.0 <= self.score_threshold <= 1.0:
            raise ValueError(
                f"scorer 'vector_unc': score_threshold must lie in [0, 1], got {self.score_threshold}"
            )

    def score(
        self,
        trajectories: torch.Tensor,
        confidence_logits: torch.Tensor,
        evidence: ScoringEvidence,
        config: ScoringConfig,
    ) -> CandidateScores:
        """Keep the candidates with the fewest violations; the most confident of them is chosen."""
        import torch

        from superad_planning.scoring.boundaries import vector_violations
        from superad_planning.scoring.selection import (
            CandidateScores,
            confidence_only,
            gather,
            mask_discarded,
            masked_argmax,
        )

        vector_map = evidence.need_vector_map(self.name, trajectories.shape[0])
        violations = vector_violations(trajectories, vector_map, self, config.max_samples_per_segment)
        valid = violations == violations.amin(dim=1, keepdim=True)
        raw = confidence_only(confidence_logits, config)
        scores, index = mask_discarded(raw, valid, config), masked_argmax(raw, valid)
        empty = torch.zeros(trajectories.shape[0], dtype=torch.bool, device=trajectories.device)
        return CandidateScores(
            gather(trajectories, index), index, scores, valid, empty, violations=violations
        )
