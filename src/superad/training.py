"""``run_training``: one training run of a config, tracked in MLflow, checkpointed, resumable, evaluated.

The run lives in three places that share its MLflow run id: the MLflow store (params, metrics, tables,
pictures, the best checkpoint), the run folder ``<runs>/train/<run_id>/`` (``meta.json``, ``anchors.npy``,
``checkpoints/{best,last}.ckpt``), and the Lightning trainer. A killed run resumes from ``last.ckpt``
into the same MLflow run (``resume=True`` picks the newest unfinished run of the same config).

Under DDP (``trainer.strategy=ddp``) Lightning re-launches the command once per extra rank; those ranks
find the run through the environment (``SUPERAD_RUN_ID``, ``SUPERAD_RUN_DIR``) instead of creating one,
and only global rank 0 evaluates and logs artifacts.
"""

from __future__ import annotations

import logging
import os
import warnings
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path

import lightning.pytorch as pl
import numpy as np
import optuna
import torch
from lightning.fabric.utilities.exceptions import MisconfigurationException
from lightning.pytorch.callbacks import Callback, LearningRateMonitor, ModelCheckpoint
from mlflow.tracking import MlflowClient

from superad.checkpoints import AtomicCheckpointIO, read_checkpoint
from superad.config import ConfigError, SuperADConfig, config_fingerprint
from superad.evaluation import SplitScorer
from superad.evaluation.final import evaluate_and_log
from superad.evaluation.uncertainty_output import UNCERTAINTY_DIR
from superad.evaluation.validation import EPDMSValidation
from superad.lightning_module import SuperADModule
from superad.modeling.precision import lightning_precision
from superad.resume_state import LAST, ResumeCheckpoint
from superad.run_folder import ResumeTarget, find_resumable, owner_fields, read_meta, train_root, write_meta
from superad.scene_data.anchors import anchors_for
from superad.scene_data.datamodule import SceneDataModule
from superad.tracking.mlflow_run import RunLogger, create_run, finish_run, reopen_run, tracking_uri
from superad_contracts.atomic import atomic_write

# Lightning 2.6 under torch 2.13 warns on every fit (Lightning-AI/pytorch-lightning#21326); it is noise.
warnings.filterwarnings("ignore", message=r".*isinstance\(treespec, LeafSpec\).*", category=FutureWarning)
# Lightning cannot see that navtrain's order resumes mid-epoch (``EpochOrder`` through ResumeCheckpoint
# positions it), so it warns on every mid-epoch resume that results may be unreliable; they are exact.
warnings.filterwarnings("ignore", message=r".*resuming from a checkpoint that ended before the epoch ended.*")

#: Environment variables through which rank 0 hands its run to the ranks Lightning launches.
RUN_ID_ENV = "SUPERAD_RUN_ID"
RUN_DIR_ENV = "SUPERAD_RUN_DIR"


class _DropLightningTips(logging.Filter):
    """Lightning 2.6 advertises its cloud logger on every fit; in sweep logs of many runs that is noise."""

    def filter(self, record: logging.LogRecord) -> bool:
        return not str(record.msg).startswith("\N{ELECTRIC LIGHT BULB} Tip")


logging.getLogger("lightning.pytorch.utilities.rank_zero").addFilter(_DropLightningTips())


@dataclass
class TrainResult:
    """What a finished training run produced."""

    run_id: str
    """MLflow run id (the run holds params, metrics, tables, pictures and the checkpoint)."""
    checkpoint: Path
    """Best checkpoint by ``val/EPDMS`` (the last one when validation never ran)."""
    metrics: dict[str, float] = field(default_factory=dict)
    """Final evaluation, ``<split>/<METRIC>`` for every eval split and sub-metric, plus perception metrics
    (``<split>/mIoU``, ``<split>/ECE``, ...); empty on non-zero DDP ranks."""
    already_finished: bool = False
    """``--resume`` named a run that had finished: nothing was trained, ``metrics`` are its logged ones."""


def _is_launched_rank() -> bool:
    """Whether this process is a rank that Lightning (or torchrun/SLURM) launched, not the run's owner."""
    return os.environ.get("LOCAL_RANK", "0") != "0" or os.environ.get("NODE_RANK", "0") != "0"


def _finished_result(cfg: SuperADConfig, target: ResumeTarget) -> TrainResult:
    """What a finished run produced, read back from its meta.json and MLflow (nothing is retrained)."""
    client = MlflowClient(tracking_uri(cfg))
    run = client.get_run(target.run_id)
    if run.info.status != "FINISHED":  # killed after its meta.json said FINISHED, before MLflow did
        client.set_terminated(target.run_id, "FINISHED")
    metrics = {k: v for k, v in run.data.metrics.items() if k.split("/")[0] in cfg.eval.splits}
    best = Path(read_meta(target.run_dir).get("checkpoint") or target.checkpoint)
    return TrainResult(run_id=target.run_id, checkpoint=best, metrics=metrics, already_finished=True)


def build_trainer(
    cfg: SuperADConfig,
    run_id: str,
    run_dir: Path,
    callbacks: Sequence[Callback],
    validation: EPDMSValidation,
    *,
    resumed: bool = False,
) -> tuple[pl.Trainer, ModelCheckpoint]:
    """The Lightning trainer of a run: MLflow logger bound to ``run_id``, checkpoints in ``run_dir``:
    ``best.ckpt`` by ``val/EPDMS`` and the resume checkpoint ``last.ckpt`` (``ResumeCheckpoint``).
    ``resumed`` makes the logger skip metric entries the run logged before it was killed."""
    t = cfg.trainer
    checkpoint = ModelCheckpoint(
        dirpath=run_dir / "checkpoints",
        filename="best",
        monitor="val/EPDMS",
        mode="max",
        save_top_k=1,
        save_last=False,
        auto_insert_metric_name=False,
        enable_version_counter=False,
    )
    # After the best checkpoint in the list (Lightning runs checkpoint callbacks last, in list order),
    # so last.ckpt holds the best checkpoint's updated state.
    last = ResumeCheckpoint(run_dir / "checkpoints", t.checkpoint_every_n_steps)
    # Every variant leaves some heads untrained (sigma, vector map or intent), so plain DDP would stop
    # at its unused-parameter check; let DDP find them instead.
    strategy = "ddp_find_unused_parameters_true" if t.strategy == "ddp" else t.strategy
    try:
        trainer = _trainer(
            cfg,
            RunLogger(cfg, run_id, resumed=resumed),
            run_dir,
            strategy,
            [validation, LearningRateMonitor("step"), *callbacks, checkpoint, last],
        )
    except MisconfigurationException as err:
        # An accelerator, device count or strategy this machine cannot run: the user's config to fix.
        raise ConfigError(
            f"trainer (accelerator={t.accelerator!r}, devices={t.devices}, strategy={t.strategy!r}): {err}"
        ) from err
    return trainer, checkpoint


def _trainer(
    cfg: SuperADConfig, logger: RunLogger, run_dir: Path, strategy: str, callbacks: Sequence[Callback]
) -> pl.Trainer:
    t = cfg.trainer
    return pl.Trainer(
        accelerator=t.accelerator,
        devices=t.devices,
        num_nodes=t.num_nodes,
        strategy=strategy,
        precision=lightning_precision(t),
        max_epochs=t.max_epochs,
        max_steps=t.max_steps,
        check_val_every_n_epoch=t.val_every_n_epochs,
        log_every_n_steps=t.log_every_n_steps,
        gradient_clip_val=cfg.optim.grad_clip or None,
        deterministic=t.deterministic,
        enable_progress_bar=t.progress_bar,
        enable_model_summary=False,
        num_sanity_val_steps=0,
        logger=logger,
        callbacks=list(callbacks),
        plugins=[AtomicCheckpointIO()],
        default_root_dir=run_dir,
        enable_autolog_hparams=False,
    )


def run_training(
    cfg: SuperADConfig,
    *,
    parent_run_id: str | None = None,
    run_name: str | None = None,
    tags: Mapping[str, str] | None = None,
    callbacks: Sequence[Callback] = (),
    resume: str | bool = False,
) -> TrainResult:
    """Train ``cfg``, evaluate it on ``cfg.eval.splits`` and log everything to MLflow.

    ``parent_run_id`` nests the run under a sweep's parent run (tag ``mlflow.parentRunId``); ``run_name``
    and ``tags`` are passed to MLflow; ``callbacks`` join the trainer's (e.g. Optuna's pruning callback on
    ``val/EPDMS``); ``resume`` continues a killed run (see ``find_resumable``) into the same MLflow run.
    """
    if cfg.trainer.threads:
        torch.set_num_threads(cfg.trainer.threads)
    pl.seed_everything(cfg.seed, workers=True, verbose=False)
    launched = _is_launched_rank()
    ckpt_path: Path | None = None
    if launched:
        run_id, run_dir = os.environ.get(RUN_ID_ENV, ""), Path(os.environ.get(RUN_DIR_ENV, ""))
        if not run_id or not run_dir.is_dir():
            raise RuntimeError(
                f"rank {os.environ.get('LOCAL_RANK')} of node {os.environ.get('NODE_RANK', '0')} needs "
                f"{RUN_ID_ENV} and {RUN_DIR_ENV} from rank 0 (set them when launching nodes yourself)"
            )
        last = run_dir / "checkpoints" / "last.ckpt"
        ckpt_path = last if resume and last.is_file() else None
    elif resume:

        def close_orphan(orphan_id: str, orphan_dir: Path) -> None:
            finish_run(cfg, orphan_id, "KILLED")
            write_meta(orphan_dir, status="KILLED")

        target = find_resumable(config_fingerprint(cfg), resume, close_orphan)
        run_id, run_dir, ckpt_path = target.run_id, target.run_dir, target.checkpoint
        if target.finished:
            return _finished_result(cfg, target)
        read_checkpoint(ckpt_path)  # one line naming the file when it cannot be resumed from
        reopen_run(cfg, run_id)
        write_meta(run_dir, status="RUNNING", **owner_fields())
    else:
        run_id = create_run(cfg, parent_run_id=parent_run_id, run_name=run_name, tags=tags)
        run_dir = train_root() / run_id
        (run_dir / "checkpoints").mkdir(parents=True, exist_ok=True)
        write_meta(
            run_dir,
            run_id=run_id,
            fingerprint=config_fingerprint(cfg),
            experiment=cfg.logging.experiment,
            tracking_uri=tracking_uri(cfg),
            status="RUNNING",
            **owner_fields(),
        )
    try:
        datamodule = SceneDataModule(cfg)
        if not launched:
            datamodule.prepare_data()
            with atomic_write(run_dir / "anchors.npy") as handle:
                np.save(handle, anchors_for(cfg))
        anchors = np.load(run_dir / "anchors.npy")
        module = SuperADModule.from_config(cfg, anchors)
        scorer = SplitScorer(cfg, datamodule.cache)
        validation = EPDMSValidation(cfg, scorer)
        trainer, checkpoint = build_trainer(
            cfg, run_id, run_dir, callbacks, validation, resumed=ckpt_path is not None
        )
        os.environ[RUN_ID_ENV], os.environ[RUN_DIR_ENV] = run_id, str(run_dir)
        try:
            trainer.fit(module, datamodule=datamodule, ckpt_path=ckpt_path)
        finally:
            os.environ.pop(RUN_ID_ENV, None)
            os.environ.pop(RUN_DIR_ENV, None)
        best = Path(checkpoint.best_model_path or run_dir / "checkpoints" / LAST)
        if not trainer.is_global_zero:
            return TrainResult(run_id=run_id, checkpoint=best)
        metrics = evaluate_and_log(cfg, run_id, best, datamodule, scorer, run_dir / UNCERTAINTY_DIR)
    except (KeyboardInterrupt, optuna.TrialPruned) as stop:
        # Ctrl-C, or a sweep's pruner stopping the trial: a stopped run, not a failed one.
        if not launched:
            if isinstance(stop, optuna.TrialPruned):
                MlflowClient(tracking_uri(cfg)).set_tag(run_id, "superad.pruned", "true")
            finish_run(cfg, run_id, "KILLED")
            write_meta(run_dir, status="KILLED")
        raise
    except BaseException:
        if not launched:
            finish_run(cfg, run_id, "FAILED")
            write_meta(run_dir, status="FAILED")
        raise
    # meta.json first: a kill between the two leaves a run that --resume reports finished (and closes
    # in MLflow), never one it would evaluate and log a second time.
    write_meta(run_dir, status="FINISHED", checkpoint=str(best))
    finish_run(cfg, run_id, "FINISHED")
    return TrainResult(run_id=run_id, checkpoint=best, metrics=metrics)
