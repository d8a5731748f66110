"""The training loss L_total = L_BEV + L_lane + L_planning (paper Sec. 3.4) from the packages' losses.

Not the sweep ``Objective`` (``superad.sweeps.objective``: what a trial maximises); this is what the
optimiser minimises. ``TrainingLoss(output, batch, model)`` returns the unweighted terms that this
variant trains (a term whose lambda is 0 is not computed); ``total`` weighs and sums them. Term names
are the config's lambda names (``perc``, ``focal``, ``dice``, ``det``, ``vector``, ``cls``, ``traj``,
``traj_all``, ``rank``, ``comfort``, ``intent``, ``center``), so the logged ``train/<term>`` and the NaN
guard's message name the same thing as ``loss.<term>``.

Planning terms are summed over the decoder layers (deep supervision, as DiffusionDrive). With a scorer
that reads a map (``seg``) the classification and ranking terms use the combined score
sigmoid(c) * s, where s is each candidate's minimum map score along its path, read from the predicted map
without gradient: the planner learns to rank candidates the way inference selects them. Every candidate
is regressed (``traj_all``, weighted by its anchor's nearness to the expert), and the candidate that
inference would select (argmax of that combined score) pays the comfort term on the last layer.
"""

from __future__ import annotations

import torch
from torch import nn

from superad.config import SuperADConfig, uses_sigma
from superad.config.schema import TERM_NAMES
from superad.modeling.driving_model import DrivingModel, DrivingOutput
from superad.scene_data.batch import Batch
from superad_losses import (
    BEVLossWeights,
    BEVPrediction,
    BEVTargets,
    VectorMapPrediction,
    VectorMapTargets,
    bev_loss,
)
from superad_losses.comfort import comfort_loss
from superad_losses.planning import (
    center_loss,
    cls_loss,
    combined_logits,
    intent_loss,
    positive_candidate_index,
    rank_loss,
    soft_traj_loss,
    traj_loss,
)
from superad_planning.scoring import path_min_scores

#: Every term, in the order they are computed and logged.
TERMS = TERM_NAMES
#: superad_losses.bev_loss names -> our lambda names (its "map" terms are our "vector").
_BEV_NAMES = {"map": "vector", "map_nll": "vector_nll", "map_cls": "vector_cls"}


def active_terms(cfg: SuperADConfig) -> tuple[str, ...]:
    """The terms this config trains: lambda > 0 and, for vector/intent/center, the variant's switch on."""
    enabled = {
        "vector": cfg.variant.vector_map,
        "intent": cfg.variant.lane_regularization,
        "center": cfg.variant.lane_regularization,
    }
    return tuple(t for t in TERMS if getattr(cfg.loss, t) > 0 and enabled.get(t, True))


class TrainingLoss(nn.Module):
    """Weighted sum of the active loss terms of one config (no parameters of its own)."""

    def __init__(self, cfg: SuperADConfig) -> None:
        super().__init__()
        self.cfg = cfg
        self.terms = active_terms(cfg)
        if not self.terms:
            raise ValueError("loss: every lambda is 0 (or switched off by the variant); nothing to train")

    def forward(self, output: DrivingOutput, batch: Batch, model: DrivingModel) -> dict[str, torch.Tensor]:
        """Unweighted active terms (scalars) of one batch, plus diagnostics named ``<term>_<part>``.

        Only the names in ``self.terms`` enter ``total``; the diagnostics (``det_cls``, ``det_box``,
        ``vector_nll``, ``vector_cls``) are the parts of ``det`` and ``vector``, logged for inspection.
        """
        p, w = output.perception, self.cfg.loss
        weights = BEVLossWeights(
            perc=w.perc if "perc" in self.terms else 0.0,
            focal=w.focal if "focal" in self.terms else 0.0,
            dice=w.dice if "dice" in self.terms else 0.0,
            det=w.det if "det" in self.terms else 0.0,
            map=w.vector if "vector" in self.terms else 0.0,
            seg_class_weights=tuple(w.seg_class_weights),
        )
        pred = BEVPrediction(
            seg_mu=p.seg_mu,
            seg_sigma=p.seg_sigma if uses_sigma(self.cfg) else None,
            det_boxes=p.det_boxes,
            det_logits=p.det_logits,
            map=VectorMapPrediction(p.map_points, p.map_scale, p.map_logits),
        )
        target = BEVTargets(
            bev_semantic=batch.bev_semantic,
            agent_boxes=batch.agent_boxes,
            agent_mask=batch.agent_mask,
            map=VectorMapTargets(batch.map_polylines, batch.map_labels, batch.map_mask),
        )
        bev = bev_loss(pred, target, weights, samples=self.cfg.perception.mc_samples)
        terms = {_BEV_NAMES.get(k, k): v for k, v in bev.items() if k != "total"}
        terms.update(self._planning(output, batch, model))
        order = [t for t in TERMS if t in terms] + sorted(k for k in terms if k not in TERMS)
        return {k: terms[k] for k in order}

    def total(self, terms: dict[str, torch.Tensor]) -> torch.Tensor:
        """sum over the active terms of lambda_t * term_t (diagnostics excluded)."""
        return torch.stack([getattr(self.cfg.loss, name) * terms[name] for name in self.terms]).sum()

    def _planning(self, output: DrivingOutput, batch: Batch, model: DrivingModel) -> dict[str, torch.Tensor]:
        expert = batch.trajectory
        lane_follow = batch.lane_follow
        positive = positive_candidate_index(model.planner.anchors, expert)
        score_fn = model.evidence(output.perception, output.maps).score_fn
        weight = self.cfg.planner.scoring.safety_weight
        rows = torch.arange(expert.shape[0], device=expert.device)
        sums: dict[str, torch.Tensor] = {}

        def add(name: str, value: torch.Tensor) -> None:
            sums[name] = sums[name] + value if name in sums else value

        for layer in output.planner.layers:
            trajectories, logits = layer.trajectories, layer.confidence_logits
            path = None
            if score_fn is not None:
                with torch.no_grad():
                    path = path_min_scores(trajectories.detach(), score_fn, self.cfg.planner.scoring)
            cls_positive = positive
            if self.cfg.loss.cls_target == "candidate":
                cls_positive = positive_candidate_index(trajectories.detach(), expert)
            if "cls" in self.terms:
                add("cls", cls_loss(logits, cls_positive, path, weight))
            if "traj" in self.terms:
                add("traj", traj_loss(trajectories, expert, positive))
            if "traj_all" in self.terms:
                add(
                    "traj_all",
                    soft_traj_loss(
                        trajectories, expert, model.planner.anchors, self.cfg.loss.traj_all_temperature
                    ),
                )
            if "rank" in self.terms:
                add("rank", rank_loss(logits, trajectories, expert, path, weight))
            # Eq. 5-6 over every candidate: each predicted pose is matched to its nearest expert pose, so a
            # mode that overtakes is judged by the expert poses it is near, not by the positive's.
            cand_xy = trajectories[..., :2]
            if "intent" in self.terms:
                add("intent", intent_loss(cand_xy, layer.intent_logits, expert[..., :2], lane_follow))
            if "center" in self.terms:
                if batch.centerline_segments is None or batch.centerline_segment_mask is None:
                    raise ValueError("L_center needs the batch's centerline_segments (scene_data.dataset)")
                add(
                    "center",
                    center_loss(
                        cand_xy,
                        expert[..., :2],
                        lane_follow,
                        batch.centerline_segments,
                        batch.centerline_segment_mask,
                    ),
                )
        if "comfort" in self.terms:
            # After the loop `path` holds the last layer's path scores, the ones inference selects with.
            last = output.planner.layers[-1]
            with torch.no_grad():
                selected = combined_logits(last.confidence_logits, path, weight).argmax(dim=1)
            sums["comfort"] = comfort_loss(
                last.trajectories[rows, selected], batch.ego_status, self.cfg.planner.kinematics.dt
            )
        return {name: sums[name] for name in TERMS if name in sums}
