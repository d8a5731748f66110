"""The visibility label is target-side: the model's forward passes never read it."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
import torch

from superad.config import load_config
from superad.modeling.driving_model import DrivingModel
from superad.scene_data.batch import Batch, collate_samples


class _GuardedBatch(Batch):
    """A batch whose ``bev_visibility`` raises when anything reads it."""

    def __getattribute__(self, name: str):
        if name == "bev_visibility":
            raise AssertionError("the model read bev_visibility, a target-side label")
        return super().__getattribute__(name)


def _guarded(batch: Batch) -> _GuardedBatch:
    return _GuardedBatch(
        **{f.name: object.__getattribute__(batch, f.name) for f in dataclasses.fields(batch)}
    )


@pytest.mark.parametrize("variant", ["full", "bev_vector_unc"])
def test_model_forward_and_plan_never_read_visibility(variant: str, smoke_samples) -> None:
    cfg = load_config("smoke", variant=variant)
    batch = collate_samples(smoke_samples[:2])
    assert batch.bev_visibility.shape == batch.bev_semantic.shape  # the label is there, in the batch
    experts = np.stack([s.trajectory for s in smoke_samples])
    anchors = experts[np.arange(cfg.planner.num_anchors) % len(experts)]
    torch.manual_seed(0)
    model = DrivingModel(cfg, anchors).eval()
    guarded = _guarded(batch)
    with pytest.raises(AssertionError, match="bev_visibility"):
        guarded.bev_visibility  # noqa: B018 (the guard itself works)
    model(guarded)
    model.plan(guarded)
