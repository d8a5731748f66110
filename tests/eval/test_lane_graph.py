"""LaneGraph: a hand-built 3-lane graph, validation errors naming the field, and the file round trip
(plus version-1 files, which predate the graph, loading with lane_graph None)."""

from __future__ import annotations

import json
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from superad_eval import LaneGraph, MapLayer, MapPolygon, load_scoring_scenes, save_scoring_scenes
from superad_eval.handbuilt import straight_road_scene


def _rect(x0: float, x1: float, y0: float, y1: float) -> np.ndarray:
    return np.array([[x0, y0], [x1, y0], [x1, y1], [x0, y1]], dtype=np.float64)


def _three_lane_graph() -> LaneGraph:
    """lane_a (roadblock rb1) -> connector c_ab (roadblock connector rbc1) -> lane_b (rb2); lane_z is in
    the scene but unconnected; lane_a also leads to 'far', a lane outside the scene (dropped)."""
    return LaneGraph.within(
        lane_ids=("lane_a", "c_ab", "lane_b"),
        roadblock_ids=("rb1", "rbc1", "rb2"),
        is_connector=[False, True, False],
        successors=(("c_ab", "far"), ("lane_b",), ()),
        predecessors=((), ("lane_a",), ("c_ab",)),
        speed_limits=[13.9, float("nan"), 16.7],
    )


def _scene_with(graph: LaneGraph):
    base = straight_road_scene("tok-lg")
    extra = (
        MapPolygon("lane_a", MapLayer.LANE, _rect(0, 10, -1, 1), "rb1", np.array([[0.0, 0], [10, 0]]), 13.9),
        MapPolygon(
            "c_ab", MapLayer.LANE_CONNECTOR, _rect(10, 20, -1, 1), "isec", np.array([[10.0, 0], [20, 0]])
        ),
        MapPolygon(
            "lane_b", MapLayer.LANE, _rect(20, 30, -1, 1), "rb2", np.array([[20.0, 0], [30, 0]]), 16.7
        ),
    )
    return replace(base, map_polygons=base.map_polygons + extra, lane_graph=graph)


def test_hand_built_three_lane_graph() -> None:
    g = _three_lane_graph()
    assert g.successors[g.index("lane_a")] == ("c_ab",)  # the edge to 'far' left the scene
    assert g.predecessors[g.index("lane_b")] == ("c_ab",)
    assert g.roadblock_ids[g.index("c_ab")] == "rbc1" and g.is_connector.tolist() == [False, True, False]
    assert np.isnan(g.speed_limits[1]) and g.speed_limits[2] == 16.7
    # following successors from lane_a reaches lane_b through the connector and then stops
    path, lane = ["lane_a"], "lane_a"
    while g.successors[g.index(lane)]:
        lane = g.successors[g.index(lane)][0]
        path.append(lane)
    assert path == ["lane_a", "c_ab", "lane_b"]
    with pytest.raises(KeyError, match="lane_q"):
        g.index("lane_q")


@pytest.mark.parametrize(
    ("change", "field"),
    [
        ({"lane_ids": ("a", "a", "b")}, "lane_ids"),
        ({"roadblock_ids": ("rb1", "rbc1")}, "roadblock_ids"),
        ({"roadblock_ids": ("rb1", "", "rb2")}, "roadblock_ids"),
        ({"is_connector": np.array([0, 1, 0])}, "is_connector"),
        ({"successors": (("c_ab",), ("lane_b",), ("nowhere",))}, "successors"),
        ({"predecessors": ((), ("lane_a",))}, "predecessors"),
        ({"successors": (("c_ab",), ("lane_b",), ("lane_a",))}, "successors' and 'predecessors"),
        ({"speed_limits": np.array([13.9, 0.0, 16.7])}, "speed_limits"),
        ({"speed_limits": np.array([13.9, np.inf, 16.7])}, "speed_limits"),
        ({"speed_limits": np.array([13.9, 16.7])}, "speed_limits"),
    ],
)
def test_validation_names_the_field(change: dict, field: str) -> None:
    g = _three_lane_graph()
    kwargs = {
        name: getattr(g, name)
        for name in (
            "lane_ids",
            "roadblock_ids",
            "is_connector",
            "successors",
            "predecessors",
            "speed_limits",
        )
    }
    kwargs.update(change)
    with pytest.raises((ValueError, TypeError), match=f"LaneGraph: fields? '{field}'"):
        LaneGraph(**kwargs)


def test_scene_refuses_a_graph_lane_that_is_not_a_lane_polygon() -> None:
    g = _three_lane_graph()
    base = straight_road_scene("tok-lg")
    with pytest.raises(ValueError, match="field 'lane_graph' names lanes"):
        replace(base, lane_graph=g)  # lane_a / c_ab / lane_b are not polygons of the straight road
    with pytest.raises(TypeError, match="field 'lane_graph' must be a LaneGraph"):
        replace(base, lane_graph={"lane_ids": ()})


def test_round_trip_and_version_one_files(tmp_path: Path) -> None:
    scene = _scene_with(_three_lane_graph())
    plain = straight_road_scene("tok-plain")
    path = tmp_path / "s.npz"
    save_scoring_scenes(path, [scene, plain])
    back = load_scoring_scenes(path)
    assert back["tok-plain"].lane_graph is None
    g, h = scene.lane_graph, back["tok-lg"].lane_graph
    assert h is not None
    for name in ("lane_ids", "roadblock_ids", "successors", "predecessors"):
        assert getattr(g, name) == getattr(h, name), name
    np.testing.assert_array_equal(g.is_connector, h.is_connector)
    np.testing.assert_array_equal(g.speed_limits, h.speed_limits)  # NaN compares equal here
    assert h.is_connector.dtype == np.bool_ and h.speed_limits.dtype == np.float64

    # A version-1 file (no lane graph in it) still loads, with lane_graph None.
    v1 = tmp_path / "v1.npz"
    save_scoring_scenes(v1, [plain])
    with np.load(v1) as data:
        arrays = {k: data[k] for k in data.files}
    meta = json.loads(arrays["__meta__"].tobytes())
    meta["version"] = 1
    for h_ in meta["scenes"]:
        del h_["lane_graph"]
    arrays["__meta__"] = np.frombuffer(json.dumps(meta).encode(), dtype=np.uint8)
    np.savez(v1, **arrays)
    assert load_scoring_scenes(v1)["tok-plain"].lane_graph is None
    meta["version"] = 3
    arrays["__meta__"] = np.frombuffer(json.dumps(meta).encode(), dtype=np.uint8)
    np.savez(v1, **arrays)
    with pytest.raises(ValueError, match=r"v1.npz: superad-eval/scoring-scenes version 3 unsupported"):
        load_scoring_scenes(v1)


def test_a_corrupt_stored_graph_names_the_file(tmp_path: Path) -> None:
    path = tmp_path / "bad.npz"
    save_scoring_scenes(path, [_scene_with(_three_lane_graph())])
    with np.load(path) as data:
        arrays = {k: data[k] for k in data.files}
    meta = json.loads(arrays["__meta__"].tobytes())
    meta["scenes"][0]["lane_graph"]["predecessors"][2] = []
    arrays["__meta__"] = np.frombuffer(json.dumps(meta).encode(), dtype=np.uint8)
    np.savez(path, **arrays)
    with pytest.raises(ValueError, match=r"bad.npz: scene 'tok-lg': LaneGraph: fields 'successors' and"):
        load_scoring_scenes(path)
