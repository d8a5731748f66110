"""The end-of-training evaluation: every eval split scored with the NAVSIM protocol, beside the baselines.

Produces the ``<split>/<METRIC>`` metrics of ``TrainResult``, logs them to the run, and adds the results
table (model, constant velocity, PDM-Closed and human rows per split; MLflow table + CSV), PNG pictures
of a few validation scenes, and the best checkpoint as artifacts.
"""

from __future__ import annotations

import math
import tempfile
import time
from pathlib import Path

import mlflow
import pandas as pd
import torch
from mlflow.tracking import MlflowClient

from superad.checkpoints import read_checkpoint
from superad.config import SuperADConfig
from superad.evaluation.inference import SplitPredictions, predict_split
from superad.evaluation.split_scorer import SplitScorer
from superad.lightning_module import SuperADModule
from superad.scene_data.datamodule import SceneDataModule
from superad.tracking.mlflow_run import log_results_table, tracking_uri
from superad.tracking.pictures import render_scene

#: The row label of the trained model in results tables.
MODEL_ROW = "model"


def load_module(checkpoint: Path, device: torch.device | str = "cpu") -> SuperADModule:
    """A trained module from a checkpoint (its hyperparameters hold the config and anchors).

    Raises FileNotFoundError or ``CheckpointError`` naming the file when it cannot be used.
    """
    content = read_checkpoint(checkpoint, map_location=device)
    module = SuperADModule(**content["hyper_parameters"])
    module.load_state_dict(content["state_dict"])
    module.to(device)
    module.eval()
    return module


def evaluate_splits(
    module: SuperADModule,
    datamodule: SceneDataModule,
    scorer: SplitScorer,
    splits: tuple[str, ...],
    *,
    pictures_split: str | None = None,
) -> tuple[dict[str, float], pd.DataFrame, SplitPredictions | None]:
    """Score the model on ``splits`` of ``datamodule`` with ``scorer``: (metrics ``<split>/<METRIC>``,
    results table, predictions of ``pictures_split`` when it is given, with ``eval.num_pictures``
    pictures)."""
    cfg = module.cfg
    metrics: dict[str, float] = {}
    rows: list[dict[str, object]] = []
    shown: SplitPredictions | None = None
    for split in splits:
        n_pics = cfg.eval.num_pictures if split == pictures_split else 0
        preds = predict_split(
            module.model, datamodule.dataset(split), cfg, pictures=n_pics, description=split
        )
        if split == pictures_split:
            shown = preds
        scores = scorer.score(split, preds.trajectories)
        for name, value in {**scores, **preds.perception}.items():
            metrics[f"{split}/{name}"] = float(value)
        rows.append({"split": split, "method": MODEL_ROW, **scores, **preds.perception})
        for method, baseline in scorer.baselines(split).items():
            rows.append({"split": split, "method": method, **baseline})
    if pictures_split is not None and shown is None:
        shown = predict_split(
            module.model,
            datamodule.dataset(pictures_split),
            cfg,
            pictures=cfg.eval.num_pictures,
            description="pictures",
        )
    return metrics, pd.DataFrame(rows), shown


def evaluate_and_log(
    cfg: SuperADConfig, run_id: str, checkpoint: Path, datamodule: SceneDataModule, scorer: SplitScorer
) -> dict[str, float]:
    """Log ``checkpoint``, then evaluate it on ``cfg.eval.splits`` and log metrics, table and pictures.

    The checkpoint goes first so that an evaluation that fails (a read-only or full disk, a bad cache)
    never loses the trained model.
    """
    client = MlflowClient(tracking_uri(cfg))
    if cfg.logging.log_checkpoint:
        client.log_artifact(run_id, str(checkpoint), "checkpoints")
    module = load_module(checkpoint)
    metrics, table, shown = evaluate_splits(
        module, datamodule, scorer, cfg.eval.splits, pictures_split=cfg.eval.val_split
    )
    finite = {k: v for k, v in metrics.items() if math.isfinite(v)}
    items = sorted(finite.items())
    now = int(time.time() * 1000)
    for start in range(0, len(items), 500):
        chunk = [mlflow.entities.Metric(k, v, now, 0) for k, v in items[start : start + 500]]
        client.log_batch(run_id, metrics=chunk)
    log_results_table(cfg, run_id, table, "results")
    with tempfile.TemporaryDirectory() as tmp:
        for i, pic in enumerate(shown.pictures if shown else []):
            path = render_scene(pic, Path(tmp) / f"scene_{i:02d}_{pic.token}.png")
            client.log_artifact(run_id, str(path), "pictures")
    return metrics
