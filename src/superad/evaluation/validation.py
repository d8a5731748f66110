"""EPDMS of the validation split at every validation epoch, logged as ``val/EPDMS`` (and its sub-metrics).

Each rank collects the chosen trajectories of its share of navval (``SuperADModule.validation_step``
returns them); at the epoch's end they are gathered on every rank, rank 0 scores the whole split with
the NAVSIM protocol (the ``SplitScorer`` it was handed), and the numbers are broadcast so every rank
logs the same values (checkpointing and Optuna pruning monitor ``val/EPDMS``).
"""

from __future__ import annotations

from typing import Any

import lightning.pytorch as pl
import numpy as np
import torch.distributed as dist
from lightning.pytorch.callbacks import Callback

from superad.config import SuperADConfig
from superad.evaluation.split_scorer import SplitScorer


class EPDMSValidation(Callback):
    """Scores the validation split's chosen trajectories each validation epoch; logs ``val/<METRIC>``."""

    def __init__(self, cfg: SuperADConfig, scorer: SplitScorer) -> None:
        self.cfg = cfg
        self.scorer = scorer
        self._trajectories: dict[str, np.ndarray] = {}
        self.history: list[dict[str, float]] = []
        """Per validation epoch, the metrics logged (rank 0 and the others alike)."""

    def on_validation_epoch_start(self, trainer: pl.Trainer, pl_module: pl.LightningModule) -> None:
        """Start collecting this epoch's trajectories."""
        self._trajectories = {}

    def on_validation_batch_end(
        self,
        trainer: pl.Trainer,
        pl_module: pl.LightningModule,
        outputs: Any,
        batch: Any,
        batch_idx: int,
        dataloader_idx: int = 0,
    ) -> None:
        """Keep the batch's chosen trajectories by token."""
        for token, traj in zip(outputs["token"], outputs["trajectory"].float().numpy()):
            self._trajectories[token] = traj

    def on_validation_epoch_end(self, trainer: pl.Trainer, pl_module: pl.LightningModule) -> None:
        """Gather, score on rank 0, broadcast, log."""
        if trainer.sanity_checking:
            return
        collected = self._trajectories
        if dist.is_available() and dist.is_initialized() and trainer.world_size > 1:
            parts: list[dict[str, np.ndarray] | None] = [None] * trainer.world_size
            dist.all_gather_object(parts, collected)
            collected = {k: v for part in parts if part for k, v in part.items()}
        metrics: dict[str, float] | None = None
        if trainer.is_global_zero:
            metrics = self.scorer.score(self.cfg.eval.val_split, collected)
            # How many scenes were scored: the whole split, whatever the number of ranks.
            metrics["scenes"] = float(len(collected))
        metrics = trainer.strategy.broadcast(metrics, src=0)
        self.history.append(dict(metrics))
        for name, value in metrics.items():
            pl_module.log(f"val/{name}", float(value), on_step=False, on_epoch=True, prog_bar=name == "EPDMS")
