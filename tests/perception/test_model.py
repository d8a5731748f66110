"""BEVPerception: output contract, positivity, config handling, and what the cross-attention may see."""

from __future__ import annotations

import dataclasses

import pytest
import torch
from tests.perception.camera_rig import rig
from tests.profiles import run_config

from superad_contracts.dataclass_tree import ConfigError, from_tree, to_tree
from superad_perception import BEVPerception, PerceptionConfig, PerceptionOutput
from superad_perception.encoder import SpatialCrossAttention
from superad_perception.grid import cell_centers

SMOKE = run_config("smoke").perception


def _smoke_inputs(batch: int = 2, cams: int = 3) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    h, w = 32, 64
    gen = torch.Generator().manual_seed(0)
    k, e = rig(batch, w, h, yaws=(0.9, 0.0, -0.9)[:cams])
    return torch.rand(batch, cams, 3, h, w, generator=gen), k, e


def test_forward_follows_the_contract_shapes() -> None:
    torch.manual_seed(0)
    cfg = SMOKE
    model = BEVPerception(cfg)
    out = model(*_smoke_inputs())
    assert isinstance(out, PerceptionOutput)
    h, w, c = cfg.grid.height, cfg.grid.width, cfg.embed_dim
    shapes = {k: tuple(v.shape) for k, v in out.to_dict().items()}
    assert shapes == {
        "bev_features": (2, c, h, w),
        "seg_mu": (2, 7, h, w),
        "seg_sigma": (2, 7, h, w),
        "det_boxes": (2, 30, 5),
        "det_logits": (2, 30),
        "agent_queries": (2, 30, c),
        "map_points": (2, cfg.num_map_elements, cfg.num_map_points, 2),
        "map_scale": (2, cfg.num_map_elements, cfg.num_map_points, 2),
        "map_logits": (2, cfg.num_map_elements, cfg.num_map_classes),
    }
    assert (out.seg_sigma > 0).all() and (out.map_scale > 0).all()
    # Boxes and polylines are placed inside the BEV extent; sizes are positive.
    g = cfg.grid
    assert (out.det_boxes[..., 0] >= g.x_min).all() and (out.det_boxes[..., 0] <= g.x_max).all()
    assert (out.map_points.abs() <= cfg.map_range).all()
    assert (out.det_boxes[..., 3:] > 0).all()
    # Every pixel and class starts exactly at sigma_init (zero-initialised log-sigma weights).
    assert torch.allclose(out.seg_sigma, torch.full_like(out.seg_sigma, cfg.sigma_init))


def test_camera_count_is_free_and_gradients_reach_every_head() -> None:
    torch.manual_seed(0)
    model = BEVPerception(SMOKE)
    out = model(*_smoke_inputs(batch=1, cams=2))
    loss = sum(t.float().mean() for t in out.to_dict().values())
    loss.backward()
    for name in (
        "backbone.stem.0.weight",
        "encoder.queries",
        "seg_head.log_sigma.weight",
        "map_head.scale.2.weight",
    ):
        grad = dict(model.named_parameters())[name].grad
        assert grad is not None and grad.abs().sum() > 0, name


def test_forward_is_deterministic_given_the_seed() -> None:
    inputs = _smoke_inputs(batch=1)
    outs = []
    for _ in range(2):
        torch.manual_seed(7)
        model = BEVPerception(SMOKE).eval()
        with torch.no_grad():
            outs.append(model(*inputs).seg_mu)
    assert torch.equal(outs[0], outs[1])


def test_bad_inputs_raise_clear_errors() -> None:
    model = BEVPerception(SMOKE)
    images, k, e = _smoke_inputs(batch=1)
    with pytest.raises(ValueError, match="images"):
        model(images[0], k, e)
    with pytest.raises(TypeError, match="float"):
        model((images * 255).to(torch.uint8), k, e)
    with pytest.raises(ValueError, match="intrinsics"):
        model(images, k[:, :2], e)
    with pytest.raises(ValueError, match="cam_to_ego"):
        model(images, k, e[..., :3, :])
    with pytest.raises(ValueError, match="255"):
        model(images * 255, k, e)
    with pytest.raises(ValueError, match="focal"):
        model(images, torch.zeros_like(k), e)
    with pytest.raises(ValueError, match="orthonormal"):
        model(images, k, e * 2)


def test_config_validation_and_round_trip() -> None:
    with pytest.raises(ValueError, match="backbone_depth"):
        PerceptionConfig(backbone_depth=50)
    with pytest.raises(ValueError, match="num_heads"):
        PerceptionConfig(embed_dim=30, num_heads=4)
    with pytest.raises(ValueError, match="drivable"):
        PerceptionConfig(drivable_classes=(9,))
    with pytest.raises(ValueError, match="stride"):
        PerceptionConfig(bev_query_stride=3)
    with pytest.raises(ConfigError, match="'embed': unknown key"):
        from_tree(PerceptionConfig, {"embed": 3})
    with pytest.raises(ConfigError, match="'grid': BEVGrid.resolution"):
        from_tree(PerceptionConfig, {"grid": {"resolution": 0.0}})
    for name in ("smoke", "cpu", "full"):
        cfg = run_config(name).perception
        assert from_tree(PerceptionConfig, to_tree(cfg)) == cfg


def test_every_config_field_has_a_docstring(repo_root) -> None:
    import ast

    src = (repo_root / "packages/perception/src/superad_perception/config.py").read_text()
    cls = next(n for n in ast.parse(src).body if isinstance(n, ast.ClassDef) and n.name == "PerceptionConfig")
    body = cls.body
    for i, node in enumerate(body):
        if isinstance(node, ast.AnnAssign):
            nxt = body[i + 1] if i + 1 < len(body) else None
            assert isinstance(nxt, ast.Expr) and isinstance(nxt.value, ast.Constant), node.target.id
    assert {f.name for f in dataclasses.fields(PerceptionConfig)} == {
        n.target.id for n in body if isinstance(n, ast.AnnAssign)
    }


def test_depth_34_and_attention_mixer_build_and_run() -> None:
    cfg = dataclasses.replace(SMOKE, backbone_depth=34, bev_mixer="attention")
    out = BEVPerception(cfg)(*_smoke_inputs(batch=1))
    assert out.seg_mu.shape[1] == 7 and torch.isfinite(out.seg_mu).all()


def test_cross_attention_ignores_cameras_that_do_not_see_the_pillar() -> None:
    torch.manual_seed(0)
    sca = SpatialCrossAttention(dim=8, heads=2, levels=1, anchors=2, points=2, dropout=0.0)
    b, n, q = 1, 2, 5
    query = torch.randn(b, q, 8)
    ref = torch.rand(b, n, q, 2, 2) * 1.6 - 0.8
    valid = torch.ones(b, n, q, 2, dtype=torch.bool)
    valid[:, 1] = False  # camera 1 sees nothing
    feats = torch.randn(b * n, 8, 4, 6)
    base = sca(query, ref, valid, [feats])
    changed = feats.clone()
    changed[1] = torch.randn(8, 4, 6) * 100  # camera 1's features
    torch.testing.assert_close(sca(query, ref, valid, [changed]), base)
    changed0 = feats.clone()
    changed0[0] = torch.randn(8, 4, 6)
    assert not torch.allclose(sca(query, ref, valid, [changed0]), base)


def test_cross_attention_reads_features_at_the_projected_point() -> None:
    # One head, one point, zero offsets, identity projections: the output is out(value(f(ref))).
    torch.manual_seed(0)
    sca = SpatialCrossAttention(dim=4, heads=1, levels=1, anchors=1, points=1, dropout=0.0)
    feats = torch.randn(1, 4, 5, 7)
    ref = torch.tensor([[[[[0.2, -0.4]]]]])  # (B, N, Q, Z, 2)
    valid = torch.ones(1, 1, 1, 1, dtype=torch.bool)
    got = sca(torch.randn(1, 1, 4), ref, valid, [feats])
    sampled = torch.nn.functional.grid_sample(feats, ref.view(1, 1, 1, 2), align_corners=False).view(4)
    expected = sca.out(sca.value(sampled))
    torch.testing.assert_close(got.view(4), expected)


def test_bev_cells_no_camera_sees_do_not_depend_on_the_images() -> None:
    # One forward camera at x = 1.5 m: query rows behind it (x < 0) project behind the lens. With one
    # encoder layer the 3x3 mixer spreads information by one query cell, so rows 0..2 stay image-free.
    torch.manual_seed(0)
    cfg = SMOKE
    model = BEVPerception(cfg).eval()
    k, e = rig(1, 64, 32, yaws=(0.0,))
    a, b = torch.rand(2, 1, 1, 3, 32, 64, generator=torch.Generator().manual_seed(3))
    with torch.no_grad():
        feats_a = model.backbone((a[0] - model.img_mean) / model.img_std)
        feats_b = model.backbone((b[0] - model.img_mean) / model.img_std)
        bev_a = model.encoder(feats_a, k, e, (32, 64))
        bev_b = model.encoder(feats_b, k, e, (32, 64))
    qx = cell_centers(cfg.query_grid)[:, 0, 0]
    assert (qx[:3] < -1).all()
    torch.testing.assert_close(bev_a[:, :, :3], bev_b[:, :, :3])
    assert (bev_a[:, :, 8:] - bev_b[:, :, 8:]).abs().max() > 1e-3


def test_the_stride_4_level_and_finer_queries_get_gradient() -> None:
    """feature_levels (0, 1, 2) and bev_query_stride 1: the stride-4 stage and its neck are used (their
    gradient is non-zero; a block's conv1 starts behind a zero-initialised bn2, so bn2 is what moves first),
    the queries sit on the output grid and the outputs keep the contract shapes."""
    torch.manual_seed(0)
    cfg = dataclasses.replace(SMOKE, feature_levels=(0, 1, 2), bev_query_stride=1, points_per_anchor=2)
    model = BEVPerception(cfg)
    assert model.backbone.strides == (4, 8, 16)
    assert model.encoder.queries.shape[0] == cfg.grid.height * cfg.grid.width
    out = model(*_smoke_inputs(batch=1))
    assert tuple(out.seg_mu.shape) == (1, 7, cfg.grid.height, cfg.grid.width)
    out.seg_mu.float().square().mean().backward()
    params = dict(model.named_parameters())
    for name in ("backbone.neck.0.0.weight", "backbone.stages.0.0.bn2.weight", "encoder.queries"):
        assert params[name].grad is not None and params[name].grad.abs().sum() > 0, name
