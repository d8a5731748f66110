"""Which loss terms each variant trains, and that the weighted total is the lambda-weighted sum."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from superad.config import load_config
from superad.modeling.driving_model import DrivingModel
from superad.modeling.loss import TERMS, TrainingLoss, active_terms
from superad.scene_data.batch import Batch, collate_samples

_PLAN = ("cls", "traj", "traj_all", "rank", "comfort")
EXPECTED_TERMS = {
    "bev": ("perc", "focal", "dice", "det", *_PLAN),
    "bev_vector_unc": ("perc", "focal", "dice", "det", "vector", *_PLAN),
    "bev_seg": ("perc", "focal", "dice", "det", *_PLAN),
    "bev_seg_unc": ("perc", "focal", "dice", "det", *_PLAN),
    "bev_seg_lane": ("perc", "focal", "dice", "det", *_PLAN, "intent", "center"),
    "full": ("perc", "focal", "dice", "det", *_PLAN, "intent", "center"),
}


@pytest.mark.parametrize("variant", sorted(EXPECTED_TERMS))
def test_active_terms_follow_the_variant(variant: str) -> None:
    assert active_terms(load_config("smoke", variant=variant)) == EXPECTED_TERMS[variant]


def test_a_zero_lambda_drops_its_term_and_all_zero_is_an_error() -> None:
    cfg = load_config("smoke", variant="full", overrides=["loss.center=0", "loss.dice=0"])
    assert "center" not in active_terms(cfg) and "dice" not in active_terms(cfg)
    zeros = [f"loss.{t}=0" for t in TERMS]
    with pytest.raises(ValueError, match="every lambda is 0"):
        TrainingLoss(load_config("smoke", variant="full", overrides=zeros))


@pytest.fixture(scope="module")
def smoke_batch(smoke_samples) -> Batch:
    """Four generated navtrain scenes of the smoke profile, collated as the DataModule does."""
    return collate_samples(smoke_samples)


@pytest.mark.parametrize("variant", ["full", "bev_vector_unc"])
def test_total_is_the_weighted_sum_and_every_term_gets_gradient(variant: str, smoke_batch: Batch) -> None:
    cfg = load_config("smoke", variant=variant, overrides=["loss.traj=2.5", "loss.rank=0.25"])
    anchors = np.stack([smoke_batch.trajectory.numpy()[i % 4] for i in range(cfg.planner.num_anchors)])
    torch.manual_seed(0)
    model, loss_fn = DrivingModel(cfg, anchors), TrainingLoss(cfg)
    terms = loss_fn(model(smoke_batch), smoke_batch, model)
    assert set(EXPECTED_TERMS[variant]) <= set(terms)
    expected = sum(getattr(cfg.loss, t) * terms[t] for t in EXPECTED_TERMS[variant])
    total = loss_fn.total(terms)
    assert torch.allclose(total, expected)
    assert all(torch.isfinite(v) for v in terms.values())
    total.backward()
    # The planner and the perception trunk both learn from the total.
    assert model.planner.layers[0].parameters().__next__().grad is not None
    assert any(p.grad is not None and p.grad.abs().sum() > 0 for p in model.perception.backbone.parameters())


@pytest.mark.parametrize("traj_all", [2.0, 0.0])
def test_a_gradient_reaches_every_candidate(traj_all: float, smoke_batch: dict) -> None:
    """With L_traj_all or L_center (both over every candidate) every candidate's poses (every layer) get a
    gradient from the total; without them only the positive and the selected candidate do (cls and rank
    reach the confidence logits only; L_intent matches poses without gradient)."""
    center = 0.1 if traj_all > 0 else 0.0
    cfg = load_config(
        "smoke", variant="full", overrides=[f"loss.traj_all={traj_all}", f"loss.center={center}"]
    )
    experts = smoke_batch.trajectory.numpy()
    shift = np.linspace(-3.0, 3.0, cfg.planner.num_anchors)
    anchors = np.stack([experts[i % 4] + [0.0, s, 0.0] for i, s in enumerate(shift)]).astype(np.float32)
    torch.manual_seed(0)
    model, loss_fn = DrivingModel(cfg, anchors), TrainingLoss(cfg)
    out = model(smoke_batch)
    for layer in out.planner.layers:
        layer.trajectories.retain_grad()
    loss_fn.total(loss_fn(out, smoke_batch, model)).backward()
    for layer in out.planner.layers:
        reached = layer.trajectories.grad.abs().sum(dim=(2, 3)) > 0  # (B, K)
        if traj_all > 0:
            assert bool(reached.all()), reached
        else:
            assert int(reached.sum(dim=1).max()) <= 2, reached


def test_l_center_reaches_every_candidate(smoke_batch: dict) -> None:
    """L_center is applied over the candidates (paper Eq. 6 for every predicted trajectory): alone among
    the pose losses it gives every candidate a gradient."""
    cfg = load_config(
        "smoke", variant="full", overrides=["loss.traj_all=0.0", "loss.traj=0.0", "loss.center=1.0"]
    )
    torch.manual_seed(0)
    experts = smoke_batch.trajectory.numpy()
    shift = np.linspace(-3.0, 3.0, cfg.planner.num_anchors)
    anchors = np.stack([experts[i % 4] + [0.0, s, 0.0] for i, s in enumerate(shift)]).astype(np.float32)
    model, loss_fn = DrivingModel(cfg, anchors), TrainingLoss(cfg)
    out = model(smoke_batch)
    for layer in out.planner.layers:
        layer.trajectories.retain_grad()
    terms = loss_fn(out, smoke_batch, model)
    assert float(terms["center"]) > 0
    terms["center"].backward()
    follows = smoke_batch.lane_follow.any(dim=1) & smoke_batch.centerline_segment_mask.any(dim=1)
    for layer in out.planner.layers:
        reached = layer.trajectories.grad[..., :2].abs().sum(dim=(2, 3)) > 0  # (B, K)
        assert bool(reached[follows].all()), reached


@pytest.mark.parametrize("target", ["anchor", "candidate"])
def test_cls_target_picks_the_positive_cls_trains(target: str, smoke_batch: Batch) -> None:
    """loss.cls_target: `anchor` trains the anchor nearest the expert as the positive, `candidate` the
    candidate whose decoded plan is nearest (per layer). The anchors here are the experts at other speeds,
    which the ego-anchored candidates re-time to the car's own, so the two differ; L_traj keeps the
    anchor's positive either way."""
    from superad_losses.planning import cls_loss, positive_candidate_index, traj_loss

    cfg = load_config("smoke", variant="bev", overrides=[f"loss.cls_target={target}"])
    experts = smoke_batch.trajectory.numpy()
    scale = np.linspace(0.3, 1.7, cfg.planner.num_anchors)
    anchors = np.stack([experts[i % 4] * [s, 1.0, 1.0] for i, s in enumerate(scale)]).astype(np.float32)
    torch.manual_seed(0)
    model, loss_fn = DrivingModel(cfg, anchors), TrainingLoss(cfg)
    out = model(smoke_batch)
    assert model.evidence(out.perception, out.maps).score_fn is None  # bev: no path scores in cls
    terms = loss_fn(out, smoke_batch, model)
    expert = smoke_batch.trajectory
    by_anchor = positive_candidate_index(model.planner.anchors, expert)
    cls, traj, differ = 0.0, 0.0, False
    for layer in out.planner.layers:
        by_plan = positive_candidate_index(layer.trajectories.detach(), expert)
        differ |= bool((by_plan != by_anchor).any())
        cls = cls + cls_loss(layer.confidence_logits, by_anchor if target == "anchor" else by_plan)
        traj = traj + traj_loss(layer.trajectories, expert, by_anchor)
    assert differ, "the decoded plans' nearest candidate equals the anchors': the test would not tell"
    assert torch.allclose(terms["cls"], cls) and torch.allclose(terms["traj"], traj)


def test_an_unknown_cls_target_is_named() -> None:
    with pytest.raises(ValueError, match="cls_target"):
        load_config("smoke", variant="full", overrides=["loss.cls_target=nearest"])
