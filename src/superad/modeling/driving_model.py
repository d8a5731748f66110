"""The end-to-end driving model: ``BEVPerception`` feeding ``DiffusionPlanner``, scored per the variant.

The models live in the packages; this module only wires them: the perception tensors become planner
inputs (contracts.md, perception -> planning), and at inference the variant's scoring mode picks the
candidate through a score map built from the segmentation read-out (``seg``: deterministic drivable
probability; ``seg_unc``: S_safe) or through the predicted vector map (``vector_unc``).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
import torch
from torch import nn

from superad.config import SuperADConfig
from superad.scene_data.batch import Batch, images_to_float
from superad_perception import BEVPerception, PerceptionOutput
from superad_perception.uncertainty import uncertainty_maps
from superad_planning.model import DiffusionPlanner, PlannerInputs, PlannerOutput
from superad_planning.scoring import CandidateScores, map_score_fn
from superad_planning.vector_scoring import VectorMap


@dataclass
class DrivingOutput:
    """Everything one forward pass produces, batch B (ego frame)."""

    perception: PerceptionOutput
    """Perception tensors (BEV features, seg mu/sigma, detections, vector map)."""
    planner: PlannerOutput
    """Candidates (B, K, 8, 3), confidence logits (B, K), intent logits (B, K, 8), per-layer outputs."""
    selection: CandidateScores | None = None
    """Inference only: the chosen trajectory (B, 8, 3) and the per-candidate scores behind it."""


class DrivingModel(nn.Module):
    """Camera images -> BEV perception -> truncated-diffusion candidates -> variant-specific selection."""

    def __init__(self, cfg: SuperADConfig, anchors: np.ndarray) -> None:
        super().__init__()
        self.cfg = cfg
        self.perception = BEVPerception(cfg.perception)
        self.planner = DiffusionPlanner(cfg.planner, cfg.perception.grid, anchors)

    def perceive(self, batch: Batch) -> PerceptionOutput:
        """Perception on the batch's uint8 images, intrinsics and extrinsics."""
        images = images_to_float(batch["images"])
        return self.perception(images, batch["intrinsics"], batch["cam_to_ego"])

    def planner_inputs(self, batch: Batch, perception: PerceptionOutput) -> PlannerInputs:
        """The contracts.md perception -> planning tensors plus the ego status."""
        return PlannerInputs(
            bev_features=perception.bev_features,
            agent_queries=perception.agent_queries,
            ego_status=batch["ego_status"],
        )

    def forward(self, batch: Batch, generator: torch.Generator | None = None) -> DrivingOutput:
        """Training pass: perception, then one planner decoder call on noised anchors."""
        perception = self.perceive(batch)
        planner = self.planner.forward_train(self.planner_inputs(batch, perception), generator)
        return DrivingOutput(perception, planner)

    def score_map(self, perception: PerceptionOutput) -> torch.Tensor | None:
        """The variant's drivable score map (B, H, W) in [0, 1], or None for ``none`` / ``vector_unc``.

        ``seg``: the deterministic drivable probability p_pos of softmax(mu); ``seg_unc``: S_safe from the
        MC expected probabilities (Eq. 2-4), its noise seeded by the config so a run is reproducible. No
        gradient flows through it: it weights candidates, it is not trained through the planner.
        """
        mode = self.cfg.planner.scoring.mode
        if mode not in ("seg", "seg_unc"):
            return None
        with torch.no_grad():
            sigma = perception.seg_sigma.float() if mode == "seg_unc" else None
            maps = uncertainty_maps(
                perception.seg_mu.float(),
                sigma,
                samples=self.cfg.perception.mc_samples,
                generator=torch.Generator(device=perception.seg_mu.device).manual_seed(self.cfg.seed),
                drivable=self.cfg.perception.drivable_classes,
            )
        return maps.s_safe if mode == "seg_unc" else maps.p_pos

    def score_fn(self, score_map: torch.Tensor) -> Callable[[torch.Tensor], torch.Tensor]:
        """Planner-facing ``score_fn(points (B, M, 2)) -> (B, M)`` reading ``score_map`` as inference does."""
        scoring = self.cfg.planner.scoring
        return map_score_fn(score_map, self.planner.grid, scoring.outside_score, scoring.map_sampling)

    @torch.no_grad()
    def select(
        self, batch: Batch, perception: PerceptionOutput, generator: torch.Generator | None = None
    ) -> tuple[PlannerOutput, CandidateScores]:
        """Truncated DDIM from the anchors and candidate selection by the variant's scoring mode."""
        vector_map = None
        if self.cfg.planner.scoring.mode == "vector_unc":
            vector_map = VectorMap(perception.map_points, perception.map_scale, perception.map_logits)
        return self.planner.plan(
            self.planner_inputs(batch, perception),
            vector_map=vector_map,
            generator=generator,
            score_map=self.score_map(perception),
        )

    @torch.no_grad()
    def plan(self, batch: Batch, generator: torch.Generator | None = None) -> DrivingOutput:
        """Inference: perception, then ``select``; ``selection.chosen`` is the driven trajectory (B, 8, 3)."""
        perception = self.perceive(batch)
        planner, selection = self.select(batch, perception, generator)
        return DrivingOutput(perception, planner, selection)
