"""Config loading: profiles x variants, overrides, and rejection of unknown keys and bad values."""

from __future__ import annotations

import dataclasses
import typing
from pathlib import Path

import pytest
import yaml

from superad.config import (
    ConfigError,
    SuperADConfig,
    config_fingerprint,
    config_from_dict,
    config_to_dict,
    flat_params,
    known_profiles,
    known_variants,
    load_config,
    uses_sigma,
)
from superad.config.sizes import DERIVED
from superad_contracts import NUM_POSES, BEVGrid
from superad_contracts.dataclass_tree import from_tree

VARIANTS = ["bev", "bev_vector_unc", "bev_seg", "bev_seg_unc", "bev_seg_lane", "full"]
#: Expected (seg_uncertainty, vector_map, lane_regularization, scoring mode) per variant (Tables 3-4).
EXPECTED = {
    "bev": (False, False, False, "none"),
    "bev_vector_unc": (False, True, False, "vector_unc"),
    "bev_seg": (False, False, False, "seg"),
    "bev_seg_unc": (True, False, False, "seg"),
    "bev_seg_lane": (False, False, True, "seg"),
    "full": (True, False, True, "seg"),
}


def test_known_profiles_and_variants() -> None:
    assert {"smoke", "cpu", "full"} <= set(known_profiles())
    assert sorted(VARIANTS) == known_variants()


@pytest.mark.parametrize("variant", VARIANTS)
@pytest.mark.parametrize("profile", ["smoke", "cpu", "full"])
def test_every_profile_variant_loads_with_the_table_switches(profile: str, variant: str) -> None:
    cfg = load_config(profile, variant=variant)
    v = cfg.variant
    assert (v.seg_uncertainty, v.vector_map, v.lane_regularization, cfg.planner.scoring.mode) == EXPECTED[
        variant
    ]
    assert cfg.variant.name == variant and cfg.profile == profile
    # The three grids of the packages agree with each other and with the contracts.md defaults.
    assert dataclasses.asdict(cfg.perception.grid) == dataclasses.asdict(cfg.scenes.bev)
    res = {"smoke": 2.0, "cpu": 1.0, "full": 0.25}[profile]
    assert cfg.scenes.bev.resolution == res and cfg.scenes.bev.shape == (int(64 / res), int(64 / res))


def test_shared_sizes_reach_every_package_config() -> None:
    """One ``sizes`` override moves every copy: both grids, map sizes, agent rows, channels."""
    cfg = load_config(
        "smoke",
        variant="bev",
        overrides=[
            "sizes.grid={x_min: -8.0, x_max: 24.0, y_min: -16.0, y_max: 16.0, resolution: 1.0}",
            "sizes.map_elements=7",
            "sizes.map_points=5",
            "sizes.max_agents=12",
            "sizes.embed_dim=48",
        ],
    )
    assert cfg.scenes.bev == cfg.perception.grid == BEVGrid(-8.0, 24.0, -16.0, 16.0, 1.0)
    assert (cfg.scenes.map_elements, cfg.perception.num_map_elements) == (7, 7)
    assert (cfg.scenes.map_points, cfg.perception.num_map_points) == (5, 5)
    assert (cfg.scenes.max_agents, cfg.perception.num_det_queries) == (12, 12)
    assert (cfg.perception.embed_dim, cfg.planner.feature_channels) == (48, 48)
    assert cfg.planner.num_poses == NUM_POSES


def test_dataclass_defaults_agree_with_the_shared_sizes() -> None:
    """``SuperADConfig()`` built without resolution must equal the resolved empty config (no hidden copy)."""
    assert config_from_dict({}) == SuperADConfig()


def test_the_written_tree_states_each_size_once() -> None:
    tree = config_to_dict(load_config("full", variant="full"))
    for key in DERIVED:
        section, leaf = key.split(".")
        assert leaf not in tree[section], f"{key} is written besides sizes.{DERIVED[key]}"
    assert tree["sizes"]["grid"]["resolution"] == 0.25 and tree["sizes"]["embed_dim"] == 256
    back = config_from_dict(tree)
    assert back == load_config("full", variant="full")


def test_profile_by_path_equals_profile_by_name(repo_root: Path) -> None:
    by_path = load_config(repo_root / "configs" / "cpu.yaml", variant="full")
    assert config_to_dict(by_path) == config_to_dict(load_config("cpu", variant="full"))


def test_overrides_parse_yaml_values() -> None:
    cfg = load_config(
        "smoke",
        variant="bev",
        overrides=[
            "optim.lr=1e-4",
            "eval.splits=[navhard, navsafe]",
            "trainer.progress_bar=true",
            "loss.center=0",
        ],
    )
    assert cfg.optim.lr == pytest.approx(1e-4)
    assert cfg.eval.splits == ("navhard", "navsafe")
    assert cfg.trainer.progress_bar is True and cfg.loss.center == 0.0


@pytest.mark.parametrize(
    ("override", "needle"),
    [
        ("optim.lrr=1", "'optim.lrr': unknown key"),
        ("nosuchsection.x=1", "'nosuchsection': unknown key"),
        ("optim.lr=fast", "'optim.lr': expected a number"),
        ("trainer.devices=two", "'trainer.devices': expected an integer"),
        ("trainer.progress_bar=maybe", "'trainer.progress_bar': expected true or false"),
        ("trainer.devices=0", "devices must be > 0"),
        ("loss.rank=-1", "rank must be >= 0"),
        ("data.decoded_shards=0", "decoded_shards must be > 0"),
        ("eval.splits=[navtrain]", "unknown split 'navtrain'"),
        # Baselines are superad-eval's registered agents, in their one spelling; the human is added by itself.
        (
            "eval.baselines=[pdm-closed]",
            "unknown baseline 'pdm-closed' (known: ['constant_velocity', 'pdm_closed'",
        ),
        ("eval.baselines=[human]", "unknown baseline 'human'"),
        ("planner.scoring.mode=bogus", "'planner.scoring': ScoringConfig.mode 'bogus' is not one of"),
        ("perception.embed_dim=48", "'perception.embed_dim': derived from 'sizes.embed_dim'"),
        ("scenes.bev.resolution=1.0", "'scenes.bev.resolution': derived from 'sizes.grid'"),
        ("planner.num_poses=6", "'planner.num_poses': derived from the contracts"),
        ("sizes.grid.resolution=0.7", "'sizes.grid': BEVGrid x extent"),
        ("sizes.embed_dim=31", "num_heads (2) must divide embed_dim (31)"),
        ("optim.lr", "not of the form key=value"),
    ],
)
def test_bad_overrides_name_the_key(override: str, needle: str) -> None:
    with pytest.raises(ConfigError) as info:
        load_config("smoke", variant="bev", overrides=[override])
    assert needle in str(info.value)
    assert override in str(info.value) or "=" not in override


def test_seg_and_seg_unc_rows_differ_in_one_field_only() -> None:
    """Table 3's confound is gone: "Seg" and "Seg Unc" share the scorer, its discard rule and threshold;
    their resolved configs differ only in whether sigma is trained and used."""
    seg = flat_params(load_config("cpu", variant="bev_seg"))
    seg_unc = flat_params(load_config("cpu", variant="bev_seg_unc"))
    differ = {k for k in seg.keys() | seg_unc.keys() if seg.get(k) != seg_unc.get(k)} - {"variant.name"}
    assert differ == {"variant.seg_uncertainty"}
    seg_cfg, unc_cfg = load_config("cpu", variant="bev_seg"), load_config("cpu", variant="bev_seg_unc")
    assert seg_cfg.planner.scoring.scorer() == unc_cfg.planner.scoring.scorer()
    assert (uses_sigma(seg_cfg), uses_sigma(unc_cfg)) == (False, True)


def test_variant_contradicting_its_scoring_mode_is_rejected() -> None:
    with pytest.raises(ConfigError, match="vector_unc' needs variant.vector_map"):
        load_config("cpu", variant="bev_vector_unc", overrides=["variant.vector_map=false"])


def test_unknown_variant_and_profile_list_the_known_names() -> None:
    with pytest.raises(ConfigError) as info:
        load_config("cpu", variant="bev_sge")
    assert "unknown variant 'bev_sge'" in str(info.value)
    for name in VARIANTS:
        assert name in str(info.value)
    with pytest.raises(ConfigError, match=r"unknown profile 'gpu'.*cpu"):
        load_config("gpu", variant="full")


def test_bad_profile_file_names_the_file_and_key(tmp_path: Path) -> None:
    bad = tmp_path / "mine.yaml"
    bad.write_text("data:\n  batch_sise: 3\n")
    with pytest.raises(ConfigError) as info:
        load_config(bad, variant="full")
    assert str(bad) in str(info.value) and "'data.batch_sise': unknown key" in str(info.value)
    bad.write_text("- a list\n")
    with pytest.raises(ConfigError, match="expected a mapping"):
        load_config(bad, variant="full")


def test_round_trip_through_plain_dicts_and_yaml() -> None:
    cfg = load_config("full", variant="bev_vector_unc", overrides=["seed=7"])
    tree = config_to_dict(cfg)
    assert config_from_dict(yaml.safe_load(yaml.safe_dump(tree))) == cfg

    def primitive(x: object) -> bool:
        if isinstance(x, dict):
            return all(isinstance(k, str) and primitive(v) for k, v in x.items())
        if isinstance(x, list):
            return all(primitive(v) for v in x)
        return x is None or isinstance(x, str | int | float | bool)

    assert primitive(tree)


def test_flat_params_and_fingerprint() -> None:
    a = load_config("smoke", variant="full")
    params = flat_params(a)
    assert (
        params["optim.lr"] == str(a.optim.lr) and params["eval.splits"] == '["navtest", "navhard", "navsafe"]'
    )
    assert all(isinstance(v, str) for v in params.values())
    assert config_fingerprint(a) == config_fingerprint(load_config("smoke", variant="full"))
    assert config_fingerprint(a) != config_fingerprint(
        load_config("smoke", variant="full", overrides=["seed=1"])
    )
    # Where the run is logged does not change what it computes.
    other = load_config("smoke", variant="full", overrides=["logging.experiment=elsewhere"])
    assert config_fingerprint(a) == config_fingerprint(other)


def _dataclass_types(cls: type, seen: set[type]) -> None:
    if cls in seen:
        return
    seen.add(cls)
    for f in dataclasses.fields(cls):
        for tp in [typing.get_type_hints(cls)[f.name], *typing.get_args(typing.get_type_hints(cls)[f.name])]:
            if dataclasses.is_dataclass(tp):
                _dataclass_types(tp, seen)


def test_every_config_field_has_a_docstring() -> None:
    """The attribute-docstring convention: a string literal right under each field of our dataclasses."""
    import ast
    import inspect

    seen: set[type] = set()
    _dataclass_types(SuperADConfig, seen)
    ours = [c for c in seen if c.__module__.startswith("superad.")]
    assert len(ours) >= 8
    for cls in ours:
        tree = ast.parse(inspect.getsource(cls))
        body = tree.body[0].body
        for i, node in enumerate(body):
            if isinstance(node, ast.AnnAssign):
                nxt = body[i + 1] if i + 1 < len(body) else None
                assert isinstance(nxt, ast.Expr) and isinstance(nxt.value, ast.Constant), (
                    f"{cls.__name__}.{node.target.id} has no docstring"
                )


def test_from_tree_rejects_wrong_container_types() -> None:
    with pytest.raises(ConfigError, match="'eval.splits': expected a list"):
        from_tree(SuperADConfig, {"eval": {"splits": "navtest"}})
    with pytest.raises(ConfigError, match="'optim': expected a mapping"):
        from_tree(SuperADConfig, {"optim": 3})
    with pytest.raises(ConfigError, match=r"'optim.betas': expected 2 items"):
        from_tree(SuperADConfig, {"optim": {"betas": [0.9]}})


@pytest.mark.parametrize("profile", ["smoke", "cpu", "full"])
def test_scene_profiles_equal_the_run_profiles_scenes(profile: str) -> None:
    """superad-scenes keeps named worlds for its standalone CLI and golden bytes; they must be the runs'."""
    from superad_scenes import profile as scene_profile

    assert load_config(profile, variant="full").scenes == scene_profile(profile)
