"""Every writer replaces its file atomically: a failed write leaves the previous file and no litter."""

from __future__ import annotations

import errno
import os
import stat
import tempfile
from collections.abc import Callable
from pathlib import Path

import numpy as np
import pytest

from superad_eval.atomic import atomic_write, write_text_atomic
from superad_eval.io import load_scoring_scenes, save_scoring_scenes
from superad_eval.results import ResultsTable


def _litter(folder: Path) -> list[str]:
    return sorted(p.name for p in folder.iterdir() if p.name.endswith(".tmp"))


def test_a_clean_write_replaces_the_file(tmp_path: Path) -> None:
    target = tmp_path / "table.csv"
    target.write_text("old\n")
    write_text_atomic(target, "new\n")
    assert target.read_text() == "new\n"
    assert _litter(tmp_path) == []
    # The mode a plain open() would give (mkstemp alone would leave 0600).
    umask = os.umask(0)
    os.umask(umask)
    assert stat.S_IMODE(target.stat().st_mode) == 0o666 & ~umask


def test_a_write_that_runs_out_of_space_keeps_the_previous_file(tmp_path: Path) -> None:
    target = tmp_path / "navtest-pdm_closed.json"
    target.write_text('{"EPDMS": 0.5}')
    with pytest.raises(OSError) as raised:
        with atomic_write(target) as handle:
            handle.write(b'{"EPD')
            raise OSError(errno.ENOSPC, "No space left on device")
    assert raised.value.errno == errno.ENOSPC
    assert raised.value.filename == str(target)  # the file meant, not the temporary one
    assert target.read_text() == '{"EPDMS": 0.5}'
    assert _litter(tmp_path) == []


def test_a_failed_anchor_write_keeps_the_previous_file(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """``save_anchors`` wrote the npz in place: a full disk halfway left a truncated anchor file."""
    from superad_planning.anchors import load_anchors, save_anchors

    path = tmp_path / "anchors-cpu.npz"
    good = np.arange(2 * 8 * 3, dtype=np.float32).reshape(2, 8, 3)
    digest = save_anchors(path, good)

    def full_disk_halfway(file: object, *args: object, **kwargs: object) -> None:
        file.write(b"PK\x03\x04 the first bytes of an archive")  # type: ignore[attr-defined]
        raise OSError(errno.ENOSPC, "No space left on device")

    monkeypatch.setattr(np, "savez", full_disk_halfway)
    with pytest.raises(OSError) as raised:
        save_anchors(path, good + 1.0)
    assert raised.value.errno == errno.ENOSPC and raised.value.filename == str(path)
    anchors, stored = load_anchors(path)
    assert stored == digest and np.array_equal(anchors, good)
    assert _litter(tmp_path) == []


def test_an_unwritable_folder_names_the_file(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    def refuse(*args: object, **kwargs: object) -> tuple[int, str]:
        raise OSError(errno.EROFS, "Read-only file system")

    monkeypatch.setattr(tempfile, "mkstemp", refuse)
    with pytest.raises(OSError) as raised:
        write_text_atomic(tmp_path / "results.md", "| a |\n")
    assert raised.value.errno == errno.EROFS and raised.value.filename == str(tmp_path / "results.md")


def test_writers_stage_their_file_in_its_own_folder(
    tmp_path: Path, spy_mkstemp: Callable[[], list[Path]]
) -> None:
    """Scoring scenes, results tables: every temporary file is created beside its destination."""
    staged = spy_mkstemp()
    table = ResultsTable(columns=("method", "EPDMS"), rows=(("cv", 0.25),))
    table.to_csv(tmp_path / "tables" / "a.csv")
    table.to_markdown(tmp_path / "tables" / "a.md")
    from superad_eval.handbuilt import straight_road_scene

    save_scoring_scenes(tmp_path / "scoring" / "s.npz", [straight_road_scene()])
    assert staged == [tmp_path / "tables", tmp_path / "tables", tmp_path / "scoring"]
    assert (tmp_path / "tables" / "a.csv").read_text().startswith("method,EPDMS")
    assert len(load_scoring_scenes(tmp_path / "scoring" / "s.npz")) == 1
    assert _litter(tmp_path / "tables") == []


def test_scene_cache_files_are_staged_beside_them(
    tmp_path: Path, spy_mkstemp: Callable[[], list[Path]]
) -> None:
    from superad.config import load_config
    from superad_scenes.cache import SceneCache, build_cache

    staged = spy_mkstemp()
    scenes = load_config("smoke", variant="bev").scenes
    out = build_cache(tmp_path, "navtest", 2, config=scenes, progress=False)
    # shard, its scoring file, the manifest
    assert staged == [out, out / "scoring", out]
    assert len(SceneCache(out, config=scenes)) == 2


def test_a_new_mlflow_store_appears_whole(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """A kill while MLflow builds a new sqlite store's tables left a half-made store that every later
    run failed on (``table ... already exists``); now the store only appears once it is complete."""
    from mlflow.tracking import MlflowClient

    from superad.tracking.sqlite_store import ensure_sqlite_store

    store = tmp_path / "store" / "mlflow.db"

    def killed_halfway(self: MlflowClient, *args: object, **kwargs: object) -> None:
        raise KeyboardInterrupt  # as a SIGINT would, in the middle of building the tables

    with monkeypatch.context() as patch:
        patch.setattr(MlflowClient, "search_experiments", killed_halfway)
        with pytest.raises(KeyboardInterrupt):
            ensure_sqlite_store(f"sqlite:///{store}")
    assert list(store.parent.iterdir()) == []
    ensure_sqlite_store(f"sqlite:///{store}")
    assert [e.name for e in MlflowClient(f"sqlite:///{store}").search_experiments()] == ["Default"]
    assert [p.name for p in store.parent.iterdir()] == ["mlflow.db"]
