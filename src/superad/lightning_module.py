"""The thin LightningModule: one step over ``DrivingModel`` and ``TrainingLoss``, optimiser from config.

Hyperparameters are stored as plain dicts (the resolved config tree and the anchors as nested lists), so
``load_from_checkpoint`` works under torch's ``weights_only`` default and a checkpoint alone rebuilds the
run's model.
"""

from __future__ import annotations

from typing import Any

import lightning.pytorch as pl
import numpy as np
import torch

from superad.config import SuperADConfig, config_from_dict, config_to_dict
from superad.modeling.driving_model import DrivingModel, DrivingOutput
from superad.modeling.loss import TrainingLoss
from superad.modeling.nan_guard import NonFiniteLossError, check_finite, first_non_finite
from superad.modeling.precision import apply_memory_format
from superad.modeling.schedule import warmup_cosine_factor
from superad.scene_data.batch import Batch


class SuperADModule(pl.LightningModule):
    """Trains ``DrivingModel`` on the SUPER-AD training loss; validation returns the chosen trajectories."""

    def __init__(self, config: dict[str, Any], anchors: list) -> None:
        super().__init__()
        self.save_hyperparameters({"config": config, "anchors": anchors})
        self.cfg: SuperADConfig = config_from_dict(config)
        self.model = DrivingModel(self.cfg, np.asarray(anchors, dtype=np.float32))
        self.training_loss = TrainingLoss(self.cfg)
        # Sums of batch-size-weighted train losses over the epoch so far, and the weight: the epoch
        # means are computed here rather than by Lightning so that they survive a mid-epoch resume
        # (Lightning does not checkpoint its running aggregates).
        self._epoch_sums: dict[str, float] = {}
        self._epoch_weight = 0.0

    @classmethod
    def from_config(cls, cfg: SuperADConfig, anchors: np.ndarray) -> SuperADModule:
        """A fresh module for ``cfg`` with k-means ``anchors`` (K, 8, 3)."""
        return cls(config_to_dict(cfg), np.asarray(anchors, dtype=np.float32).tolist())

    def on_fit_start(self) -> None:
        """Channels-last weights on CUDA when configured; record the process layout on the run (rank 0),
        so a DDP run can be told from a single one."""
        apply_memory_format(self.model, self.cfg, self.device)
        if self.trainer.is_global_zero and self.logger is not None and hasattr(self.logger, "run_id"):
            world = str(self.trainer.world_size)
            self.logger.experiment.set_tag(self.logger.run_id, "superad.world_size", world)

    def forward(self, batch: Batch) -> DrivingOutput:
        """Inference on a batch (perception, diffusion, selection)."""
        return self.model.plan(batch)

    def _step(self, batch: Batch, stage: str) -> tuple[torch.Tensor, DrivingOutput]:
        output = self.model(batch)
        terms = self.training_loss(output, batch, self.model)
        bad = first_non_finite(terms)
        # Every rank must agree to stop, else the healthy ranks wait forever in the next all-reduce.
        if self.trainer.strategy.reduce_boolean_decision(bad is not None, all=False):
            if bad is None:
                raise NonFiniteLossError(
                    f"a loss term became non-finite on another rank at step {self.global_step}"
                )
            check_finite(terms, step=self.global_step)
        total = self.training_loss.total(terms)
        size = len(batch)
        train = stage == "train"
        # Train terms as ``train/<term>_step`` each step (their epoch means come from
        # ``on_train_epoch_end``); validation terms as ``val/<term>`` epoch means.
        for name, value in {**terms, "loss": total}.items():
            self.log(
                f"train/{name}_step" if train else f"{stage}/{name}",
                value.detach(),
                on_step=train,
                on_epoch=not train,
                prog_bar=train and name == "loss",
                batch_size=size,
                sync_dist=not train,
            )
            if train:
                self._epoch_sums[name] = self._epoch_sums.get(name, 0.0) + float(value.detach()) * size
        if train:
            self._epoch_weight += size
        return total, output

    def on_train_epoch_end(self) -> None:
        """Log the epoch's batch-size-weighted mean of every train loss term as ``train/<term>_epoch``."""
        for name, total in self._epoch_sums.items():
            self.log(f"train/{name}_epoch", total / self._epoch_weight, on_step=False, on_epoch=True)

    def on_train_epoch_start(self) -> None:
        """Start the epoch's loss sums (kept until here: the epoch-end checkpoint holds them, and a run
        resumed from it logs the epoch's means again; Lightning skips this hook in a resumed epoch)."""
        self._epoch_sums, self._epoch_weight = {}, 0.0

    def on_save_checkpoint(self, checkpoint: dict[str, Any]) -> None:
        """Keep the epoch's running loss sums, so a resumed epoch logs the same means."""
        checkpoint["superad_epoch_losses"] = {"sums": dict(self._epoch_sums), "weight": self._epoch_weight}

    def on_load_checkpoint(self, checkpoint: dict[str, Any]) -> None:
        """Restore the running loss sums of ``on_save_checkpoint`` (absent in older checkpoints)."""
        saved = checkpoint.get("superad_epoch_losses", {"sums": {}, "weight": 0.0})
        self._epoch_sums, self._epoch_weight = dict(saved["sums"]), float(saved["weight"])

    def training_step(self, batch: Batch, batch_idx: int) -> torch.Tensor:
        """Weighted total loss; every term logged as ``train/<term>``."""
        loss, _ = self._step(batch, "train")
        self.log("train/lr", self.trainer.optimizers[0].param_groups[0]["lr"], on_step=True, on_epoch=False)
        return loss

    def validation_step(self, batch: Batch, batch_idx: int) -> dict[str, Any]:
        """Validation losses, plus the chosen trajectories for the EPDMS callback."""
        _, output = self._step(batch, "val")
        # The planner's own inference noise (planner.inference_noise_seed): a token's plan does not depend
        # on its batch or position.
        _, selection = self.model.select(batch, output.perception, output.maps)
        return {"token": list(batch.token), "trajectory": selection.chosen.detach().cpu()}

    def configure_optimizers(self) -> dict[str, Any]:
        """AdamW with per-step linear warmup then cosine decay to ``optim.min_lr``."""
        o = self.cfg.optim
        decay, no_decay = [], []
        for name, param in self.named_parameters():
            if param.requires_grad:
                (no_decay if param.ndim <= 1 or name.endswith(".bias") else decay).append(param)
        optimizer = torch.optim.AdamW(
            [{"params": decay, "weight_decay": o.weight_decay}, {"params": no_decay, "weight_decay": 0.0}],
            lr=o.lr,
            betas=o.betas,
        )
        total = max(1, int(self.trainer.estimated_stepping_batches))
        warmup = min(o.warmup_steps, max(0, total - 1))
        ratio = o.min_lr / o.lr

        def factor(step: int) -> float:
            return warmup_cosine_factor(step, warmup_steps=warmup, total_steps=total, min_ratio=ratio)

        scheduler = torch.optim.lr_scheduler.LambdaLR(optimizer, factor)
        return {"optimizer": optimizer, "lr_scheduler": {"scheduler": scheduler, "interval": "step"}}
