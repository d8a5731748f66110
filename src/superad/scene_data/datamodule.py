"""The Lightning DataModule over a superad-scenes cache.

``prepare_data`` builds the cache when it is missing (once, under a file lock shared by sweep workers);
``setup`` opens it. Scoring predictions on its splits is ``evaluation.SplitScorer``'s job (handed
``datamodule.cache``): data sits below evaluation and never imports it.
"""

from __future__ import annotations

import lightning.pytorch as pl
import torch
from torch.utils.data import DataLoader

from superad.config import SuperADConfig
from superad.scene_data.batch import collate_samples
from superad.scene_data.cache import OpenCache, ensure_cache, open_cache
from superad.scene_data.dataset import SceneDataset
from superad.scene_data.order import EpochOrder


class SceneDataModule(pl.LightningDataModule):
    """navtrain for fitting, ``eval.val_split`` for validation; any split on demand via ``dataset``."""

    def __init__(self, cfg: SuperADConfig) -> None:
        super().__init__()
        self.cfg = cfg
        self._cache: OpenCache | None = None
        self._resume: tuple[int, int] | None = None
        self._order: EpochOrder | None = None

    def prepare_data(self) -> None:
        """Build the cache if it is missing (progress bar; a lock makes concurrent callers wait)."""
        ensure_cache(self.cfg)

    def setup(self, stage: str | None = None) -> None:
        """Open the cache (every rank)."""
        if self._cache is None:
            self._cache = open_cache(self.cfg)

    @property
    def cache(self) -> OpenCache:
        """The open cache (``setup`` is run on first use)."""
        if self._cache is None:
            self.setup()
        assert self._cache is not None
        return self._cache

    def dataset(self, split: str) -> SceneDataset:
        """The torch Dataset of one split."""
        return SceneDataset(self.cache, split, self.cfg)

    def resume_at(self, epoch: int, batches_done: int) -> None:
        """Continue navtrain's order at ``epoch`` after its first ``batches_done`` batches (per rank).

        Lightning may build the train loader before a checkpoint is restored (the optimiser schedule
        asks for the number of steps), so a loader that exists already is positioned too.
        """
        self._resume = (epoch, batches_done)
        if self._order is not None:
            self._position(self._order)

    def _position(self, order: EpochOrder) -> None:
        if self._resume is not None:
            epoch, batches_done = self._resume
            order.resume_at(epoch, min(order.share, batches_done * self.cfg.data.batch_size))

    def train_dataloader(self) -> DataLoader:
        """Shuffled navtrain batches, the order a pure function of (seed, epoch) (``EpochOrder``); the
        last partial batch is dropped. The loader draws its worker seeds from its own generator, never
        from the global one, so that resuming leaves the training's random draws as they were."""
        dataset = self.dataset("navtrain")
        # Each DDP rank deals itself its share of the order (see EpochOrder for why not Lightning).
        rank, world = (self.trainer.global_rank, self.trainer.world_size) if self.trainer else (0, 1)
        self._order = order = EpochOrder(len(dataset), self.cfg.seed, rank, world)
        self._position(order)
        return DataLoader(
            dataset,
            batch_size=self.cfg.data.batch_size,
            sampler=order,
            drop_last=len(dataset) > self.cfg.data.batch_size,
            num_workers=self.cfg.data.num_workers,
            collate_fn=collate_samples,
            persistent_workers=self.cfg.data.num_workers > 0,
            pin_memory=self.cfg.data.pin_memory and torch.cuda.is_available(),
            generator=torch.Generator().manual_seed(self.cfg.seed),
        )

    def val_dataloader(self) -> DataLoader:
        """Validation split batches in cache order."""
        return DataLoader(
            self.dataset(self.cfg.eval.val_split),
            batch_size=self.cfg.data.eval_batch_size,
            shuffle=False,
            num_workers=self.cfg.data.num_workers,
            collate_fn=collate_samples,
            generator=torch.Generator().manual_seed(self.cfg.seed),
        )
