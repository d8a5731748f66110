"""One cache layout every tool finds: ``superad`` writes ``<data>/scenes/<profile>-<hash>-seed<s>/n<size>/
<split>``; ``superad-scenes stats`` and ``show --cache`` given ``<data>/scenes`` find the splits there."""

from __future__ import annotations

from pathlib import Path

import pytest

from superad.config import load_config
from superad_scenes.cache import SceneCache, build_cache
from superad_scenes.cli import main


@pytest.fixture
def scenes_root(tmp_path: Path) -> Path:
    """``<tmp>/scenes`` holding one two-scene navtest in the app's layout."""
    build_cache(tmp_path / "scenes" / "smoke-x-seed0" / "n2", "navtest", 2,
                config=load_config("smoke", variant="bev").scenes, progress=False)  # fmt: skip
    return tmp_path / "scenes"


def test_stats_finds_the_apps_caches(scenes_root: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["stats", "--root", str(scenes_root)]) == 0
    assert capsys.readouterr().out.startswith("smoke-x-seed0/n2/navtest: 2 scenes (config smoke, seed 0)")


def test_show_reads_a_split_below_the_root(
    scenes_root: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "sheet.png"
    assert (
        main(["show", "--cache", str(scenes_root), "--split", "navtest", "--index", "1", "--out", str(out)])
        == 0
    )
    assert out.stat().st_size > 0 and capsys.readouterr().out.startswith("navtest[1] ")


def test_a_folder_of_caches_lists_what_it_holds(scenes_root: Path) -> None:
    with pytest.raises(
        ValueError, match=r"a folder of caches; pass one split folder: smoke-x-seed0/n2/navtest"
    ):
        SceneCache(scenes_root)
