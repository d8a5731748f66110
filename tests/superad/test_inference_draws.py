"""predict_split_draws: one pass over a split for several inference-noise draws gives, per draw, exactly
what predict_split gives for that draw alone, with one perception pass per batch."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from superad.config import load_config
from superad.evaluation.inference import predict_split, predict_split_draws
from superad.modeling.driving_model import DrivingModel


@pytest.mark.parametrize("variant", ["bev_seg_unc", "bev_vector_unc"])
def test_every_draw_equals_its_own_prediction(
    variant: str, smoke_samples, monkeypatch: pytest.MonkeyPatch
) -> None:
    cfg = load_config("smoke", variant=variant, overrides=["data.eval_batch_size=3"])
    torch.manual_seed(0)
    experts = np.stack([s.trajectory for s in smoke_samples])
    k = cfg.planner.num_anchors
    anchors = experts[np.arange(k) % len(experts)] + np.random.default_rng(0).normal(0, 0.5, (k, 8, 3))
    model = DrivingModel(cfg, anchors.astype(np.float32))
    alone = [
        predict_split(model, smoke_samples, cfg, draw=d, pictures=2, uncertainty_scenes=2) for d in range(3)
    ]

    perceived: list[int] = []
    real = model.perceive
    monkeypatch.setattr(model, "perceive", lambda batch: perceived.append(len(batch)) or real(batch))
    together = predict_split_draws(
        model, smoke_samples, cfg, draws=range(3), pictures=2, uncertainty_scenes=2
    )
    assert perceived == [3, 1]  # once per batch, not once per batch and draw
    assert len(together) == 3
    for d, (one, many) in enumerate(zip(alone, together)):
        assert one.trajectories.keys() == many.trajectories.keys()
        for token, plan in one.trajectories.items():
            np.testing.assert_array_equal(many.trajectories[token], plan, err_msg=f"draw {d} {token}")
        assert many.chosen_index == one.chosen_index
        assert many.perception == alone[0].perception
    # The draws really differ (the noise reaches the plans), so the comparison above has teeth.
    assert any(
        not np.array_equal(together[0].trajectories[t], together[1].trajectories[t])
        for t in together[0].trajectories
    )
    assert len(together[0].pictures) == 2 and together[1].pictures == [] and together[2].pictures == []
    assert together[0].uncertainty is not None and together[1].uncertainty is None
    np.testing.assert_array_equal(together[0].pictures[1].s_safe, alone[0].pictures[1].s_safe)
