"""superad-scenes fills ScoringScene.lane_graph from its road map: every lane / connector polygon of the
scene, with the RoadMap's successors, predecessors, roadblocks and speed limits (edges leaving the
scene dropped), and it survives the scoring-file round trip."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from superad_eval import load_scoring_scenes, save_scoring_scenes
from superad_eval.types import LANE_LAYERS
from superad_scenes import profile
from superad_scenes.generate import generate_scene, simulate_scene


# navtrain 0 is an intersection world (12 lanes, 6 connectors, 12 edges); navtest 2 a road without joins.
@pytest.mark.parametrize(("split", "index", "connected"), [("navtrain", 0, True), ("navtest", 2, False)])
def test_lane_graph_matches_the_road_map(split: str, index: int, connected: bool, tmp_path: Path) -> None:
    cfg = profile("smoke")
    _, scoring = generate_scene(split, index, 0, cfg)
    rmap = simulate_scene(split, index, 0, cfg).episode.map
    g = scoring.lane_graph
    assert g is not None
    lanes = {p.id for p in scoring.map_polygons if p.layer in LANE_LAYERS}
    assert set(g.lane_ids) == lanes and len(lanes) >= 2
    edges = 0
    for k, lid in enumerate(g.lane_ids):
        lane = rmap.lanes[lid]
        assert g.successors[k] == tuple(s for s in lane.successors if s in lanes)
        assert g.predecessors[k] == tuple(p for p in lane.predecessors if p in lanes)
        assert g.roadblock_ids[k] == lane.roadblock_id and bool(g.is_connector[k]) == lane.is_connector
        assert g.speed_limits[k] == lane.speed_limit
        edges += len(g.successors[k])
    if connected:
        assert edges >= 6 and g.is_connector.sum() >= 2
    path = tmp_path / "s.npz"
    save_scoring_scenes(path, [scoring])
    back = load_scoring_scenes(path)[scoring.token].lane_graph
    assert back is not None and back.successors == g.successors and back.lane_ids == g.lane_ids
    np.testing.assert_array_equal(back.speed_limits, g.speed_limits)
