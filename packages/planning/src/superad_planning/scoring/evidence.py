"""What a candidate scorer reads besides the candidates: the kinds of evidence and the container for them.

A scorer declares one `Evidence` kind; the caller (the app) computes exactly that and hands it over in a
`ScoringEvidence`. Map evidence arrives as a `score_fn(points_xy (B, M, 2)) -> (B, M)` in [0, 1], so this
package never imports perception; the vector map arrives as the perception head's tensors.
"""

from __future__ import annotations

import enum
from dataclasses import dataclass
from typing import TYPE_CHECKING

from superad_planning.config import ScoringConfig

# torch only in annotations: the scorer registry (read when a ScoringConfig is checked) imports this
# module, and a config must be checkable without importing torch.
if TYPE_CHECKING:
    import torch

    from superad_contracts import BEVGrid
    from superad_planning.scoring.paths import ScoreFn


class Evidence(enum.Enum):
    """The evidence a scorer needs; the app computes it from the perception output."""

    NOTHING = "nothing"
    """Confidence logits only."""
    DRIVABLE_PROB = "p_pos"
    """The drivable probability p_pos (Eq. 3) of the segmentation read-out's expected probabilities
    p-bar, read through `ScoringEvidence.score_fn`."""
    S_SAFE = "s_safe"
    """The uncertainty-aware drivable score S_safe (Eq. 4) of the read-out, read through
    `ScoringEvidence.score_fn`; from the MC p-bar when the model's sigma is used, else from softmax(mu)
    (then a strictly increasing function of p_pos)."""
    VECTOR_MAP = "vector_map"
    """The vector-map head's output with Laplace scales, as `ScoringEvidence.vector_map`."""

    @property
    def reads_map(self) -> bool:
        """Whether this evidence is a BEV score map (so the segmentation read-out must be computed)."""
        return self in (Evidence.DRIVABLE_PROB, Evidence.S_SAFE)


@dataclass
class VectorMap:
    """Predicted vector map (contracts.md, perception -> planning), batch B, E elements of P points."""

    map_points: torch.Tensor
    """(B, E, P, 2) polyline points, ego frame metres."""
    map_scale: torch.Tensor
    """(B, E, P, 2) per-axis Laplace scales b (metres, > 0)."""
    map_logits: torch.Tensor
    """(B, E, n_cls) class logits (sigmoid scores; class 0 = road boundary)."""

    def check(self, batch: int) -> None:
        """Raise ValueError unless the shapes agree with each other and with the batch size."""
        pts, scale, logits = self.map_points, self.map_scale, self.map_logits
        if pts.dim() != 4 or pts.shape[-1] != 2 or pts.shape[0] != batch:
            raise ValueError(f"VectorMap.map_points: expected ({batch}, E, P, 2), got {tuple(pts.shape)}")
        if scale.shape != pts.shape:
            raise ValueError(f"VectorMap.map_scale: expected {tuple(pts.shape)}, got {tuple(scale.shape)}")
        if logits.dim() != 3 or tuple(logits.shape[:2]) != tuple(pts.shape[:2]):
            raise ValueError(
                f"VectorMap.map_logits: expected {tuple(pts.shape[:2])} + (n_cls,), got {tuple(logits.shape)}"
            )


@dataclass
class ScoringEvidence:
    """The evidence handed to a scorer; only the part its `Evidence` kind names needs to be set."""

    score_fn: ScoreFn | None = None
    """Map evidence (`DRIVABLE_PROB`, `S_SAFE`): points (B, M, 2) -> (B, M) in [0, 1]."""
    vector_map: VectorMap | None = None
    """`VECTOR_MAP` evidence: the predicted boundaries with Laplace scales."""

    @classmethod
    def from_map(cls, score_map: torch.Tensor, grid: BEVGrid, config: ScoringConfig) -> ScoringEvidence:
        """Map evidence from a (B, H, W) map in [0, 1] on `grid`, read with `config.outside_score` and
        `config.map_sampling`, exactly as inference reads it."""
        from superad_planning.scoring.paths import map_score_fn

        return cls(score_fn=map_score_fn(score_map, grid, config.outside_score, config.map_sampling))

    def need_score_fn(self, scorer_name: str, evidence: Evidence) -> ScoreFn:
        """The score_fn, or a ValueError naming the scorer and the evidence it asked for."""
        if self.score_fn is None:
            raise ValueError(
                f"score_candidates: scorer {scorer_name!r} (evidence {evidence.value}) needs a score_fn"
            )
        return self.score_fn

    def need_vector_map(self, scorer_name: str, batch: int) -> VectorMap:
        """The vector map, shape-checked against the batch, or a ValueError naming the scorer."""
        if self.vector_map is None:
            raise ValueError(
                f"score_candidates: scorer {scorer_name!r} needs vector_map "
                "(map_points, map_scale, map_logits)"
            )
        self.vector_map.check(batch)
        return self.vector_map
