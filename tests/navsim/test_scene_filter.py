"""Scene filters (YAML subset, token lists) and NAVSIM's scene windows."""

from __future__ import annotations

from pathlib import Path

import pytest

from superad_navsim.fixture import FIXTURE_LOG, FIXTURE_SPLIT
from superad_navsim.logs import read_log
from superad_navsim.scene_filter import SceneFilter, read_scene_filter_yaml, read_token_list
from superad_navsim.scenes import NavsimPaths, load_scenes, scenes_of_log

NAVHARD_HEAD = """_target_: navsim.common.dataclasses.SceneFilter
_convert_: all
num_history_frames: 4
num_future_frames: 8
frame_interval: 1
has_route: true
max_scenes: null
include_synthetic_scenes: true
log_names:
- '2021.05.25.14.16.10_veh-35_01100_01664'
- '2021.05.25.14.16.10_veh-35_01690_02183'
tokens:
  - '00016f8b45c25a1d'
'reactive_synthetic_initial_tokens':
- '0005b7348b80106e2'
"""


def test_reads_navsim_scene_filter_yaml(tmp_path: Path) -> None:
    p = tmp_path / "navhard_two_stage.yaml"
    p.write_text(NAVHARD_HEAD)
    f = read_scene_filter_yaml(p)
    assert (f.num_history_frames, f.num_future_frames, f.frame_interval, f.max_scenes) == (4, 8, 1, None)
    assert f.has_route and f.include_synthetic_scenes
    assert f.log_names == ("2021.05.25.14.16.10_veh-35_01100_01664", "2021.05.25.14.16.10_veh-35_01690_02183")
    assert f.tokens == ("00016f8b45c25a1d",)
    assert f.reactive_synthetic_initial_tokens == ("0005b7348b80106e2",)


def test_yaml_errors_name_file_and_line(tmp_path: Path) -> None:
    p = tmp_path / "bad.yaml"
    p.write_text("num_history_frames: 4\n  nested: 1\n")
    with pytest.raises(ValueError, match=r"bad.yaml:2"):
        read_scene_filter_yaml(p)
    p.write_text("num_futur_frames: 4\n")
    with pytest.raises(ValueError, match="unknown SceneFilter field 'num_futur_frames'"):
        read_scene_filter_yaml(p)


def test_token_lists(tmp_path: Path) -> None:
    p = tmp_path / "tokens.txt"
    p.write_text("# navtest subset\nabc123\n- 'def456'\n\n")
    assert read_token_list(p) == ("abc123", "def456")
    p.write_text("abc 123\n")
    with pytest.raises(ValueError, match="tokens.txt:1"):
        read_token_list(p)


def test_scene_windows_follow_navsim(navsim_root: Path) -> None:
    frames = read_log(navsim_root / "navsim_logs" / FIXTURE_SPLIT / f"{FIXTURE_LOG}.pkl")
    assert len(frames) == 20
    # default frame_interval = num_frames = 14: one window [0, 14), the 6 left are too short
    one = scenes_of_log(frames, SceneFilter(), Path("."))
    assert [s.token for s in one] == [frames[3].token]
    every = scenes_of_log(frames, SceneFilter(frame_interval=1), Path("."))
    assert [s.token for s in every] == [frames[k].token for k in range(3, 10)]
    assert every[1].previous_token == frames[3].token and every[0].num_future == 10
    picked = scenes_of_log(frames, SceneFilter(frame_interval=1, tokens=(frames[5].token,)), Path("."))
    assert [s.token for s in picked] == [frames[5].token]
    # a scene whose current frame has no route is dropped when has_route
    from dataclasses import replace

    routeless = list(frames)
    routeless[4] = replace(frames[4], roadblock_ids=())
    kept = scenes_of_log(routeless, SceneFilter(frame_interval=1), Path("."))
    assert frames[4].token not in [s.token for s in kept] and len(kept) == 6
    paths = NavsimPaths.from_root(navsim_root)
    assert len(load_scenes(paths, FIXTURE_SPLIT, SceneFilter(frame_interval=1, max_scenes=3))) == 3
    assert load_scenes(paths, FIXTURE_SPLIT, SceneFilter(log_names=("other",))) == []
