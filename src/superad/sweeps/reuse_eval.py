"""The evaluation-only trial of a cell that reuses a finished cell's checkpoint (``superad.sweeps.reuse``).

It does what ``run_training`` does after ``fit``, in a run of its own: a nested MLflow run with the cell's
config (params, ``config.yaml``, tags naming the source), a run folder holding a hard link or copy of the
source's ``best.ckpt`` and ``anchors.npy``, and ``evaluate_and_log`` under the cell's own config, so every
split and inference draw of this study is scored. The final evaluation is a function of the checkpoint,
the config and the draw, so it gives what the same cell would give after training.
"""

from __future__ import annotations

import lightning.pytorch as pl
import torch

from superad.config import config_fingerprint
from superad.evaluation import SplitScorer
from superad.evaluation.final import evaluate_and_log
from superad.evaluation.uncertainty_output import UNCERTAINTY_DIR
from superad.run_folder import owner_fields, train_root, write_meta
from superad.scene_data.datamodule import SceneDataModule
from superad.sweeps.objective import TrialOutcome, TrialRequest
from superad.sweeps.reuse import ReusedCheckpoint, adopt_checkpoint
from superad.tracking.mlflow_run import create_run, finish_run, tracking_uri


def evaluate_reused(request: TrialRequest, source: ReusedCheckpoint) -> TrialOutcome:
    """Evaluate ``source``'s checkpoint as the request's cell; the run is FINISHED, or FAILED / KILLED."""
    cfg = request.config()
    if cfg.trainer.threads:
        torch.set_num_threads(cfg.trainer.threads)
    pl.seed_everything(cfg.seed, workers=True, verbose=False)
    tags = {**request.tags, **source.tags()}
    run_id = create_run(cfg, parent_run_id=request.parent_run_id, run_name=request.run_name, tags=tags)
    run_dir = train_root() / run_id
    run_dir.mkdir(parents=True, exist_ok=True)
    # The fields run_training writes, so `superad train --resume` and the sweep's dead-run check read
    # this folder like any other (not shared through a helper: training.py is training code, and editing
    # it would change the code identity of every checkpoint trained before, which is what this reuses).
    write_meta(
        run_dir,
        run_id=run_id,
        fingerprint=config_fingerprint(cfg),
        experiment=cfg.logging.experiment,
        tracking_uri=tracking_uri(cfg),
        status="RUNNING",
        reused_from=source.run_id,
        **owner_fields(),
    )
    try:
        checkpoint, _ = adopt_checkpoint(source, run_dir)
        datamodule = SceneDataModule(cfg)
        datamodule.prepare_data()
        scorer = SplitScorer(cfg, datamodule.cache)
        metrics = evaluate_and_log(
            cfg, run_id, checkpoint, datamodule, scorer, run_dir / UNCERTAINTY_DIR, own_config=True
        )
    except KeyboardInterrupt:
        finish_run(cfg, run_id, "KILLED")
        write_meta(run_dir, status="KILLED")
        raise
    except BaseException:
        finish_run(cfg, run_id, "FAILED")
        write_meta(run_dir, status="FAILED")
        raise
    write_meta(run_dir, status="FINISHED", checkpoint=str(checkpoint))
    finish_run(cfg, run_id, "FINISHED")
    return TrialOutcome(run_id=run_id, metrics={k: float(v) for k, v in metrics.items()})
