"""The end-to-end driving model: ``BEVPerception`` feeding ``DiffusionPlanner``, scored per the variant.

The models live in the packages; this module only wires them: the perception tensors become planner
inputs (contracts.md, perception -> planning), the segmentation read-out (``uncertainty_maps``: p-bar,
p_pos, H_group, S_safe) is computed once per batch and carried on the output, and the candidates are
selected by the registered scorer of ``planner.scoring.mode``, which says which evidence it reads
(``superad_planning.scoring.Evidence``): a map of the read-out, the predicted vector map, or nothing.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np
import torch
from torch import nn

from superad.config import SuperADConfig, uses_sigma
from superad.scene_data.batch import Batch, images_to_float
from superad_perception import BEVPerception, PerceptionOutput
from superad_perception.uncertainty import UncertaintyMaps, uncertainty_maps
from superad_planning.model import DiffusionPlanner, PlannerInputs, PlannerOutput
from superad_planning.scoring import CandidateScorer, CandidateScores, Evidence, ScoringEvidence, VectorMap

#: The read-out map each map evidence kind names.
_MAP_OF: dict[Evidence, Callable[[UncertaintyMaps], torch.Tensor]] = {
    Evidence.DRIVABLE_PROB: lambda maps: maps.p_pos,
    Evidence.S_SAFE: lambda maps: maps.s_safe,
}


@dataclass
class DrivingOutput:
    """Everything one forward pass produces, batch B (ego frame)."""

    perception: PerceptionOutput
    """Perception tensors (BEV features, seg mu/sigma, detections, vector map)."""
    planner: PlannerOutput
    """Candidates (B, K, 8, 3), confidence logits (B, K), intent logits (B, K, 8), per-layer outputs."""
    selection: CandidateScores | None = None
    """Inference only: the chosen trajectory (B, 8, 3) and the per-candidate scores behind it."""
    maps: UncertaintyMaps | None = None
    """The batch's one segmentation read-out (``DrivingModel.read_out``): always at inference (the
    planner, metrics and pictures all read it); in training only when the scorer reads a map (the loss's
    path scores); else None."""


class DrivingModel(nn.Module):
    """Camera images -> BEV perception -> truncated-diffusion candidates -> the scorer's selection."""

    def __init__(self, cfg: SuperADConfig, anchors: np.ndarray) -> None:
        super().__init__()
        self.cfg = cfg
        self.perception = BEVPerception(cfg.perception)
        self.planner = DiffusionPlanner(cfg.planner, cfg.perception.grid, anchors)
        self.scorer: CandidateScorer = cfg.planner.scoring.scorer()

    def perceive(self, batch: Batch) -> PerceptionOutput:
        """Perception on the batch's uint8 images, intrinsics and extrinsics."""
        images = images_to_float(batch.images)
        return self.perception(images, batch.intrinsics, batch.cam_to_ego)

    def planner_inputs(self, batch: Batch, perception: PerceptionOutput) -> PlannerInputs:
        """The contracts.md perception -> planning tensors plus the ego status."""
        return PlannerInputs(
            bev_features=perception.bev_features,
            agent_queries=perception.agent_queries,
            ego_status=batch.ego_status,
        )

    def forward(self, batch: Batch, generator: torch.Generator | None = None) -> DrivingOutput:
        """Training pass: perception, then one planner decoder call on noised anchors (plus the read-out
        when the scorer reads a map, for the loss's path scores)."""
        perception = self.perceive(batch)
        planner = self.planner.forward_train(self.planner_inputs(batch, perception), generator)
        maps = self.read_out(perception) if self.scorer.evidence.reads_map else None
        return DrivingOutput(perception, planner, maps=maps)

    def read_out(self, perception: PerceptionOutput) -> UncertaintyMaps:
        """The segmentation read-out (Eq. 2-4) of a batch: the one call of ``uncertainty_maps``.

        sigma enters when ``uses_sigma(cfg)``; the MC noise is seeded by the config (a fresh generator
        per batch on the maps' device), so a run is reproducible. No gradient flows through it: it
        weights candidates and is reported, it is not trained through.
        """
        with torch.no_grad():
            sigma = perception.seg_sigma.float() if uses_sigma(self.cfg) else None
            return uncertainty_maps(
                perception.seg_mu.float(),
                sigma,
                samples=self.cfg.perception.mc_samples,
                generator=torch.Generator(device=perception.seg_mu.device).manual_seed(self.cfg.seed),
                drivable=self.cfg.perception.drivable_classes,
            )

    def evidence(self, perception: PerceptionOutput, maps: UncertaintyMaps | None) -> ScoringEvidence:
        """The evidence the configured scorer declares, from the batch's perception and read-out."""
        kind = self.scorer.evidence
        if kind.reads_map:
            if maps is None:
                raise ValueError(f"scorer {self.scorer.name!r} reads {kind.value}: pass the batch's read-out")
            return ScoringEvidence.from_map(_MAP_OF[kind](maps), self.planner.grid, self.cfg.planner.scoring)
        if kind is Evidence.VECTOR_MAP:
            p = perception
            return ScoringEvidence(vector_map=VectorMap(p.map_points, p.map_scale, p.map_logits))
        return ScoringEvidence()

    @torch.no_grad()
    def select(
        self,
        batch: Batch,
        perception: PerceptionOutput,
        maps: UncertaintyMaps | None,
        generator: torch.Generator | None = None,
        draw: int = 0,
        steps: int | None = None,
    ) -> tuple[PlannerOutput, CandidateScores]:
        """Truncated DDIM from the anchors and candidate selection by the configured scorer; the start
        noise is the planner's own of ``draw`` unless a ``generator`` draws it afresh; ``steps``
        overrides ``planner.inference_steps``."""
        return self.planner.plan(
            self.planner_inputs(batch, perception),
            self.evidence(perception, maps),
            generator=generator,
            steps=steps,
            draw=draw,
        )

    @torch.no_grad()
    def plan(
        self,
        batch: Batch,
        generator: torch.Generator | None = None,
        draw: int = 0,
        steps: int | None = None,
    ) -> DrivingOutput:
        """Inference: perception, the read-out, then ``select``; ``selection.chosen`` is the driven
        trajectory (B, 8, 3) and ``maps`` the read-out that metrics and pictures use."""
        if generator is None:
            return self.plan_draws(batch, (draw,), steps)[0]
        perception = self.perceive(batch)
        maps = self.read_out(perception)
        planner, selection = self.select(batch, perception, maps, generator, draw, steps)
        return DrivingOutput(perception, planner, selection, maps)

    @torch.no_grad()
    def plan_draws(self, batch: Batch, draws: Sequence[int], steps: int | None = None) -> list[DrivingOutput]:
        """``plan`` for several inference-noise draws of the planner's own noise: perception and the
        read-out run once (they do not depend on the draw), then ``select`` once per draw; the outputs
        share the perception and maps."""
        perception = self.perceive(batch)
        maps = self.read_out(perception)
        return [
            DrivingOutput(perception, *self.select(batch, perception, maps, None, d, steps), maps)
            for d in draws
        ]
