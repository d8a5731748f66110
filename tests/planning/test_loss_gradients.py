"""Every planning / lane loss sends gradient into the decoder (the training composition of issue 7)."""

from __future__ import annotations

import pytest
import torch

from superad_losses.planning import (
    center_loss,
    cls_loss,
    intent_loss,
    positive_candidate_index,
    rank_loss,
    traj_loss,
)
from superad_planning import ScoringConfig, map_score_fn, path_min_scores


def _decoder_grad_norm(planner) -> float:
    total = 0.0
    for p in planner.layers.parameters():
        if p.grad is not None:
            assert torch.isfinite(p.grad).all()
            total += float(p.grad.norm())
    return total


@pytest.mark.parametrize("name", ["cls", "traj", "rank", "intent", "center"])
def test_each_loss_reaches_the_decoder(name, planner, inputs, grid, trajectories_factory) -> None:
    planner.train()
    expert = torch.from_numpy(trajectories_factory(2, seed=9))
    lane_follow = torch.tensor([[True] * 8, [True] * 4 + [False] * 4])
    out = planner.forward_train(inputs, torch.Generator().manual_seed(0))
    pos = positive_candidate_index(planner.anchors, expert)
    # A centerline along x, 4 m to the left, as one long segment.
    segments = torch.tensor([[[[grid.x_min, 4.0], [grid.x_max, 4.0]]]] * 2)
    segment_mask = torch.ones(2, 1, dtype=torch.bool)
    s_map = torch.rand(2, grid.height, grid.width, generator=torch.Generator().manual_seed(1)) * 0.5 + 0.5
    path = path_min_scores(out.trajectories.detach(), map_score_fn(s_map, grid), ScoringConfig())
    losses = {
        "cls": lambda: cls_loss(out.confidence_logits, pos, path),
        "traj": lambda: traj_loss(out.trajectories, expert, pos),
        "rank": lambda: rank_loss(out.confidence_logits, out.trajectories, expert, path),
        "intent": lambda: intent_loss(
            out.trajectories[..., :2], out.intent_logits, expert[..., :2], lane_follow
        ),
        "center": lambda: center_loss(
            out.trajectories[..., :2], expert[..., :2], lane_follow, segments, segment_mask
        ),
    }
    loss = losses[name]()
    assert torch.isfinite(loss) and float(loss.detach()) > 0
    planner.zero_grad()
    loss.backward()
    assert _decoder_grad_norm(planner) > 0
