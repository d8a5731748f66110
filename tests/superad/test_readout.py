"""The segmentation read-out: computed once per batch, carried on the output, sigma by one rule; and the
app asking the scorer registry (not mode names) which evidence to compute."""

from __future__ import annotations

from dataclasses import dataclass
from typing import ClassVar

import lightning.pytorch as pl
import numpy as np
import pytest
import torch
from torch.utils.data import DataLoader

import superad.modeling.driving_model as driving_model
from superad.config import load_config, uses_sigma
from superad.evaluation.inference import predict_split
from superad.lightning_module import SuperADModule
from superad.modeling.driving_model import DrivingModel
from superad.scene_data.batch import collate_samples
from superad.scene_data.dataset import TrainingSample
from superad_perception.uncertainty import safe_score, uncertainty_maps
from superad_planning import SCORERS, CandidateScores, Evidence, ScoringEvidence, register_scorer

VARIANTS = ("bev", "bev_seg", "bev_seg_lane", "bev_seg_unc", "bev_vector_unc", "full")


def _anchors(samples: list[TrainingSample], k: int) -> np.ndarray:
    experts = np.stack([s.trajectory for s in samples])
    jitter = np.random.default_rng(0).normal(0.0, 0.5, (k, 8, 3)).astype(np.float32)
    return experts[np.arange(k) % len(samples)] + jitter


@pytest.fixture
def count_readouts(monkeypatch: pytest.MonkeyPatch) -> list[int]:
    """Every call of the read-out in the app, counted (one entry per call: the batch size)."""
    calls: list[int] = []

    def counted(seg_mu, *args, **kwargs):
        calls.append(seg_mu.shape[0])
        return uncertainty_maps(seg_mu, *args, **kwargs)

    monkeypatch.setattr(driving_model, "uncertainty_maps", counted)
    return calls


@pytest.mark.parametrize("variant", VARIANTS)
def test_sigma_enters_exactly_when_the_variant_trains_it(variant: str, smoke_samples) -> None:
    cfg = load_config("smoke", variant=variant)
    assert uses_sigma(cfg) is cfg.variant.seg_uncertainty
    torch.manual_seed(0)
    model = DrivingModel(cfg, _anchors(smoke_samples, cfg.planner.num_anchors)).eval()
    with torch.no_grad():
        perception = model.perceive(collate_samples(smoke_samples[:2]))
    maps = model.read_out(perception)
    gen = torch.Generator().manual_seed(cfg.seed)
    sigma = perception.seg_sigma if uses_sigma(cfg) else None
    ref = uncertainty_maps(
        perception.seg_mu, sigma, cfg.perception.mc_samples, gen, cfg.perception.drivable_classes
    )
    for name in ("p_bar", "p_pos", "entropy", "s_safe"):
        assert torch.equal(getattr(maps, name), getattr(ref, name)), name
    if not uses_sigma(cfg):
        # Deterministic read-out: p-bar is softmax(mu), whatever the untrained sigma head says.
        torch.testing.assert_close(maps.p_bar, perception.seg_mu.softmax(dim=1))


@pytest.mark.parametrize("variant", ["full", "bev_seg", "bev", "bev_vector_unc"])
def test_one_readout_per_validation_batch(variant: str, smoke_samples, count_readouts) -> None:
    cfg = load_config("smoke", variant=variant)
    module = SuperADModule.from_config(cfg, _anchors(smoke_samples, cfg.planner.num_anchors))
    trainer = pl.Trainer(
        accelerator="cpu",
        logger=False,
        enable_checkpointing=False,
        enable_progress_bar=False,
        enable_model_summary=False,
    )
    loader = DataLoader(smoke_samples, batch_size=2, collate_fn=collate_samples)
    trainer.validate(module, dataloaders=loader, verbose=False)
    # The loss's path scores and the selection share the batch's read-out; a scorer without map
    # evidence needs none in validation (which only selects; metrics come from predict_split).
    expected = [2, 2] if module.model.scorer.evidence.reads_map else []
    assert count_readouts == expected


@pytest.mark.parametrize("variant", ["full", "bev"])
def test_one_readout_per_prediction_batch_feeds_planner_metrics_and_pictures(
    variant: str, smoke_samples, count_readouts
) -> None:
    cfg = load_config("smoke", variant=variant, overrides=["data.eval_batch_size=2"])
    torch.manual_seed(0)
    model = DrivingModel(cfg, _anchors(smoke_samples, cfg.planner.num_anchors))
    preds = predict_split(model, smoke_samples, cfg, pictures=3)
    assert count_readouts == [2, 2]
    assert len(preds.pictures) == 3 and len(preds.trajectories) == 4
    # The third picture is sample 0 of the second batch: it shows that batch's read-out.
    batch = collate_samples(smoke_samples[2:])
    with torch.no_grad():
        maps = model.read_out(model.perceive(batch))
    np.testing.assert_array_equal(preds.pictures[2].s_safe, maps.s_safe[0].numpy())
    np.testing.assert_array_equal(preds.pictures[2].bev_pred, maps.p_bar[0].argmax(0).numpy())


@dataclass(frozen=True)
class MostDrivableEnd:
    """Toy scorer for the app: the candidate whose last pose reads the highest p_pos."""

    name: ClassVar[str] = "toy_most_drivable_end"
    evidence: ClassVar[Evidence] = Evidence.DRIVABLE_PROB

    def score(self, trajectories, confidence_logits, evidence: ScoringEvidence, config) -> CandidateScores:
        end = evidence.need_score_fn(self.name, self.evidence)(trajectories[:, :, -1, :2])
        index = end.argmax(dim=1)
        valid = torch.ones_like(end, dtype=torch.bool)
        chosen = trajectories[torch.arange(len(index)), index]
        return CandidateScores(chosen, index, end, valid, torch.zeros_like(index, dtype=torch.bool))


@dataclass(frozen=True)
class NeedsSafe(MostDrivableEnd):
    name: ClassVar[str] = "toy_needs_s_safe"
    evidence: ClassVar[Evidence] = Evidence.S_SAFE


@pytest.fixture
def toy_scorers():
    for scorer in (MostDrivableEnd(), NeedsSafe()):
        register_scorer(scorer)
    yield
    for name in ("toy_most_drivable_end", "toy_needs_s_safe"):
        del SCORERS[name]


def test_a_scorer_registered_here_drives_the_app_by_its_evidence(toy_scorers, smoke_samples) -> None:
    cfg = load_config("smoke", variant="bev_seg", overrides=["planner.scoring.mode=toy_most_drivable_end"])
    torch.manual_seed(0)
    model = DrivingModel(cfg, _anchors(smoke_samples, cfg.planner.num_anchors)).eval()
    out = model.plan(collate_samples(smoke_samples), torch.Generator().manual_seed(0))
    # Independent reference: the pixel of p_pos containing each candidate's last pose (nearest read).
    grid, ends = cfg.perception.grid, out.planner.trajectories[:, :, -1, :2]
    r = ((ends[..., 0] - grid.x_min) // grid.resolution).long().clamp(0, grid.height - 1)
    c = ((ends[..., 1] - grid.y_min) // grid.resolution).long().clamp(0, grid.width - 1)
    inside = (ends[..., 0] >= grid.x_min) & (ends[..., 0] < grid.x_max)
    inside &= (ends[..., 1] >= grid.y_min) & (ends[..., 1] < grid.y_max)
    values = out.maps.p_pos[torch.arange(4)[:, None], r, c]
    values = torch.where(inside, values, cfg.planner.scoring.outside_score)
    assert out.selection.chosen_index.tolist() == values.argmax(dim=1).tolist()
    # S_safe evidence is the read-out's S_safe with or without sigma: with the deterministic variant
    # it is S_safe of softmax(mu), the same map the planner reads.
    cfg = load_config("smoke", variant="bev_seg", overrides=["planner.scoring.mode=toy_needs_s_safe"])
    model = DrivingModel(cfg, _anchors(smoke_samples, cfg.planner.num_anchors)).eval()
    out = model.plan(collate_samples(smoke_samples), torch.Generator().manual_seed(0))
    torch.testing.assert_close(out.maps.s_safe, safe_score(out.maps.p_pos))
    torch.testing.assert_close(out.maps.p_bar, torch.softmax(out.perception.seg_mu, 1))


def test_the_app_calls_the_readout_in_one_place(repo_root) -> None:
    callers = sorted(
        str(path.relative_to(repo_root))
        for path in (repo_root / "src" / "superad").rglob("*.py")
        if "uncertainty_maps(" in path.read_text(encoding="utf-8")
    )
    assert callers == ["src/superad/modeling/driving_model.py"]
