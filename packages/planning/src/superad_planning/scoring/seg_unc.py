"""`seg_unc`: candidates read S_safe, the uncertainty-aware drivable score (paper Eq. 4)."""

from __future__ import annotations

from dataclasses import dataclass
from typing import ClassVar

from superad_planning.scoring.evidence import Evidence
from superad_planning.scoring.map_threshold import MapThresholdScorer
from superad_planning.scoring.registry import register_scorer


@register_scorer
@dataclass(frozen=True)
class SafeScorer(MapThresholdScorer):
    """Path score = min S_safe along the path; see `MapThresholdScorer`."""

    name: ClassVar[str] = "seg_unc"
    evidence: ClassVar[Evidence] = Evidence.S_SAFE

    discard_below: float = 0.2
    """A candidate is discarded if any path sample has S_safe below this. S_safe < 0.2 needs
    p_pos < ~0.055 with low entropy, i.e. confidently non-drivable; uncertain pixels sit near 0.5."""
