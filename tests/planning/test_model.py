"""DiffusionPlanner: shapes, seeded determinism, anchor loading, input checks, and a CPU overfit."""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
import torch

from superad_planning import DiffusionPlanner, PlannerConfig, ScoringConfig, ScoringEvidence, save_anchors


def test_training_forward_shapes_and_noise_level(planner, inputs, tiny_config) -> None:
    planner.train()
    out = planner.forward_train(inputs, torch.Generator().manual_seed(0))
    b, k = 2, tiny_config.num_anchors
    assert out.trajectories.shape == (b, k, 8, 3)
    assert out.confidence_logits.shape == (b, k)
    assert out.intent_logits.shape == (b, k, 8)
    assert len(out.layers) == tiny_config.num_layers
    assert out.timesteps.shape == (b,) and int(out.timesteps.max()) < tiny_config.train_max_t
    # The decoder starts from anchors noised by at most a few metres (sigma_49 ~ 2.7 m along x).
    assert float((out.start_points - planner.anchors[None, ..., :2]).abs().max()) < 12.0
    assert float(out.trajectories[..., 2].detach().abs().max()) <= np.pi


def test_inference_is_deterministic_given_a_seed(planner, inputs) -> None:
    planner.eval()
    a = planner.forward_infer(inputs, torch.Generator().manual_seed(7))
    b = planner.forward_infer(inputs, torch.Generator().manual_seed(7))
    c = planner.forward_infer(inputs, torch.Generator().manual_seed(8))
    torch.testing.assert_close(a.trajectories, b.trajectories, atol=0, rtol=0)
    torch.testing.assert_close(a.confidence_logits, b.confidence_logits, atol=0, rtol=0)
    assert not torch.allclose(a.trajectories, c.trajectories)
    assert a.timesteps.tolist() == [10, 0]
    assert planner.forward_infer(inputs, torch.Generator().manual_seed(7), steps=20).timesteps.numel() == 20


def test_plan_selects_argmax_confidence_without_scoring(planner, inputs) -> None:
    planner.eval()
    out, scores = planner.plan(
        inputs, scoring=ScoringConfig(mode="none"), generator=torch.Generator().manual_seed(0)
    )
    idx = out.confidence_logits.argmax(1)
    torch.testing.assert_close(scores.chosen, out.trajectories[torch.arange(2), idx])


def test_anchors_load_from_config_path(tmp_path: Path, tiny_config, grid, anchors) -> None:
    path = tmp_path / "anchors.npz"
    digest = save_anchors(path, anchors)
    model = DiffusionPlanner(replace(tiny_config, anchor_path=str(path)), grid)
    assert model.anchor_hash == digest
    np.testing.assert_array_equal(model.anchors.numpy(), anchors)
    assert "anchors" in model.state_dict()
    # A checkpoint carries its anchors: loading it into a model built with others updates the hash too.
    other = DiffusionPlanner(tiny_config, grid, anchors + 1.0)
    assert other.anchor_hash != digest
    other.load_state_dict(model.state_dict())
    assert other.anchor_hash == digest
    with pytest.raises(ValueError, match="anchor_path"):
        DiffusionPlanner(tiny_config, grid)
    with pytest.raises(ValueError, match="anchors have shape"):
        DiffusionPlanner(tiny_config, grid, anchors[:3])


def test_bad_inputs_name_the_field(planner, inputs) -> None:
    with pytest.raises(ValueError, match="bev_features"):
        planner.forward_infer(replace(inputs, bev_features=inputs.bev_features[:, :, :5]))
    with pytest.raises(ValueError, match="agent_queries"):
        planner.forward_infer(replace(inputs, agent_queries=inputs.agent_queries[..., :3]))
    with pytest.raises(ValueError, match="ego_status"):
        planner.forward_infer(replace(inputs, ego_status=inputs.ego_status[:, :4]))
    with pytest.raises(ValueError, match="agent_mask"):
        planner.forward_infer(replace(inputs, agent_mask=torch.ones(2, 30)))


def test_agent_mask_hides_agents_and_tolerates_no_agents(planner, inputs) -> None:
    planner.eval()
    gen = lambda: torch.Generator().manual_seed(0)  # noqa: E731
    none_real = replace(inputs, agent_mask=torch.zeros(2, 30, dtype=torch.bool))
    out = planner.forward_infer(none_real, gen())
    assert torch.isfinite(out.trajectories).all()
    # With every agent masked, the agent features must not matter.
    shuffled = replace(none_real, agent_queries=torch.randn_like(inputs.agent_queries))
    torch.testing.assert_close(planner.forward_infer(shuffled, gen()).trajectories, out.trajectories)
    assert not torch.allclose(planner.forward_infer(inputs, gen()).trajectories, out.trajectories)


def test_config_rejects_bad_values() -> None:
    with pytest.raises(ValueError, match="divisible"):
        PlannerConfig(d_model=30, num_heads=4)
    with pytest.raises(ValueError, match="train_max_t"):
        PlannerConfig(train_max_t=2000)
    with pytest.raises(ValueError, match="mode"):
        ScoringConfig(mode="bogus")  # type: ignore[arg-type]
    with pytest.raises(ValueError, match="params.seg: .*discard_below"):
        ScoringConfig(params={"seg": {"discard_below": 1.5}})


def test_tiny_planner_overfits_a_handful_of_experts(
    grid, trajectories_factory, inputs_factory, ego_status_factory
) -> None:
    """Four fixed scenes, 160 Adam steps of a one-layer decoder: the selected candidate must become the
    positive one and its 2-step inference must land near the expert (from ~9 m; the floor is the t = 8
    start noise, ~1 m, which so short a training only partly learns to cancel)."""
    from superad_losses.planning import cls_loss, positive_candidate_index, traj_loss
    from superad_planning import fit_anchors

    torch.manual_seed(0)
    config = PlannerConfig(
        num_anchors=8,
        feature_channels=8,
        d_model=32,
        num_heads=2,
        ffn_dim=64,
        point_embed_dim=16,
        dropout=0.0,
        num_layers=1,
    )
    experts = torch.from_numpy(trajectories_factory(4, seed=3))
    model = DiffusionPlanner(config, grid, fit_anchors(trajectories_factory(100, seed=4), 8))
    inputs = inputs_factory(config, grid, batch=4, seed=1, ego_status=ego_status_factory(experts))
    positive = positive_candidate_index(model.anchors, experts)
    opt = torch.optim.Adam(model.parameters(), lr=5e-3)
    gen = torch.Generator().manual_seed(0)

    def evaluate() -> tuple[float, list[int]]:
        model.eval()
        _, scores = model.plan(
            inputs, scoring=ScoringConfig(mode="none"), generator=torch.Generator().manual_seed(1)
        )
        return float(
            (scores.chosen[..., :2] - experts[..., :2]).norm(dim=-1).mean()
        ), scores.chosen_index.tolist()

    before, _ = evaluate()
    for _ in range(160):
        model.train()
        out = model.forward_train(inputs, gen)
        loss = sum(
            10 * cls_loss(p.confidence_logits, positive) + 8 * traj_loss(p.trajectories, experts, positive)
            for p in out.layers
        )
        opt.zero_grad()
        loss.backward()
        opt.step()
    after, chosen = evaluate()
    assert chosen == positive.tolist()
    assert after < 1.4, (before, after)
    assert after < 0.25 * before, (before, after)


def test_bev_pool_sees_only_the_pooled_features(tiny_config, grid, anchors, inputs) -> None:
    """With bev_pool = 2 the planner must be blind to detail inside 2 x 2 blocks, and only then."""
    coarse = torch.nn.functional.avg_pool2d(inputs.bev_features, 2)
    blocky = replace(
        inputs, bev_features=torch.nn.functional.interpolate(coarse, scale_factor=2, mode="nearest")
    )

    def run(model: DiffusionPlanner, x) -> torch.Tensor:
        return model.eval().forward_infer(x, torch.Generator().manual_seed(0)).trajectories

    torch.manual_seed(0)
    pooled = DiffusionPlanner(replace(tiny_config, bev_pool=2), grid, anchors)
    torch.testing.assert_close(run(pooled, blocky), run(pooled, inputs), atol=1e-5, rtol=1e-5)
    torch.manual_seed(0)
    full = DiffusionPlanner(tiny_config, grid, anchors)
    assert not torch.allclose(run(full, blocky), run(full, inputs), atol=1e-4)
    with pytest.raises(ValueError, match="bev_pool"):
        DiffusionPlanner(replace(tiny_config, bev_pool=3), grid, anchors)


def test_plan_with_a_score_map_never_picks_a_discarded_candidate(planner, inputs, grid) -> None:
    """Everything over 2 m left of the ego is confidently non-drivable: the pick must stay right of it."""
    planner.eval()
    cols_y = grid.y_min + (torch.arange(grid.width) + 0.5) * grid.resolution
    s_safe = torch.where(cols_y > 2.0, 0.02, 0.95).expand(2, grid.height, grid.width).clone()
    # The rear axle's path alone, so the reference is the waypoints' lateral offsets.
    scoring = replace(planner.config.scoring, footprint="axle")
    evidence = ScoringEvidence.from_map(s_safe, grid, scoring)
    out, sel = planner.plan(inputs, evidence, scoring=scoring, generator=torch.Generator().manual_seed(0))
    assert sel.path_scores is not None and sel.valid.shape == (2, planner.config.num_anchors)
    left = out.trajectories[..., 1].amax(-1)  # (B, K) largest lateral offset of each candidate
    assert torch.equal(sel.valid, left < 2.0)
    assert sel.valid.any(dim=1).all(), "the fixture planner should have some candidates right of y = 2"
    assert sel.valid[torch.arange(2), sel.chosen_index].all()


def test_inference_noise_belongs_to_the_model_not_the_call(tiny_config, grid, anchors, inputs) -> None:
    """Without a generator every call, and every sample whatever its batch, starts from the same noise;
    another inference_noise_seed gives another draw; the noise is not saved with the weights."""
    torch.manual_seed(0)
    planner = DiffusionPlanner(tiny_config, grid, anchors).eval()
    a = planner.forward_infer(inputs).trajectories
    torch.testing.assert_close(planner.forward_infer(inputs).trajectories, a, atol=0, rtol=0)
    single = replace(
        inputs,
        bev_features=inputs.bev_features[1:],
        agent_queries=inputs.agent_queries[1:],
        ego_status=inputs.ego_status[1:],
    )
    torch.testing.assert_close(planner.forward_infer(single).trajectories[0], a[1], atol=1e-5, rtol=0)
    other = DiffusionPlanner(replace(tiny_config, inference_noise_seed=1), grid, anchors).eval()
    other.load_state_dict(planner.state_dict())
    assert "inference_noise" not in planner.state_dict()
    assert not torch.allclose(other.forward_infer(inputs).trajectories, a)


def test_inference_draws_are_fixed_per_model_and_independent(planner, inputs) -> None:
    """Draw d is the same on every call; draws differ from each other; a generator and a draw clash."""
    planner.eval()
    d1 = planner.forward_infer(inputs, draw=1).trajectories
    torch.testing.assert_close(planner.forward_infer(inputs, draw=1).trajectories, d1, atol=0, rtol=0)
    assert not torch.allclose(planner.forward_infer(inputs).trajectories, d1)
    assert not torch.allclose(planner.noise_of_draw(1), planner.noise_of_draw(2))
    with pytest.raises(ValueError, match="not both"):
        planner.forward_infer(inputs, torch.Generator().manual_seed(0), draw=1)


def test_noise_scale_zero_starts_from_the_anchors_and_makes_every_draw_alike(
    tiny_config, grid, anchors, inputs
) -> None:
    """At inference_noise_scale 0 the start is the anchors scaled by sqrt(alpha_bar) at the start
    timestep (no noise), so draws and generators give one plan; at 0.5 the start sits halfway between
    that and the full-noise start of the same draw."""
    torch.manual_seed(0)
    full = DiffusionPlanner(tiny_config, grid, anchors).eval()
    quiet = DiffusionPlanner(replace(tiny_config, inference_noise_scale=0.0), grid, anchors).eval()
    half = DiffusionPlanner(replace(tiny_config, inference_noise_scale=0.5), grid, anchors).eval()
    quiet.load_state_dict(full.state_dict())
    half.load_state_dict(full.state_dict())
    a = quiet.forward_infer(inputs).trajectories
    torch.testing.assert_close(quiet.forward_infer(inputs, draw=2).trajectories, a, atol=0, rtol=0)
    gen = torch.Generator().manual_seed(3)
    torch.testing.assert_close(quiet.forward_infer(inputs, gen).trajectories, a, atol=0, rtol=0)
    assert not torch.allclose(full.forward_infer(inputs).trajectories, a)

    # One step: the decoder's input is the start itself (metres).
    starts = {
        s: p.forward_infer(inputs, steps=1).start_points for s, p in ((0, quiet), (0.5, half), (1, full))
    }
    x0 = full.scheduler.normalizer.normalize(full.anchors[..., :2])
    alpha_bar = full.scheduler.alphas_cumprod[tiny_config.inference_start_t]
    anchored = full.scheduler.normalizer.denormalize((alpha_bar.sqrt() * x0).clamp(-1, 1))
    torch.testing.assert_close(starts[0], anchored.expand_as(starts[0]), atol=1e-5, rtol=0)
    torch.testing.assert_close(starts[0.5], (starts[0] + starts[1]) / 2, atol=1e-4, rtol=0)
    assert float((starts[1] - starts[0]).abs().max()) > 0.1
    with pytest.raises(ValueError, match="inference_noise_scale"):
        replace(tiny_config, inference_noise_scale=-0.1)
