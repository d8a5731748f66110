"""The scene-cache adapter: layout per config, the build lock, the dataset and the collated batch."""

from __future__ import annotations

import dataclasses
import multiprocessing as mp
from pathlib import Path

import numpy as np
import pytest
import torch

from superad.config import load_config
from superad.scene_data.batch import EXTRA_FIELDS, Batch, collate_samples, images_to_float
from superad.scene_data.cache import cache_root, ensure_split, needed_splits, open_cache, split_dir
from superad.scene_data.centerlines import MAX_SEGMENTS, point_segment_distance
from superad.scene_data.dataset import SceneDataset
from superad_contracts import ARRAY_FIELDS

TINY = ["data.splits.navtrain=3", "data.splits.navval=2", "data.splits.navtest=2", "eval.splits=[navtest]"]


def _config(tmp: Path, *extra: str):
    return load_config("smoke", variant="full", overrides=[*TINY, f"data.cache_dir={tmp}", *extra])


def test_cache_folders_separate_configs_sizes_and_seeds(tmp_path: Path) -> None:
    a = _config(tmp_path)
    assert split_dir(a, "navtrain") == cache_root(a) / "n3" / "navtrain"
    assert cache_root(a).parent == tmp_path / "scenes"
    assert cache_root(_config(tmp_path, "data.scene_seed=1")) != cache_root(a)
    assert cache_root(_config(tmp_path, "scenes.image_width=72")) != cache_root(a)
    assert split_dir(_config(tmp_path, "data.splits.navtrain=4"), "navtrain") != split_dir(a, "navtrain")
    # The training seed shares the world.
    assert cache_root(_config(tmp_path, "seed=5")) == cache_root(a)
    assert needed_splits(a) == ["navtrain", "navval", "navtest"]


def _build(args: tuple[str, str]) -> None:
    """A sweep worker's view: ensure the split, recording each real build in a log file."""
    import superad.scene_data.cache as cache_module
    from superad.config import load_config as load

    tmp, split = args
    real_build = cache_module.build_cache

    def logged_build(*a, **k):  # noqa: ANN002, ANN003, ANN202
        with open(Path(tmp) / "builds.log", "a") as log:
            log.write("build\n")
        return real_build(*a, **k)

    cache_module.build_cache = logged_build
    cfg = load("smoke", variant="full", overrides=[*TINY, f"data.cache_dir={tmp}"])
    cache_module.ensure_split(cfg, split, progress=False)


def test_concurrent_builders_build_once(tmp_path: Path) -> None:
    ctx = mp.get_context("spawn")
    with ctx.Pool(3) as pool:
        pool.map(_build, [(str(tmp_path), "navval")] * 3, chunksize=1)
    assert (tmp_path / "builds.log").read_text() == "build\n"
    cfg = _config(tmp_path)
    folder = split_dir(cfg, "navval")
    manifest = (folder / "manifest.json").stat().st_mtime_ns
    shards = sorted(p.name for p in folder.glob("shard_*.npz"))
    assert shards == ["shard_00000.npz"]
    # A third call finds the manifest and leaves the cache untouched.
    ensure_split(cfg, "navval", progress=False)
    assert (folder / "manifest.json").stat().st_mtime_ns == manifest


def test_dataset_and_batch_follow_the_contract(tmp_path: Path) -> None:
    cfg = _config(tmp_path)
    ensure_split(cfg, "navtrain", progress=False)
    ds = SceneDataset(open_cache(cfg), "navtrain", cfg)
    assert len(ds) == 3 and ds.tokens == open_cache(cfg).tokens("navtrain")
    assert ds.cache.reader("navtrain").max_shards == cfg.data.decoded_shards  # the loader's shard budget
    batch = collate_samples([ds[0], ds[1]])
    h, w = cfg.scenes.bev.shape
    assert batch.token == ds.tokens[:2]
    assert {f.name for f in dataclasses.fields(Batch)} == {*ARRAY_FIELDS, *EXTRA_FIELDS, "token"}
    for name, dtype in ARRAY_FIELDS.items():
        expected = np.stack([getattr(ds[0], name), getattr(ds[1], name)])
        assert getattr(batch, name).numpy().dtype == dtype and np.array_equal(getattr(batch, name), expected)
    assert batch.bev_semantic.shape == (2, h, w) and batch.bev_semantic.dtype == torch.int64
    assert batch.trajectory.shape == (2, 8, 3) and batch.ego_status.shape == (2, 8)
    # The L_center target: the scoring scene's lane centerlines as ego-frame segments, nearest first. The
    # expert drives on a lane, so the nearest segment passes close to its first pose.
    segs, mask = batch.centerline_segments[0].numpy(), batch.centerline_segment_mask[0].numpy()
    assert segs.shape == (MAX_SEGMENTS, 2, 2) and mask.any() and not segs[~mask].any()
    first = batch.trajectory[0, 0, :2].numpy()[None]
    assert point_segment_distance(first, segs[mask]).min() < 2.0
    images = images_to_float(batch.images)
    n, hi, wi = len(cfg.scenes.cameras), cfg.scenes.image_height, cfg.scenes.image_width
    assert images.shape == (2, n, 3, hi, wi) and 0.0 <= float(images.min()) <= float(images.max()) <= 1.0


def test_lightning_moves_a_batch_with_its_to(tmp_path: Path) -> None:
    """Lightning's own transfer hook moves every tensor (to the meta device here, so it runs on any host)
    and leaves the tokens; a plain SceneSample has no L_center target, so the batch carries None."""
    import lightning.pytorch as pl

    cfg = _config(tmp_path)
    ensure_split(cfg, "navtrain", progress=False)
    cache = open_cache(cfg)
    batch = collate_samples([cache.sample("navtrain", 0), cache.sample("navtrain", 1)])
    assert batch.centerline_segments is None and len(batch) == 2
    moved = pl.LightningModule().transfer_batch_to_device(batch, torch.device("meta"), 0)
    assert isinstance(moved, Batch) and moved.token == batch.token
    for name in ARRAY_FIELDS:
        before, after = getattr(batch, name), getattr(moved, name)
        assert after.device.type == "meta" and after.shape == before.shape and after.dtype == before.dtype
        assert before.device.type == "cpu"  # the source batch is left where it was


def test_missing_cache_is_a_clear_error(tmp_path: Path) -> None:
    cfg = _config(tmp_path)
    with pytest.raises(FileNotFoundError, match="no scene cache for split 'navtest'"):
        open_cache(cfg).tokens("navtest")
