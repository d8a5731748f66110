"""The end-of-training evaluation: every eval split scored with the NAVSIM protocol, beside the baselines.

Produces the ``<split>/<METRIC>`` metrics of ``TrainResult``, logs them to the run, and adds the results
table (model, constant velocity, PDM-Closed and human rows per split; MLflow table + CSV), PNG pictures
of a few validation scenes, and the best checkpoint as artifacts.
"""

from __future__ import annotations

import hashlib
import tempfile
import warnings
from collections.abc import Mapping
from pathlib import Path

import numpy as np
import pandas as pd
import torch
from mlflow.tracking import MlflowClient

from superad.checkpoints import read_checkpoint
from superad.config import SuperADConfig, config_to_dict
from superad.evaluation.inference import SplitPredictions, predict_split, predict_split_draws
from superad.evaluation.split_scorer import SplitScorer
from superad.evaluation.uncertainty_output import log_report, write_report
from superad.evaluation.uncertainty_report import UncertaintyResult
from superad.lightning_module import SuperADModule
from superad.scene_data.datamodule import SceneDataModule
from superad.tracking.mlflow_run import log_final_metrics, log_results_table, tracking_uri
from superad.tracking.pictures import render_scene
from superad_eval.evaluate import EvaluationResult

#: The row label of the trained model in results tables.
MODEL_ROW = "model"


def load_module(
    checkpoint: Path, device: torch.device | str = "cpu", cfg: SuperADConfig | None = None
) -> SuperADModule:
    """A trained module from a checkpoint (its hyperparameters hold the config and anchors).

    ``cfg`` replaces the checkpoint's config (a sweep cell that reuses another cell's checkpoint is
    evaluated with its own evaluation settings; its training identity equals the checkpoint's, so the
    model built is the same). Raises FileNotFoundError or ``CheckpointError`` naming the file when it
    cannot be used.
    """
    content = read_checkpoint(checkpoint, map_location=device)
    hyper = dict(content["hyper_parameters"])
    if cfg is not None:
        hyper["config"] = config_to_dict(cfg)
    module = SuperADModule(**hyper)
    module.load_state_dict(content["state_dict"])
    module.to(device)
    module.eval()
    return module


#: Artifact folder of a run's per-unit scores: ``units/<split>.csv`` (column ``unit``, then the metrics).
UNITS_ARTIFACT_DIR = "units"


def unit_frame(result: EvaluationResult) -> pd.DataFrame:
    """The per-unit rows of an evaluation (tokens, or two-stage groups) as a frame: ``unit`` + metrics."""
    table = result.unit_table()
    return pd.DataFrame([list(r) for r in table.rows], columns=list(table.columns))


def mean_over_draws(frames: list[pd.DataFrame]) -> pd.DataFrame:
    """Per-unit mean of several draws' unit frames (NaN-skipping: EC is NaN where a token is unpaired)."""
    units = [tuple(f["unit"]) for f in frames]
    if any(u != units[0] for u in units):
        raise ValueError("inference draws scored different units; a split's units cannot depend on the draw")
    stacked = np.stack([f.drop(columns="unit").to_numpy(dtype=float) for f in frames])
    with np.errstate(invalid="ignore"), warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)  # an all-NaN column stays NaN
        mean = np.nanmean(stacked, axis=0)
    out = pd.DataFrame(mean, columns=[c for c in frames[0].columns if c != "unit"])
    out.insert(0, "unit", list(units[0]))
    return out


def plans_fingerprint(trajectories: Mapping[str, np.ndarray]) -> str:
    """A digest of a split's plans (token -> (8, 3) ego-frame poses): equal digests mean the very same
    tokens, dtypes, shapes and bytes, so the scorer's result for one stands for the other."""
    digest = hashlib.sha256()
    for token in sorted(trajectories):
        plan = np.ascontiguousarray(trajectories[token])
        digest.update(f"{token}|{plan.dtype.str}|{plan.shape}|".encode())
        digest.update(plan.tobytes())
    return digest.hexdigest()


def evaluate_splits(
    module: SuperADModule,
    datamodule: SceneDataModule,
    scorer: SplitScorer,
    splits: tuple[str, ...],
    *,
    pictures_split: str | None = None,
) -> tuple[
    dict[str, float],
    pd.DataFrame,
    SplitPredictions | None,
    dict[str, pd.DataFrame],
    dict[str, UncertaintyResult],
]:
    """Score the model on ``splits`` of ``datamodule`` with ``scorer``: (metrics ``<split>/<METRIC>``,
    results table, predictions of ``pictures_split`` when it is given, with ``eval.num_pictures``
    pictures, per-unit scores per split, the uncertainty-quality report per split).

    Each split is predicted and scored ``eval.inference_draws`` times with independent inference noise
    (in one pass over the split: each batch is perceived once and planned once per draw); metrics and
    per-unit scores are the means over the draws (perception metrics too). A draw whose plans
    equal an earlier draw's (noise-free inference) reuses that draw's scores. The uncertainty
    report comes from draw 0: perception and its read-out do not depend on the planner's draw."""
    cfg = module.cfg
    metrics: dict[str, float] = {}
    rows: list[dict[str, object]] = []
    units: dict[str, pd.DataFrame] = {}
    reports: dict[str, UncertaintyResult] = {}
    shown: SplitPredictions | None = None
    for split in splits:
        n_pics = cfg.eval.num_pictures if split == pictures_split else 0
        headlines: list[dict[str, float]] = []
        frames: list[pd.DataFrame] = []
        scored: dict[str, EvaluationResult] = {}
        # One pass over the split for every draw: perception and the read-out do not depend on the draw.
        every_draw = predict_split_draws(
            module.model,
            datamodule.dataset(split),
            cfg,
            draws=range(cfg.eval.inference_draws),
            pictures=n_pics,
            description=split,
            uncertainty_scenes=cfg.eval.num_pictures,
        )
        for draw, preds in enumerate(every_draw):
            if draw == 0 and preds.uncertainty is not None:
                reports[split] = preds.uncertainty
            if split == pictures_split and draw == 0:
                shown = preds
            # Noise-free inference (planner.inference_noise_scale 0) repeats the same plans in every
            # draw; the scorer is a pure function of the plans, so an identical draw reuses the result
            # instead of paying for a second reactive two-stage scoring of the split.
            key = plans_fingerprint(preds.trajectories)
            if key not in scored:
                scored[key] = scorer.evaluate(split, preds.trajectories)
            result = scored[key]
            headlines.append({**result.headline(), **preds.perception})
            frames.append(unit_frame(result))
        scores = {k: float(np.mean([h[k] for h in headlines])) for k in headlines[0]}
        units[split] = mean_over_draws(frames)
        for name, value in scores.items():
            metrics[f"{split}/{name}"] = value
        rows.append({"split": split, "method": MODEL_ROW, **scores})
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
    return metrics, pd.DataFrame(rows), shown, units, reports


def write_and_log_reports(
    cfg: SuperADConfig, run_id: str, reports: dict[str, UncertaintyResult], folder: Path
) -> dict[str, list[Path]]:
    """Write every split's uncertainty report under ``folder`` and log it to the run (files, table,
    headline metrics); returns the files per split."""
    client = MlflowClient(tracking_uri(cfg))
    grid = cfg.perception.grid
    extent = (grid.x_min, grid.x_max, grid.y_min, grid.y_max)
    written: dict[str, list[Path]] = {}
    for split, result in reports.items():
        written[split] = write_report(result, split, folder, extent)
        log_report(client, run_id, split, written[split], result)
    return written


def evaluate_and_log(
    cfg: SuperADConfig,
    run_id: str,
    checkpoint: Path,
    datamodule: SceneDataModule,
    scorer: SplitScorer,
    report_dir: Path | None = None,
    *,
    own_config: bool = False,
) -> dict[str, float]:
    """Log ``checkpoint``, then evaluate it on ``cfg.eval.splits`` and log metrics, table, pictures and
    the uncertainty reports (also written under ``report_dir`` when given, else a temporary folder).
    ``own_config`` evaluates under ``cfg`` rather than the checkpoint's config (``load_module``).

    The checkpoint goes first so that an evaluation that fails (a read-only or full disk, a bad cache)
    never loses the trained model.
    """
    client = MlflowClient(tracking_uri(cfg))
    if cfg.logging.log_checkpoint:
        client.log_artifact(run_id, str(checkpoint), "checkpoints")
    module = load_module(checkpoint, cfg=cfg if own_config else None)
    metrics, table, shown, units, reports = evaluate_splits(
        module, datamodule, scorer, cfg.eval.splits, pictures_split=cfg.eval.val_split
    )
    log_final_metrics(cfg, run_id, metrics)
    log_results_table(cfg, run_id, table, "results")
    for split, frame in units.items():
        # The per-unit scores a study's paired bootstrap resamples (superad.sweeps.stats).
        client.log_text(run_id, frame.to_csv(index=False), f"{UNITS_ARTIFACT_DIR}/{split}.csv")
    with tempfile.TemporaryDirectory() as tmp:
        for i, pic in enumerate(shown.pictures if shown else []):
            path = render_scene(pic, Path(tmp) / f"scene_{i:02d}_{pic.token}.png")
            client.log_artifact(run_id, str(path), "pictures")
        write_and_log_reports(
            cfg, run_id, reports, report_dir if report_dir is not None else Path(tmp) / "unc"
        )
    return metrics
