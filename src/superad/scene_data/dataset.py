"""A torch Dataset over one split of an open scene cache: ``SceneSample``s plus the centerline distances."""

from __future__ import annotations

import dataclasses

import numpy as np
from torch.utils.data import Dataset

from superad.config import SuperADConfig
from superad.scene_data.cache import OpenCache
from superad_contracts import SceneSample
from superad_planning.centerline import centerline_distance_map


@dataclasses.dataclass(frozen=True, eq=False)
class TrainingSample(SceneSample):
    """A SceneSample with the L_center target added (computed here so the loaders share the work)."""

    centerline_distance: np.ndarray = dataclasses.field(default_factory=lambda: np.zeros((0, 0), np.float32))
    """float32 ``(H, W)``: metres from each BEV pixel centre to the nearest centerline pixel (all NaN when
    the raster has no centerline)."""


class SceneDataset(Dataset):
    """Samples of one split in cache order; item ``i`` is a ``TrainingSample``."""

    def __init__(self, cache: OpenCache, split: str, cfg: SuperADConfig) -> None:
        self.cache = cache
        self.split = split
        self.tokens = cache.tokens(split)
        self.resolution = cfg.scenes.bev.resolution
        if not self.tokens:
            raise ValueError(f"split {split!r} of the scene cache {cache.path} holds no scenes")

    def __len__(self) -> int:
        return len(self.tokens)

    def __getitem__(self, index: int) -> TrainingSample:
        sample = self.cache.sample(self.split, index)
        distance = centerline_distance_map(sample.bev_semantic, self.resolution)
        fields = {f.name: getattr(sample, f.name) for f in dataclasses.fields(SceneSample)}
        return TrainingSample(**fields, centerline_distance=distance)
