"""End to end on the smoke profile: train a few steps, evaluate, and find everything in MLflow."""

from __future__ import annotations

import math
import os
from pathlib import Path

import mlflow
import pandas as pd
import pytest
import torch
from lightning.pytorch.callbacks import Callback
from mlflow.tracking import MlflowClient

from superad.config import load_config
from superad.evaluation.final import load_module
from superad.modeling.nan_guard import NonFiniteLossError
from superad.scene_data.cache import open_cache
from superad.training import run_training
from superad_eval.evaluate import two_stage_groups

#: The paper's EPDMS columns every eval split must report.
EPDMS_COLUMNS = ("NC", "DAC", "DDC", "TLC", "EP", "TTC", "LK", "HC", "EC", "EPDMS")
PERCEPTION = ("mIoU", "ECE", "AUROC", "IoU_road")


def _client() -> MlflowClient:
    return MlflowClient(os.environ["MLFLOW_TRACKING_URI"])


def test_smoke_training_is_tracked_in_mlflow(smoke_cache_dir: Path) -> None:
    overrides = [f"data.cache_dir={smoke_cache_dir}", "eval.inference_draws=2"]
    cfg = load_config("smoke", variant="full", overrides=overrides)
    client = _client()
    parent = client.create_run(client.create_experiment("parent-exp")).info.run_id
    result = run_training(cfg, parent_run_id=parent, run_name="smoke-it", tags={"purpose": "test"})

    # Final metrics: every eval split x every sub-metric, plus the perception metrics.
    for split in cfg.eval.splits:
        for metric in (*EPDMS_COLUMNS, *PERCEPTION):
            assert f"{split}/{metric}" in result.metrics, f"{split}/{metric} missing"
        assert 0.0 <= result.metrics[f"{split}/EPDMS"] <= 1.0
        assert 0.0 <= result.metrics[f"{split}/mIoU"] <= 1.0
    assert result.checkpoint.is_file()

    run = client.get_run(result.run_id)
    assert run.info.status == "FINISHED"
    assert run.info.run_name == "smoke-it"
    tags = run.data.tags
    assert tags["mlflow.parentRunId"] == parent and tags["purpose"] == "test"
    assert tags["superad.variant"] == "full" and tags["superad.profile"] == "smoke"
    assert len(tags["superad.git_commit"]) in (40, len("unknown"))
    assert tags["version.torch"] == torch.__version__
    params = run.data.params
    assert params["optim.lr"] == str(cfg.optim.lr) and params["variant.name"] == "full"
    assert params["planner.scoring.mode"] == "seg"
    metrics = run.data.metrics
    for name in ("navtest/EPDMS", "navhard/DAC", "navsafe/NC", "val/EPDMS", "train/loss_epoch", "val/cls"):
        assert name in metrics, name
    assert metrics["navtest/EPDMS"] == pytest.approx(result.metrics["navtest/EPDMS"])
    # Per step and per epoch: one val/EPDMS per validation epoch, train/loss_step at several steps.
    assert len(client.get_metric_history(result.run_id, "val/EPDMS")) == cfg.trainer.max_epochs
    steps = {m.step for m in client.get_metric_history(result.run_id, "train/loss_step")}
    assert len(steps) >= 4

    artifacts = {a.path for a in client.list_artifacts(result.run_id)}
    assert {"config.yaml", "tables", "pictures", "checkpoints"} <= artifacts
    pictures = [a.path for a in client.list_artifacts(result.run_id, "pictures")]
    assert len(pictures) == cfg.eval.num_pictures and all(p.endswith(".png") for p in pictures)
    tables = {a.path for a in client.list_artifacts(result.run_id, "tables")}
    assert {"tables/results.json", "tables/results.csv"} <= tables
    mlflow.set_tracking_uri(os.environ["MLFLOW_TRACKING_URI"])
    mlflow.set_experiment(cfg.logging.experiment)
    table = mlflow.load_table("tables/results.json", run_ids=[result.run_id])
    for split in cfg.eval.splits:
        methods = set(table[table["split"] == split]["method"])
        # navhard's synthetic stage-2 scenes have no logged future, so no human row there.
        human = set() if split == "navhard" else {"human"}
        assert methods == {"model", "constant_velocity", "pdm_closed"} | human, split
    model_rows = table[table["method"] == "model"].set_index("split")
    for split in cfg.eval.splits:
        assert model_rows.loc[split, "EPDMS"] == pytest.approx(result.metrics[f"{split}/EPDMS"])
    # The human (expert) row is the protocol's ceiling on every split.
    humans = table[table["method"] == "human"]
    assert (humans["EPDMS"] > 0.5).all()

    # Per-unit scores (the study bootstrap's input), averaged over the 2 inference draws: their mean is
    # the split's metric; navhard's units are its two-stage groups, the other splits' are tokens.
    for split in cfg.eval.splits:
        path = client.download_artifacts(result.run_id, f"units/{split}.csv", str(smoke_cache_dir.parent))
        units = pd.read_csv(path)
        assert list(units.columns) == ["unit", *EPDMS_COLUMNS]
        assert units["EPDMS"].mean() == pytest.approx(result.metrics[f"{split}/EPDMS"])
        scenes = open_cache(cfg).scoring_scenes(split)
        if split == "navhard":
            heads = {g.orig for g in two_stage_groups(scenes, list(scenes))}
            assert set(units["unit"]) == heads and len(units) < len(scenes)
        else:
            assert sorted(units["unit"]) == sorted(scenes)

    # The checkpoint alone rebuilds the model (hyperparameters are plain dicts, weights_only loading).
    module = load_module(result.checkpoint)
    assert module.cfg == cfg
    # Baselines are cached beside the scene cache: a second evaluation reads them instead of rescoring.
    cached = list(smoke_cache_dir.rglob("*.baselines/*.json"))
    assert len(cached) == 3 * len(cfg.eval.splits) - 1


class _PoisonExpert(Callback):
    """Corrupts the expert trajectory of the second training batch (as a bad sample in a cache would)."""

    def on_train_batch_start(self, trainer, pl_module, batch, batch_idx: int) -> None:  # noqa: ANN001
        if batch_idx == 1:
            batch.trajectory[:] = math.nan


def test_nan_loss_stops_training_naming_the_term(smoke_cache_dir: Path) -> None:
    cfg = load_config("smoke", variant="bev", overrides=[f"data.cache_dir={smoke_cache_dir}"])
    with pytest.raises(NonFiniteLossError, match=r"loss term 'traj' is nan at step 1"):
        run_training(cfg, callbacks=[_PoisonExpert()])
    runs = _client().search_runs(
        [_client().get_experiment_by_name(cfg.logging.experiment).experiment_id],
        filter_string="tags.`superad.variant` = 'bev'",
    )
    assert [r.info.status for r in runs] == ["FAILED"]


def test_optuna_pruning_on_val_epdms_stops_the_run(smoke_cache_dir: Path) -> None:
    """The sweeps' pruning callback reads ``val/EPDMS``; a pruned trial leaves a KILLED, tagged run."""
    import optuna
    from optuna_integration import PyTorchLightningPruningCallback

    cfg = load_config("smoke", variant="bev", overrides=[f"data.cache_dir={smoke_cache_dir}"])
    # EPDMS lies in [0, 1], so a lower threshold of 2 prunes at the first report.
    study = optuna.create_study(direction="maximize", pruner=optuna.pruners.ThresholdPruner(lower=2.0))
    trial = study.ask()
    with pytest.raises(optuna.TrialPruned):
        run_training(cfg, callbacks=[PyTorchLightningPruningCallback(trial, monitor="val/EPDMS")])
    assert len(trial.storage.get_trial(trial._trial_id).intermediate_values) == 1
    client = _client()
    (run,) = client.search_runs([client.get_experiment_by_name(cfg.logging.experiment).experiment_id])
    assert run.info.status == "KILLED" and run.data.tags["superad.pruned"] == "true"
