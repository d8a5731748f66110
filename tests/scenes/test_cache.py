"""Purity across processes, the cache round trip, and refusals of foreign or damaged caches."""

from __future__ import annotations

import hashlib
import json
import subprocess
import sys
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from superad_scenes import SceneCache, build_cache, generate_sample, profile
from superad_scenes.cli import main

CFG = profile("smoke")


def _digest(sample) -> str:
    h = hashlib.sha256()
    for name, arr in sample.arrays().items():
        h.update(name.encode())
        h.update(arr.tobytes())
    h.update(json.dumps(sample.metadata, sort_keys=True).encode())
    return h.hexdigest()


def test_same_inputs_same_bytes_across_processes() -> None:
    cases = [("navtest", 3), ("navhard", 4), ("navsafe", 2)]
    here = [_digest(generate_sample(split, i, 7, CFG)) for split, i in cases]
    code = (
        "import hashlib, json, sys\n"
        "from superad_scenes import generate_sample, profile\n"
        f"cases = {cases!r}\n"
        "for split, i in cases:\n"
        "    s = generate_sample(split, i, 7, profile('smoke'))\n"
        "    h = hashlib.sha256()\n"
        "    for name, arr in s.arrays().items():\n"
        "        h.update(name.encode()); h.update(arr.tobytes())\n"
        "    h.update(json.dumps(s.metadata, sort_keys=True).encode())\n"
        "    print(h.hexdigest())\n"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.split() == here
    # And the inputs matter: another seed or index gives another scene.
    assert _digest(generate_sample("navtest", 3, 8, CFG)) != here[0]
    assert _digest(generate_sample("navtest", 4, 7, CFG)) != here[0]


@pytest.fixture(scope="module")
def small_cache(tmp_path_factory) -> Path:
    root = tmp_path_factory.mktemp("cache")
    build_cache(root, "navtest", 5, seed=2, config=CFG, progress=False)
    return root


def test_cache_round_trip_is_lossless(small_cache: Path) -> None:
    cache = SceneCache(small_cache, split="navtest", config=CFG)
    assert len(cache) == 5 and cache.config == CFG and cache.split == "navtest"
    for i in range(5):
        direct = generate_sample("navtest", i, 2, CFG)
        got = cache[i]
        assert got.equals(direct), f"sample {i} changed through the cache"
        assert cache.tokens[i] == direct.token
    scoring = cache.scoring_scenes()
    assert set(scoring) == set(cache.tokens)
    s0 = scoring[cache.tokens[0]]
    assert s0.ego_state.shape == (7,) and s0.human_trajectory is not None
    # The scoring scene's human trajectory is the sample's expert trajectory.
    assert np.allclose(s0.human_trajectory.poses, cache[0].trajectory, atol=1e-5)


def test_workers_give_the_same_cache(small_cache: Path, tmp_path: Path) -> None:
    build_cache(tmp_path, "navtest", 5, seed=2, config=CFG, workers=2, progress=False)
    a = json.loads((small_cache / "navtest" / "manifest.json").read_text())
    b = json.loads((tmp_path / "navtest" / "manifest.json").read_text())
    assert a["shards"] == b["shards"] and a["tokens"] == b["tokens"]


def test_other_config_or_version_is_refused(small_cache: Path, tmp_path: Path) -> None:
    other = replace(CFG, image_width=48)
    with pytest.raises(ValueError, match="rebuild the cache"):
        SceneCache(small_cache, split="navtest", config=other)
    with pytest.raises(ValueError, match="overwrite"):
        build_cache(small_cache, "navtest", 2, seed=2, config=other, progress=False)
    copy = tmp_path / "navtest"
    copy.mkdir()
    for f in (small_cache / "navtest").iterdir():
        if f.is_file():
            (copy / f.name).write_bytes(f.read_bytes())
    m = json.loads((copy / "manifest.json").read_text())
    m["version"] = 999
    (copy / "manifest.json").write_text(json.dumps(m))
    with pytest.raises(ValueError, match="version 999"):
        SceneCache(copy)


def test_corrupt_or_truncated_shard_names_the_file(small_cache: Path, tmp_path: Path) -> None:
    src = small_cache / "navtest"
    for damage in ("truncate", "flip"):
        dst = tmp_path / damage / "navtest"
        dst.mkdir(parents=True)
        for f in src.iterdir():
            if f.is_file():
                (dst / f.name).write_bytes(f.read_bytes())
        shard = dst / "shard_00000.npz"
        data = bytearray(shard.read_bytes())
        if damage == "truncate":
            data = data[: len(data) // 2]
        else:
            data[len(data) // 2] ^= 0xFF
        shard.write_bytes(bytes(data))
        cache = SceneCache(dst)
        with pytest.raises(ValueError, match="shard_00000.npz"):
            cache[0]


def test_missing_cache_is_a_clear_error(tmp_path: Path) -> None:
    with pytest.raises(FileNotFoundError, match="manifest"):
        SceneCache(tmp_path)


def test_cli_build_stats_show(tmp_path: Path, capsys) -> None:
    root = tmp_path / "scenes"
    assert main(["build", "--split", "navhard", "--num", "5", "--out", str(root), "--profile", "smoke",
                 "--quiet"]) == 0  # fmt: skip
    cache = SceneCache(root, split="navhard")
    assert len(cache) == 8  # rounded up to a whole group: 2 stage-1 frames + 3 stage-2 pairs
    roles = [m["role"] for m in cache.metadata]
    assert roles == [
        "previous",
        "stage1",
        "stage2",
        "stage2_prev",
        "stage2",
        "stage2_prev",
        "stage2",
        "stage2_prev",
    ]
    assert main(["stats", "--root", str(root)]) == 0
    out = capsys.readouterr().out
    assert "navhard: 8 scenes" in out and "stage2=3" in out and "stage2_prev=3" in out
    png = tmp_path / "sheet.png"
    assert main(["show", "--split", "navhard", "--index", "3", "--out", str(png), "--cache", str(root)]) == 0
    assert png.stat().st_size > 1000
    assert main(["stats", "--root", str(tmp_path / "nothing")]) == 1


def test_decoded_shard_budget(tmp_path: Path, monkeypatch) -> None:
    import superad_scenes.cache as cache_mod

    monkeypatch.setattr(cache_mod, "SHARD_SIZE", 2)  # 5 scenes -> shards of 2, 2, 1
    build_cache(tmp_path, "navtest", 5, seed=2, config=CFG, progress=False)
    decodes = []
    real = cache_mod._decode_shard
    monkeypatch.setattr(
        cache_mod, "_decode_shard", lambda path, data: decodes.append(path.name) or real(path, data)
    )
    order = [0, 2, 4, 0, 2, 4, 1, 3]  # round-robin over the three shards
    seen = {}
    for max_shards, expected in ((2, 8), (3, 3)):
        decodes.clear()
        cache = SceneCache(tmp_path, "navtest", config=CFG, max_shards=max_shards)
        samples = [cache[i] for i in order]
        assert len(decodes) == expected, (max_shards, decodes)
        for i, s in zip(order, samples):
            assert seen.setdefault(i, _digest(s)) == _digest(s)  # the budget never changes a sample
    for bad in (0, -1, 1.5):
        with pytest.raises(ValueError, match="max_shards"):
            SceneCache(tmp_path, "navtest", max_shards=bad)
