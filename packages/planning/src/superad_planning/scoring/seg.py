"""`seg`: candidates read the drivable probability p_pos of the segmentation read-out."""

from __future__ import annotations

from dataclasses import dataclass
from typing import ClassVar

from superad_planning.scoring.evidence import Evidence
from superad_planning.scoring.map_threshold import MapThresholdScorer
from superad_planning.scoring.registry import register_scorer


@register_scorer
@dataclass(frozen=True)
class DrivableScorer(MapThresholdScorer):
    """Path score = min drivable probability along the path; see `MapThresholdScorer`."""

    name: ClassVar[str] = "seg"
    evidence: ClassVar[Evidence] = Evidence.DRIVABLE_PROB

    discard_below: float = 0.5
    """A candidate is discarded if any path sample has drivable probability below this (the map calls
    that pixel non-drivable)."""
