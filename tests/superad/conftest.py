"""Shared fixtures of the root-package tests."""

from __future__ import annotations

import pytest

from superad.config import load_config
from superad.scene_data.dataset import TrainingSample
from superad_planning.centerline import centerline_distance_map
from superad_scenes.generate import generate_scene


@pytest.fixture(scope="session")
def smoke_samples() -> list[TrainingSample]:
    """Four generated navtrain scenes of the smoke profile, as the dataset yields them."""
    cfg = load_config("smoke", variant="full")
    samples = []
    for i in range(4):
        sample, _ = generate_scene("navtrain", i, 0, cfg.scenes)
        dist = centerline_distance_map(sample.bev_semantic, cfg.scenes.bev.resolution)
        fields = {k: getattr(sample, k) for k in sample.__dataclass_fields__}
        samples.append(TrainingSample(**fields, centerline_distance=dist))
    return samples
