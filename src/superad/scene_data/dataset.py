"""A torch Dataset over one split of an open scene cache: ``SceneSample``s plus the L_center target."""

from __future__ import annotations

import dataclasses

import numpy as np
from torch.utils.data import Dataset

from superad.config import SuperADConfig
from superad.scene_data.cache import OpenCache
from superad.scene_data.centerlines import MAX_SEGMENTS, centerline_segments
from superad_contracts import SceneSample
from superad_eval import ScoringScene


@dataclasses.dataclass(frozen=True, eq=False)
class TrainingSample(SceneSample):
    """A SceneSample with the L_center target added (computed here so the loaders share the work)."""

    centerline_segments: np.ndarray = dataclasses.field(
        default_factory=lambda: np.zeros((MAX_SEGMENTS, 2, 2), np.float32)
    )
    """float32 ``(S, 2, 2)``: ego-frame segments of the vector lane centerlines near the grid, nearest first
    (``scene_data.centerlines``)."""
    centerline_segment_mask: np.ndarray = dataclasses.field(
        default_factory=lambda: np.zeros(MAX_SEGMENTS, bool)
    )
    """bool ``(S,)``: which rows of ``centerline_segments`` are real (all False: no lane near the ego)."""


def training_sample(sample: SceneSample, scene: ScoringScene, cfg: SuperADConfig) -> TrainingSample:
    """``sample`` with its L_center target from the scene's vector centerlines (``scene`` is its scoring
    scene: same token)."""
    if scene.token != sample.token:
        raise ValueError(f"training_sample: scoring scene {scene.token!r} is not sample {sample.token!r}")
    segments, mask = centerline_segments(scene, cfg.perception.grid)
    fields = {f.name: getattr(sample, f.name) for f in dataclasses.fields(SceneSample)}
    return TrainingSample(**fields, centerline_segments=segments, centerline_segment_mask=mask)


class SceneDataset(Dataset):
    """Samples of one split in cache order; item ``i`` is a ``TrainingSample``."""

    def __init__(self, cache: OpenCache, split: str, cfg: SuperADConfig) -> None:
        self.cache = cache
        self.split = split
        self.cfg = cfg
        self.tokens = cache.tokens(split)
        if not self.tokens:
            raise ValueError(f"split {split!r} of the scene cache {cache.path} holds no scenes")

    def __len__(self) -> int:
        return len(self.tokens)

    def __getitem__(self, index: int) -> TrainingSample:
        sample = self.cache.sample(self.split, index)
        # The scoring scenes hold the map's vector centerlines; the cache loads a split's once per process.
        scene = self.cache.scoring_scenes(self.split)[sample.token]
        return training_sample(sample, scene, self.cfg)
