"""Baseline caches (``<cache>.baselines/*.json``): corrupt files are named and recomputed, read-only
data folders are read without a lock, and a folder that cannot be written is scored without caching."""

from __future__ import annotations

import builtins
import errno
import fcntl
import json
import logging
import threading
import time
from pathlib import Path

import pytest

from superad.config import SuperADConfig, load_config
from superad.evaluation import protocol
from superad.scene_data.cache import ensure_split, open_cache


@pytest.fixture
def cfg(tmp_path: Path) -> SuperADConfig:
    """Smoke config over a two-scene navtest of its own (this test rewrites its baseline files)."""
    overrides = [
        f"data.cache_dir={tmp_path / 'data'}",
        "data.splits.navtest=2",
        "eval.baselines=[constant_velocity]",
    ]
    cfg = load_config("smoke", variant="bev", overrides=overrides)
    ensure_split(cfg, "navtest", progress=False)
    return cfg


def _same(a: object, b: object) -> bool:
    """Equal metric dicts, NaN (EC without a previous frame) equal to NaN."""
    return json.dumps(a, sort_keys=True) == json.dumps(b, sort_keys=True)


def _read_only(monkeypatch: pytest.MonkeyPatch) -> None:
    """Every open for writing fails as on a read-only mount (root ignores chmod, so a mode will not do)."""
    real = builtins.open

    def guarded(file: object, mode: str = "r", *args: object, **kwargs: object) -> object:
        if any(c in mode for c in "wax+"):
            raise OSError(errno.EROFS, "Read-only file system", str(file))
        return real(file, mode, *args, **kwargs)

    monkeypatch.setattr(builtins, "open", guarded)


def test_a_truncated_baseline_file_is_named_and_recomputed(
    cfg: SuperADConfig, caplog: pytest.LogCaptureFixture
) -> None:
    cache = open_cache(cfg)
    first = protocol.baseline_scores(cfg, cache, "navtest")
    path = protocol.baseline_cache_file(cfg, cache, "navtest", "constant_velocity")
    text = path.read_text()
    path.write_text(text[: len(text) // 2])  # a writer killed halfway
    with caplog.at_level(logging.WARNING):
        again = protocol.baseline_scores(cfg, open_cache(cfg), "navtest")
    assert _same(again, first)
    assert str(path) in caplog.text and "corrupt baseline cache" in caplog.text
    assert _same(json.loads(path.read_text()), first["constant_velocity"])  # repaired for the next reader


def test_a_read_only_cache_is_read_without_a_lock(
    cfg: SuperADConfig, monkeypatch: pytest.MonkeyPatch
) -> None:
    first = protocol.baseline_scores(cfg, open_cache(cfg), "navtest")
    _read_only(monkeypatch)
    assert _same(protocol.baseline_scores(cfg, open_cache(cfg), "navtest"), first)


def test_an_unwritable_cache_is_scored_without_keeping_it(
    cfg: SuperADConfig, monkeypatch: pytest.MonkeyPatch, caplog: pytest.LogCaptureFixture
) -> None:
    cache = open_cache(cfg)
    cache.scoring_scenes("navtest")  # read before the folder turns read-only
    _read_only(monkeypatch)
    with caplog.at_level(logging.WARNING):
        scores = protocol.baseline_scores(cfg, cache, "navtest")
    assert 0.0 <= scores["constant_velocity"]["EPDMS"] <= 1.0
    assert "cannot keep baselines there" in caplog.text
    assert not protocol.baseline_cache_file(cfg, cache, "navtest", "constant_velocity").exists()


def test_two_sizes_of_a_split_keep_their_own_baseline_scores(cfg: SuperADConfig) -> None:
    """One cache root serves navtest at 2 and at 3 scenes: each size is scored on its own scenes, so the
    second never reads the first's cached scores."""
    cache = open_cache(cfg)
    small = protocol.baseline_scores(cfg, cache, "navtest")
    bigger_cfg = load_config(
        "smoke",
        variant="bev",
        overrides=[
            f"data.cache_dir={cfg.data.cache_dir}",
            "data.splits.navtest=3",
            "eval.baselines=[constant_velocity]",
        ],
    )
    ensure_split(bigger_cfg, "navtest", progress=False)
    bigger_cache = open_cache(bigger_cfg)
    assert bigger_cache.path == cache.path
    a = protocol.baseline_cache_file(cfg, cache, "navtest", "constant_velocity")
    b = protocol.baseline_cache_file(bigger_cfg, bigger_cache, "navtest", "constant_velocity")
    assert a != b
    bigger = protocol.baseline_scores(bigger_cfg, bigger_cache, "navtest")
    direct = protocol._score_baseline(bigger_cfg, bigger_cache, "navtest", "constant_velocity")
    assert _same(bigger["constant_velocity"], direct)
    assert _same(protocol.baseline_scores(cfg, open_cache(cfg), "navtest"), small)


def test_a_baseline_another_worker_holds_is_waited_for_after_the_free_ones(
    cfg: SuperADConfig, monkeypatch: pytest.MonkeyPatch
) -> None:
    """While another worker scores the first baseline (it holds that lock), this one scores the second
    instead of waiting, then takes the first from the file the other worker wrote."""
    cache = open_cache(cfg)
    first, second = protocol.baseline_methods(cfg, cache, "navtest")
    scored: list[str] = []
    real = protocol._score_baseline
    monkeypatch.setattr(
        protocol, "_score_baseline", lambda c, k, s, m: (scored.append(m), real(c, k, s, m))[1]
    )
    path = protocol.baseline_cache_file(cfg, cache, "navtest", first)
    path.parent.mkdir(parents=True, exist_ok=True)
    result: dict[str, object] = {}
    with open(path.with_suffix(".lock"), "w") as other_worker:
        fcntl.flock(other_worker, fcntl.LOCK_EX)
        thread = threading.Thread(
            target=lambda: result.update(protocol.baseline_scores(cfg, cache, "navtest"))
        )
        thread.start()
        deadline = time.monotonic() + 60
        while second not in scored and time.monotonic() < deadline:
            time.sleep(0.05)
        assert scored == [second], "the free baseline must be scored while the other one is locked"
        held = real(cfg, cache, "navtest", first)
        path.write_text(json.dumps(held, sort_keys=True), encoding="utf-8")
    thread.join(timeout=60)
    assert not thread.is_alive()
    assert scored == [second], "the locked baseline is read from the other worker's file, not rescored"
    assert list(result) == [first, second]
    assert _same(result[first], held)
