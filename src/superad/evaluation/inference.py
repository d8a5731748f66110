"""Running a trained model over a split: chosen trajectories per token, perception metrics, pictures."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import torch
from torch.utils.data import DataLoader, Dataset
from tqdm import tqdm

from superad.config import SuperADConfig
from superad.evaluation.perception_metrics import PerceptionMetrics
from superad.modeling.driving_model import DrivingModel, DrivingOutput
from superad.modeling.precision import autocast
from superad.scene_data.batch import Batch, collate_samples
from superad.tracking.pictures import ScenePicture


@dataclass
class SplitPredictions:
    """A model's outputs on one split."""

    trajectories: dict[str, np.ndarray]
    """Token -> chosen trajectory, float32 (8, 3) ego frame."""
    perception: dict[str, float]
    """Perception metrics of the split (``PerceptionMetrics.compute``)."""
    pictures: list[ScenePicture] = field(default_factory=list)
    """Pictures of the first scenes, as many as asked for."""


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
) -> SplitPredictions:
    """Chosen trajectories for every scene of ``dataset`` plus its perception metrics.

    Deterministic given the config and ``draw``: batches come in dataset order and the planner starts
    every sample from its own fixed inference noise of that draw (``planner.inference_noise_seed``; draw
    0 is the one validation uses), so a token's plan depends neither on its batch nor on its position.
    """
    model.eval()
    loader = DataLoader(
        dataset,
        batch_size=cfg.data.eval_batch_size,
        shuffle=False,
        num_workers=cfg.data.num_workers,
        collate_fn=collate_samples,
    )
    metrics = PerceptionMetrics(cfg)
    trajectories: dict[str, np.ndarray] = {}
    shots: list[ScenePicture] = []
    for batch in tqdm(loader, desc=description, leave=False, disable=None):
        batch = batch.to(device)
        with autocast(cfg, device):
            out = model.plan(batch, draw=draw)
        chosen = out.selection.chosen.float().cpu().numpy()
        for token, traj in zip(batch.token, chosen):
            trajectories[token] = traj.astype(np.float32)
        metrics.update(out.maps, batch.bev_semantic)
        for i in range(len(batch)):
            if len(shots) < pictures:
                shots.append(picture_of(cfg, batch, out, i))
    return SplitPredictions(trajectories, metrics.compute(), shots)
