"""`seg`: candidates read S_safe (paper Eq. 4) of the segmentation read-out, with or without sigma.

One scorer for the "Seg" and "Seg Unc" rows: the read-out samples the logits with the predicted sigma
exactly when the variant trains it (the app's one rule), and is softmax(mu) otherwise. S_safe is a
strictly increasing function of p_pos, so without sigma the discard rule S_safe < t is the rule
p_pos < S_safe^-1(t); with sigma it is the same rule on the MC p-bar. The two rows therefore share the
discard rule and its threshold, and differ only in whether sigma enters.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import ClassVar

from superad_planning.scoring.evidence import Evidence
from superad_planning.scoring.map_threshold import MapThresholdScorer
from superad_planning.scoring.registry import register_scorer


@register_scorer
@dataclass(frozen=True)
class SegmentationScorer(MapThresholdScorer):
    """Path score = min S_safe along the path (and footprint); see `MapThresholdScorer`."""

    name: ClassVar[str] = "seg"
    evidence: ClassVar[Evidence] = Evidence.S_SAFE

    discard_below: float = 0.2
    """A candidate is discarded if any path sample has S_safe below this: 0.2 needs p_pos < ~0.055 at
    low entropy, a confidently non-drivable pixel (the paper's "non-drivable pixels"); an uncertain
    pixel sits near 0.5 and only lowers the candidate's rank."""
