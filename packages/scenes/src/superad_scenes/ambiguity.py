"""Boundary ambiguity of a scene's ground: worn or missing markings and soft road edges.

Drawn per scene (``draw_ambiguity``), applied by the renderer to the ground texture, and labelled in the
BEV visibility target (``superad_scenes.visibility``): the truth stays where the map says, only how well
the cameras can tell it changes.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from superad_scenes.config import DegradationConfig


@dataclass(frozen=True)
class Ambiguity:
    """How ambiguous one scene's painted and physical boundaries look."""

    marking_wear: float = 0.0
    """In [0, 1]: the share of dashes that are missing, and how far every marking's paint fades towards
    the asphalt colour (1 would be no paint at all)."""
    edge_softness_m: float = 0.0
    """Gaussian sigma (metres) over which asphalt, walkways and terrain blend at their edges; 0 = crisp."""
    seed: int = 0
    """Seed of the per-dash draws (which dashes are worn away)."""

    def __post_init__(self) -> None:
        if not 0.0 <= self.marking_wear <= 1.0:
            raise ValueError(f"Ambiguity.marking_wear must be in [0, 1], got {self.marking_wear}")
        if self.edge_softness_m < 0.0:
            raise ValueError(f"Ambiguity.edge_softness_m must be >= 0, got {self.edge_softness_m}")

    def tags(self) -> dict[str, float]:
        """The scene metadata entries that record it."""
        return {
            "marking_wear": round(self.marking_wear, 4),
            "edge_softness_m": round(self.edge_softness_m, 4),
        }


#: A scene with crisp edges and fresh paint.
CRISP = Ambiguity()


def draw_ambiguity(rng: np.random.Generator, cfg: DegradationConfig) -> Ambiguity:
    """One scene's ambiguity: crisp with probability ``1 - ambiguous_fraction``, else wear and softness
    drawn uniformly from their ranges. Always the same four draws, so the rng's stream does not depend on
    the outcome."""
    ambiguous = rng.random() < cfg.ambiguous_fraction
    wear = float(rng.uniform(*cfg.marking_wear))
    soft = float(rng.uniform(*cfg.edge_softness_m))
    seed = int(rng.integers(0, 2**31 - 1))
    return Ambiguity(wear, soft, seed) if ambiguous else Ambiguity(0.0, 0.0, seed)
