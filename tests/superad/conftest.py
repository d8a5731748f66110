"""Shared fixtures of the root-package tests."""

from __future__ import annotations

import pytest

from superad.config import load_config
from superad.scene_data.dataset import TrainingSample, training_sample
from superad_scenes.generate import generate_scene


@pytest.fixture(scope="session")
def smoke_samples() -> list[TrainingSample]:
    """Four generated navtrain scenes of the smoke profile, as the dataset yields them."""
    cfg = load_config("smoke", variant="full")
    samples = []
    for i in range(4):
        sample, scene = generate_scene("navtrain", i, 0, cfg.scenes)
        samples.append(training_sample(sample, scene, cfg))
    return samples
