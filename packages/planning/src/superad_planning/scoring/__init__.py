"""Planner-agnostic candidate scoring and selection (paper Sec. 3.1, last paragraphs; planner-spec 3.2, 6).

One scorer per file, registered by name in `SCORERS`; `ScoringConfig.mode` picks one and
`ScoringConfig.params` overrides its fields. Built in:

- `none` (confidence.py): the candidate with the highest confidence.
- `seg` (seg.py): the S_safe map of the segmentation read-out (with sigma exactly when the model trains
  it, so "Seg" and "Seg Unc" are one scorer) read along each path (and optionally the ego footprint);
  the path score is the minimum; candidates below the scorer's `discard_below` are discarded, the rest
  ranked by the combined score (`ScoringConfig.combination`), `ScoringConfig.fallback` choosing when all
  are discarded (flagged in `all_discarded`).
- `vector_unc` (vector_unc.py): UncAD's test against predicted road boundaries; the candidates with the
  fewest violations keep their confidence, the others are discarded.

Add a scorer: a file with a frozen dataclass carrying `name`, `evidence` and `score()` (`CandidateScorer`),
decorated with `@register_scorer`, imported below (or from any module of yours).

The registry and the built-in scorers are imported with this package, so `SCORERS` is full whichever
module of it is imported first; they import no torch (it is imported inside `score()`), so a
`ScoringConfig` is checked without torch. The tensor code (paths, selection, the vector-map
violations) is imported on first use of its names (``superad_contracts.lazy``).
"""

from superad_contracts.lazy import lazy_exports
from superad_planning.scoring.evidence import Evidence, ScoringEvidence, VectorMap
from superad_planning.scoring.registry import (
    SCORERS,
    CandidateScorer,
    configured_scorer,
    register_scorer,
    score_candidates,
)

# The built-in scorers register themselves on import.
from superad_planning.scoring.confidence import ConfidenceScorer  # noqa: E402  isort: skip
from superad_planning.scoring.seg import SegmentationScorer  # noqa: E402  isort: skip
from superad_planning.scoring.vector_unc import VectorUncScorer  # noqa: E402  isort: skip

_LAZY = {
    "CandidateScores": "superad_planning.scoring.selection",
    "ScoreFn": "superad_planning.scoring.paths",
    "combine": "superad_planning.scoring.selection",
    "map_score_fn": "superad_planning.scoring.paths",
    "path_min_scores": "superad_planning.scoring.paths",
    "vector_violations": "superad_planning.scoring.boundaries",
}
__getattr__, __dir__ = lazy_exports(__name__, _LAZY)

__all__ = [
    "SCORERS",
    "CandidateScorer",
    "CandidateScores",
    "ConfidenceScorer",
    "Evidence",
    "SegmentationScorer",
    "ScoreFn",
    "ScoringEvidence",
    "VectorMap",
    "VectorUncScorer",
    "combine",
    "configured_scorer",
    "map_score_fn",
    "path_min_scores",
    "register_scorer",
    "score_candidates",
    "vector_violations",
]
