"""Running a trained model over a split: chosen trajectories per token, perception metrics, pictures."""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np
import torch
from torch.utils.data import DataLoader, Dataset
from tqdm import tqdm

from superad.config import SuperADConfig
from superad.evaluation.perception_metrics import PerceptionMetrics
from superad.evaluation.uncertainty_report import UncertaintyReport, UncertaintyResult
from superad.modeling.driving_model import DrivingModel, DrivingOutput
from superad.modeling.precision import autocast
from superad.scene_data.batch import Batch, collate_samples
from superad.tracking.pictures import ScenePicture
from superad_contracts import SceneSample


@dataclass
class SplitPredictions:
    """A model's outputs on one split."""

    trajectories: dict[str, np.ndarray]
    """Token -> chosen trajectory, float32 (8, 3) ego frame."""
    perception: dict[str, float]
    """Perception metrics of the split (``PerceptionMetrics.compute``)."""
    pictures: list[ScenePicture] = field(default_factory=list)
    """Pictures of the first scenes, as many as asked for."""
    uncertainty: UncertaintyResult | None = None
    """The split's uncertainty-quality report, when asked for."""
    chosen_index: dict[str, int] = field(default_factory=dict)
    """Token -> index of the chosen candidate (which anchor the plan came from)."""


def collate_with_severity(samples: Sequence[SceneSample]) -> tuple[Batch, list[float]]:
    """The batch and each scene's degradation severity (metadata ``severity``; NaN where absent, as for
    real logs): the report's strata need it, the model's Batch does not carry metadata."""
    return collate_samples(samples), [float(s.metadata.get("severity", math.nan)) for s in samples]


def picture_of(cfg: SuperADConfig, batch: Batch, out: DrivingOutput, i: int) -> ScenePicture:
    """The picture data of sample ``i`` of a batch (``out`` from ``DrivingModel.plan``, whose read-out
    ``out.maps`` it draws)."""
    if out.maps is None or out.selection is None:
        raise ValueError("picture_of: needs an inference output (DrivingModel.plan) with its read-out")
    maps = out.maps
    grid = cfg.perception.grid
    return ScenePicture(
        token=batch.token[i],
        images=batch.images[i].cpu().numpy(),
        bev_target=batch.bev_semantic[i].cpu().numpy(),
        bev_pred=maps.p_bar[i].argmax(0).cpu().numpy(),
        s_safe=maps.s_safe[i].float().cpu().numpy(),
        entropy=maps.entropy[i].float().cpu().numpy(),
        candidates=out.planner.trajectories[i].float().cpu().numpy(),
        chosen=out.selection.chosen[i].float().cpu().numpy(),
        expert=batch.trajectory[i].cpu().numpy(),
        extent=(grid.x_min, grid.x_max, grid.y_min, grid.y_max),
        caption=f"variant {cfg.variant.name}, scoring {cfg.planner.scoring.mode}",
    )


@torch.no_grad()
def predict_split(
    model: DrivingModel,
    dataset: Dataset,
    cfg: SuperADConfig,
    *,
    pictures: int = 0,
    device: torch.device | str = "cpu",
    description: str = "predict",
    draw: int = 0,
    uncertainty_scenes: int | None = None,
    steps: int | None = None,
) -> SplitPredictions:
    """Chosen trajectories for every scene of ``dataset`` plus its perception metrics, and with
    ``uncertainty_scenes`` set the uncertainty-quality report keeping that many scenes' maps.

    Deterministic given the config and ``draw``: batches come in dataset order and the planner starts
    every sample from its own fixed inference noise of that draw (``planner.inference_noise_seed``; draw
    0 is the one validation uses), so a token's plan depends neither on its batch nor on its position.
    ``steps`` overrides the config's number of DDIM steps (``planner.inference_steps``).
    """
    (preds,) = predict_split_draws(
        model,
        dataset,
        cfg,
        draws=(draw,),
        pictures=pictures,
        device=device,
        description=description,
        uncertainty_scenes=uncertainty_scenes,
        steps=steps,
    )
    return preds


@torch.no_grad()
def predict_split_draws(
    model: DrivingModel,
    dataset: Dataset,
    cfg: SuperADConfig,
    *,
    draws: Sequence[int],
    pictures: int = 0,
    device: torch.device | str = "cpu",
    description: str = "predict",
    uncertainty_scenes: int | None = None,
    steps: int | None = None,
) -> list[SplitPredictions]:
    """``predict_split`` for several inference-noise ``draws`` in one pass over the split: each batch is
    loaded, perceived and read out once, then planned once per draw (perception and the read-out do not
    depend on the draw, so every draw's plans are those ``predict_split(draw=d)`` gives). Pictures and the
    uncertainty report come with the first draw's predictions; the perception metrics are every draw's.
    """
    if not draws:
        raise ValueError("predict_split_draws: needs at least one draw")
    model.eval()
    loader = DataLoader(
        dataset,
        batch_size=cfg.data.eval_batch_size,
        shuffle=False,
        num_workers=cfg.data.num_workers,
        collate_fn=collate_with_severity,
    )
    metrics = PerceptionMetrics(cfg)
    report = (
        None
        if uncertainty_scenes is None
        else UncertaintyReport(cfg.perception.grid, cfg.perception.drivable_classes, uncertainty_scenes)
    )
    trajectories: list[dict[str, np.ndarray]] = [{} for _ in draws]
    chosen_index: list[dict[str, int]] = [{} for _ in draws]
    shots: list[ScenePicture] = []
    for batch, severity in tqdm(loader, desc=description, leave=False, disable=None):
        batch = batch.to(device)
        with autocast(cfg, device):
            outs = model.plan_draws(batch, draws, steps)
        perception, maps = outs[0].perception, outs[0].maps
        for out, plans, picks in zip(outs, trajectories, chosen_index):
            chosen = out.selection.chosen.float().cpu().numpy()
            for token, traj, index in zip(batch.token, chosen, out.selection.chosen_index.tolist()):
                plans[token] = traj.astype(np.float32)
                picks[token] = int(index)
        metrics.update(maps, batch.bev_semantic)
        if report is not None:
            report.update(
                maps.p_pos,
                perception.seg_mu,
                perception.seg_sigma,
                batch.bev_semantic,
                batch.bev_visibility,
                severity,
                batch.token,
            )
        for i in range(len(batch)):
            if len(shots) < pictures:
                shots.append(picture_of(cfg, batch, outs[0], i))
    perception_metrics = metrics.compute()
    return [
        SplitPredictions(
            plans,
            dict(perception_metrics),
            shots if k == 0 else [],
            report.compute() if report is not None and k == 0 else None,
            chosen_index=picks,
        )
        for k, (plans, picks) in enumerate(zip(trajectories, chosen_index))
    ]
