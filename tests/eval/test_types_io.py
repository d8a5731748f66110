"""Scoring types validate their inputs; scene and prediction files round-trip and reject bad files."""

from __future__ import annotations

import json
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from superad_eval import (
    ScoringScene,
    Trajectory,
    load_predictions,
    load_scoring_dir,
    load_scoring_scenes,
    save_predictions,
    save_scoring_scenes,
)
from superad_eval.handbuilt import ObjectSpec, straight_road_scene, straight_trajectory
from superad_eval.io import PREDICTIONS_FORMAT


def _scenes() -> list[ScoringScene]:
    a = straight_road_scene(
        "tok-a",
        objects=[ObjectSpec("car1", "vehicle", 30.0, 0.0, vx=5.0), ObjectSpec("cone", "traffic_cone", 50, 3)],
        intersection_x=(80.0, 100.0),
        red_light_frames=[2, 3],
        scenario_type="urban",
    )
    b = straight_road_scene("tok-b", human_trajectory=None, stage=2, parent_token="tok-a", previous_token="x")
    b = replace(b, human_trajectory=None)
    return [a, b]


def _assert_same(x: ScoringScene, y: ScoringScene) -> None:
    for name in ScoringScene.__dataclass_fields__:
        va, vb = getattr(x, name), getattr(y, name)
        if isinstance(va, np.ndarray):
            np.testing.assert_array_equal(va, vb, err_msg=name)
            assert va.dtype == vb.dtype, name
        elif name == "map_polygons":
            assert len(va) == len(vb)
            for p, q in zip(va, vb):
                assert (p.id, p.layer, p.parent_id) == (q.id, q.layer, q.parent_id)
                np.testing.assert_array_equal(p.exterior, q.exterior)
                assert (p.centerline is None) == (q.centerline is None)
                if p.centerline is not None:
                    np.testing.assert_array_equal(p.centerline, q.centerline)
                assert p.speed_limit == q.speed_limit or (np.isnan(p.speed_limit) and np.isnan(q.speed_limit))
        elif name == "lane_graph":
            assert (va is None) == (vb is None)
            if va is not None:
                for f in ("lane_ids", "roadblock_ids", "successors", "predecessors"):
                    assert getattr(va, f) == getattr(vb, f), f
                np.testing.assert_array_equal(va.is_connector, vb.is_connector)
                np.testing.assert_array_equal(va.speed_limits, vb.speed_limits)
        elif name == "human_trajectory":
            assert (va is None) == (vb is None)
            if va is not None:
                np.testing.assert_array_equal(va.poses, vb.poses)
        else:
            assert va == vb, name


def test_scene_file_round_trip() -> None:
    scenes = _scenes()
    save_scoring_scenes("s.npz", scenes)
    back = load_scoring_scenes("s.npz")
    assert list(back) == ["tok-a", "tok-b"]
    for s in scenes:
        _assert_same(s, back[s.token])


def test_scoring_dir_reads_subfolder_or_root_and_rejects_duplicates(tmp_path: Path) -> None:
    a, b = _scenes()
    save_scoring_scenes(tmp_path / "cache" / "scoring" / "part0.npz", [a])
    save_scoring_scenes(tmp_path / "cache" / "scoring" / "part1.npz", [b])
    assert sorted(load_scoring_dir(tmp_path / "cache")) == ["tok-a", "tok-b"]
    assert sorted(load_scoring_dir(tmp_path / "cache" / "scoring")) == ["tok-a", "tok-b"]
    save_scoring_scenes(tmp_path / "cache" / "scoring" / "part2.npz", [a])
    with pytest.raises(ValueError, match="part2.npz.*tok-a"):
        load_scoring_dir(tmp_path / "cache")


def test_corrupt_and_wrong_version_files_name_the_file(tmp_path: Path) -> None:
    bad = tmp_path / "bad.npz"
    bad.write_bytes(b"not a zip at all")
    with pytest.raises(ValueError, match="bad.npz"):
        load_scoring_scenes(bad)
    save_scoring_scenes(tmp_path / "ok.npz", _scenes())
    with np.load(tmp_path / "ok.npz") as data:
        arrays = {k: data[k] for k in data.files}
    meta = json.loads(arrays["__meta__"].tobytes())
    meta["version"] = 99
    arrays["__meta__"] = np.frombuffer(json.dumps(meta).encode(), dtype=np.uint8)
    np.savez(tmp_path / "v99.npz", **arrays)
    with pytest.raises(ValueError, match=r"v99.npz.*version 99"):
        load_scoring_scenes(tmp_path / "v99.npz")
    # A predictions file is not a scenes file.
    save_predictions(tmp_path / "p.npz", {"t": straight_trajectory(5.0)})
    with pytest.raises(ValueError, match="p.npz.*format"):
        load_scoring_scenes(tmp_path / "p.npz")
    # Truncated archive.
    raw = (tmp_path / "ok.npz").read_bytes()
    (tmp_path / "trunc.npz").write_bytes(raw[: len(raw) // 2])
    with pytest.raises(ValueError, match="trunc.npz"):
        load_scoring_scenes(tmp_path / "trunc.npz")


def test_predictions_round_trip_and_validation(tmp_path: Path) -> None:
    preds = {"a": straight_trajectory(3.0), "b": np.arange(24, dtype=float).reshape(8, 3)}
    save_predictions(tmp_path / "p.npz", preds)
    back = load_predictions(tmp_path / "p.npz")
    assert list(back) == ["a", "b"]
    np.testing.assert_array_equal(back["b"].poses, preds["b"])
    with pytest.raises(ValueError, match="token 'x'.*8 poses"):
        save_predictions(tmp_path / "q.npz", {"x": np.zeros((7, 3))})
    nan = np.zeros((8, 3))
    nan[3, 1] = np.nan
    with pytest.raises(ValueError, match="token 'n'.*non-finite"):
        save_predictions(tmp_path / "q.npz", {"n": nan})
    # A NaN smuggled into a file is caught on load, naming the file and token.
    np.savez(
        tmp_path / "r.npz",
        __meta__=np.frombuffer(json.dumps({"format": PREDICTIONS_FORMAT, "version": 1}).encode(), np.uint8),
        tokens=np.array(["n"]),
        poses=nan[None],
    )
    with pytest.raises(ValueError, match=r"r.npz.*'n'.*non-finite"):
        load_predictions(tmp_path / "r.npz")


def test_trajectory_validation() -> None:
    with pytest.raises(ValueError, match="8 poses"):
        Trajectory(np.zeros((10, 3)))
    with pytest.raises(ValueError, match="shape"):
        Trajectory(np.zeros((8, 2)))
    with pytest.raises(ValueError, match=r"non-finite value at index \[2, 0\]"):
        Trajectory(np.array([[0, 0, 0]] * 2 + [[np.inf, 0, 0]] + [[0, 0, 0]] * 5, dtype=float))


@pytest.mark.parametrize(
    ("field", "value", "match"),
    [
        ("ego_state", np.zeros(6), "ego_state.*shape"),
        ("past_times_s", np.array([-1.0, -1.5, -0.5, 0.0]), "past_times_s.*increase"),
        ("past_times_s", np.array([-1.0, -0.5, 0.0, 0.5]), "past_times_s.*<= 0"),
        ("object_types", ("spaceship",), "object_types"),
        ("centerline", np.array([[0.0, np.nan], [1.0, 0.0]]), "centerline.*non-finite"),
        ("stage", 3, "stage"),
    ],
)
def test_scene_validation_names_the_field(field: str, value: object, match: str) -> None:
    base = straight_road_scene("tok", objects=[ObjectSpec("c", "vehicle", 10, 0)])
    with pytest.raises((ValueError, TypeError), match=match):
        replace(base, **{field: value})


def test_stage_two_needs_parent() -> None:
    with pytest.raises(ValueError, match="parent_token"):
        straight_road_scene("tok", stage=2)
