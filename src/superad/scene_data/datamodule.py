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


class SceneDataModule(pl.LightningDataModule):
    """navtrain for fitting, ``eval.val_split`` for validation; any split on demand via ``dataset``."""

    def __init__(self, cfg: SuperADConfig) -> None:
        super().__init__()
        self.cfg = cfg
        self._cache: OpenCache | None = None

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

    def train_dataloader(self) -> DataLoader:
        """Shuffled navtrain batches (the seed fixes the order); the last partial batch is dropped."""
        return DataLoader(
            self.dataset("navtrain"),
            batch_size=self.cfg.data.batch_size,
            shuffle=True,
            drop_last=len(self.dataset("navtrain")) > self.cfg.data.batch_size,
            num_workers=self.cfg.data.num_workers,
            collate_fn=collate_samples,
            persistent_workers=self.cfg.data.num_workers > 0,
            pin_memory=self.cfg.data.pin_memory and torch.cuda.is_available(),
        )

    def val_dataloader(self) -> DataLoader:
        """Validation split batches in cache order."""
        return DataLoader(
            self.dataset(self.cfg.eval.val_split),
            batch_size=self.cfg.data.eval_batch_size,
            shuffle=False,
            num_workers=self.cfg.data.num_workers,
            collate_fn=collate_samples,
        )
