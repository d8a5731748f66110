"""``data.source: navsim``: the NAVSIM fixture read through the cache interface the app uses."""

from __future__ import annotations

import pickle
from pathlib import Path

import numpy as np
import pytest

from superad.config import load_config
from superad.scene_data.cache import ensure_cache, open_cache
from superad.scene_data.centerlines import MAX_SEGMENTS
from superad.scene_data.dataset import SceneDataset
from superad.scene_data.navsim_source import NavsimCache, sample_config_of
from superad_navsim.fixture import FIXTURE_SPLIT, write_fixture


@pytest.fixture(scope="module")
def navsim_cfg(tmp_path_factory: pytest.TempPathFactory):
    root = write_fixture(tmp_path_factory.mktemp("navsim"))
    overrides = [
        "data.source=navsim",
        f"data.navsim_root={root}",
        f"data.navsim_log_split={FIXTURE_SPLIT}",
        "data.navsim_frame_interval=2",
        f"data.cache_dir={tmp_path_factory.mktemp('data')}",
    ]
    return load_config("smoke", variant="full", overrides=overrides)


def test_samples_have_the_profile_shapes_and_match_the_scoring_scenes(navsim_cfg) -> None:
    ensure_cache(navsim_cfg)  # builds nothing, checks the folders
    cache = open_cache(navsim_cfg)
    assert isinstance(cache, NavsimCache)
    tokens = cache.tokens("navtrain")
    assert len(tokens) == 4  # 20 frames, windows of 14 starting every 2 frames: starts 0, 2, 4, 6
    sample = cache.sample("navtrain", 1)
    sc = navsim_cfg.scenes
    assert sample.images.shape == (len(sc.cameras), sc.image_height, sc.image_width, 3)
    assert sample.bev_semantic.shape == sc.bev.shape == (32, 32)
    assert sample.map_polylines.shape == (sc.map_elements, sc.map_points, 2)
    assert sample.token == tokens[1] and sample.split == "navtrain"
    scoring = cache.scoring_scenes("navtest")[tokens[1]]
    assert np.allclose(scoring.human_trajectory.poses, sample.trajectory, atol=1e-5)
    assert np.allclose(cache.trajectories("navtrain")[1], sample.trajectory)
    # The dataset the loaders use adds the vector centerlines of the scoring scene.
    item = SceneDataset(cache, "navtrain", navsim_cfg)[0]
    assert item.centerline_segments.shape == (MAX_SEGMENTS, 2, 2) and item.centerline_segment_mask.any()
    # Loader workers get a pickled copy that re-reads the download.
    clone = pickle.loads(pickle.dumps(cache))
    assert clone.tokens("navtrain") == tokens


def test_cameras_must_be_navsim_cameras(navsim_cfg) -> None:
    cfg = load_config("full", variant="full", overrides=["data.source=navsim"])
    with pytest.raises(ValueError, match="not NAVSIM cameras"):
        sample_config_of(cfg)
    assert sample_config_of(navsim_cfg).cameras == ("CAM_L0", "CAM_F0", "CAM_R0")


def test_missing_root_is_named(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.delenv("OPENSCENE_DATA_ROOT", raising=False)
    cfg = load_config("smoke", variant="full", overrides=["data.source=navsim"])
    with pytest.raises(ValueError, match="navsim_root"):
        open_cache(cfg)
    cfg = load_config(
        "smoke", variant="full", overrides=["data.source=navsim", f"data.navsim_root={tmp_path}"]
    )
    with pytest.raises(FileNotFoundError, match="navsim_logs"):
        open_cache(cfg)
