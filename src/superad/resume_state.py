"""Exact resume: ``last.ckpt`` every epoch and every N steps, with what an uninterrupted run would hold.

A resumed run equals an uninterrupted one step for step when the checkpoint holds, besides Lightning's
model, optimiser, scheduler and loop state: the random generators (torch, CUDA, numpy, Python) at the
point where training continues, and where in navtrain's order the run stood (``EpochOrder``). This
callback writes ``last.ckpt`` after every ``trainer.checkpoint_every_n_steps``-th optimiser step
(except an epoch's last step, which the epoch-end checkpoint follows) and at the end of every epoch,
after its validation, so the file always holds the last completed step; Lightning's best-by-``val/EPDMS``
checkpoint only rewrote ``last.ckpt`` when the score improved.

The generators are captured when the checkpoint is written and restored right before the first
training batch after a resume: nothing between those two points in an uninterrupted run draws from
them (the loaders have their own generators).
"""

from __future__ import annotations

import io
import random
from pathlib import Path
from typing import Any

import lightning.pytorch as pl
import numpy as np
import torch
from lightning.pytorch.callbacks import Checkpoint

from superad_contracts.atomic import write_bytes_atomic

#: File name of the resume checkpoint inside ``<run>/checkpoints/``.
LAST = "last.ckpt"


def rng_state() -> dict[str, Any]:
    """The state of every random generator that training draws from, as tensors, ints and lists only
    (checkpoints are read back with torch's ``weights_only`` unpickler, which refuses numpy arrays)."""
    # numpy's legacy global generator is the one seed_everything seeds and libraries draw from.
    name, keys, pos, has_gauss, cached = np.random.get_state()  # noqa: NPY002
    state: dict[str, Any] = {
        "torch": torch.get_rng_state(),
        "numpy": {
            "name": name,
            "keys": torch.from_numpy(keys.astype(np.int64)),
            "pos": int(pos),
            "has_gauss": int(has_gauss),
            "cached": float(cached),
        },  # fmt: skip
        "python": random.getstate(),
    }
    if torch.cuda.is_available() and torch.cuda.is_initialized():
        state["cuda"] = torch.cuda.get_rng_state_all()
    return state


def set_rng_state(state: dict[str, Any]) -> None:
    """Put every generator back to ``state`` (from ``rng_state``)."""
    torch.set_rng_state(state["torch"])
    n = state["numpy"]
    keys = n["keys"].numpy().astype(np.uint32)
    np.random.set_state((n["name"], keys, n["pos"], n["has_gauss"], n["cached"]))  # noqa: NPY002
    random.setstate(state["python"])
    if "cuda" in state and torch.cuda.is_available():
        torch.cuda.set_rng_state_all(state["cuda"])


class ResumeCheckpoint(Checkpoint):
    """Writes ``<dirpath>/last.ckpt`` every ``every_n_steps`` steps (0: never mid-epoch) and every epoch.

    Its state in the checkpoint is the generators' state and the position in the epoch; on load it
    positions the datamodule's ``EpochOrder`` (``SceneDataModule.resume_at``) and restores the
    generators before the next training batch.

    Lightning logs a step's metrics after ``on_train_batch_end`` and an epoch's after
    ``on_train_epoch_end``, the hooks where a checkpoint of that step or epoch must be taken. So the
    checkpoint is taken there (serialised at once) but written only at the next batch's start or at
    the end of training, when those metrics are in MLflow: a kill then never leaves a checkpoint ahead
    of the logged history (a resumed run re-logs the steps after its checkpoint; ``RunLogger`` drops
    the entries MLflow already holds).
    """

    def __init__(self, dirpath: Path, every_n_steps: int) -> None:
        if every_n_steps < 0:
            raise ValueError(f"every_n_steps must be >= 0, got {every_n_steps}")
        self.path = Path(dirpath) / LAST
        self.every_n_steps = every_n_steps
        self._position: tuple[int, int] = (0, 0)
        self._pending_rng: dict[str, Any] | None = None
        self._unwritten: bytes | None = None
        self._taken_at_step = -1

    @property
    def state_key(self) -> str:
        return "ResumeCheckpoint"

    def _take(self, trainer: pl.Trainer, epoch: int, batches_done: int) -> None:
        if trainer.sanity_checking or self._taken_at_step == trainer.global_step:
            return
        self._position = (epoch, batches_done)
        # What ``Trainer.save_checkpoint`` writes, without writing it yet (see the class docstring).
        checkpoint = trainer._checkpoint_connector.dump_checkpoint(weights_only=False)
        if trainer.is_global_zero:
            buffer = io.BytesIO()
            torch.save(checkpoint, buffer)
            self._unwritten = buffer.getvalue()
        self._taken_at_step = trainer.global_step

    def _write(self, trainer: pl.Trainer) -> None:
        if self._unwritten is not None:
            self.path.parent.mkdir(parents=True, exist_ok=True)
            write_bytes_atomic(self.path, self._unwritten)
            self._unwritten = None

    def on_train_batch_end(
        self, trainer: pl.Trainer, pl_module: pl.LightningModule, outputs: Any, batch: Any, batch_idx: int
    ) -> None:
        """Mid-epoch checkpoint every ``every_n_steps`` optimiser steps."""
        done = batch_idx + 1
        if done >= trainer.num_training_batches:
            return  # the epoch-end checkpoint (after validation) follows
        if self.every_n_steps and trainer.global_step % self.every_n_steps == 0:
            self._take(trainer, trainer.current_epoch, done)

    def on_train_epoch_end(self, trainer: pl.Trainer, pl_module: pl.LightningModule) -> None:
        """Epoch-end checkpoint, after the epoch's validation and after the best checkpoint's update
        (Lightning calls checkpoint callbacks last, in the order they were given)."""
        self._take(trainer, trainer.current_epoch + 1, 0)

    def on_train_batch_start(
        self, trainer: pl.Trainer, pl_module: pl.LightningModule, batch: Any, batch_idx: int
    ) -> None:
        """Write the checkpoint taken after the previous step; restore the generators after a resume."""
        self._write(trainer)
        if self._pending_rng is not None:
            set_rng_state(self._pending_rng)
            self._pending_rng = None

    def on_train_end(self, trainer: pl.Trainer, pl_module: pl.LightningModule) -> None:
        """Write the last epoch's checkpoint (its metrics are logged by now)."""
        self._write(trainer)

    def state_dict(self) -> dict[str, Any]:
        """Generators and position, captured at the moment the checkpoint is taken."""
        epoch, batches_done = self._position
        return {"rng": rng_state(), "epoch": epoch, "batches_done": batches_done}

    def load_state_dict(self, state_dict: dict[str, Any]) -> None:
        """Keep the generators for the next training batch and the position for the data order."""
        self._pending_rng = state_dict["rng"]
        self._position = (int(state_dict["epoch"]), int(state_dict["batches_done"]))

    def on_fit_start(self, trainer: pl.Trainer, pl_module: pl.LightningModule) -> None:
        """Tell the datamodule where the restored run stands in navtrain's order."""
        if self._pending_rng is not None:
            epoch, batches_done = self._position
            trainer.datamodule.resume_at(epoch, batches_done)
