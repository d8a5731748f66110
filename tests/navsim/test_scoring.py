"""NAVSIM scenes as ScoringScenes, scored through superad-eval."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from superad_eval import Trajectory, score_scenes
from superad_navsim.fixture import FIXTURE_SPLIT, fixture_local_pose
from superad_navsim.nuplan_map import NuPlanMap
from superad_navsim.scene_filter import SceneFilter
from superad_navsim.scenes import NavsimPaths, load_scenes
from superad_navsim.scoring import to_scoring_scene


@pytest.fixture(scope="module")
def scoring(navsim_root: Path, fixture_map: NuPlanMap) -> dict:
    scenes = load_scenes(NavsimPaths.from_root(navsim_root), FIXTURE_SPLIT, SceneFilter(frame_interval=1))
    return {s.token: to_scoring_scene(s, fixture_map) for s in scenes}


def test_boxes_headings_and_velocities_are_global(scoring: dict) -> None:
    scene = next(iter(scoring.values()))  # t = 1.5 s: ego rear axle at local x = -75
    assert np.allclose(fixture_local_pose(scene.ego_state[:3]), [-75.0, 0.0, 0.0], atol=1e-9)
    k = scene.object_types.index("pedestrian")
    # the pedestrian walks local +x at 1.4 m/s from (-60, 11.5): at t = 1.5 s it is at (-57.9, 11.5)
    assert np.allclose(fixture_local_pose(scene.object_boxes[0, k, :3]), [-57.9, 11.5, 0.0], atol=1e-9)
    assert np.allclose(scene.object_velocities[0, k], 1.4 * np.array([np.cos(np.pi / 6), np.sin(np.pi / 6)]))
    lanes_y = [fixture_local_pose(b)[1] for b in scene.object_boxes[0, :, :3]]
    onc = next(i for i, y in enumerate(lanes_y) if abs(y - 8.0) < 1e-6)  # the car in westbound lane 41
    local = fixture_local_pose(scene.object_boxes[0, onc, :3])
    assert local[2] == pytest.approx(-np.pi) or local[2] == pytest.approx(np.pi)
    cone = scene.object_types.index("traffic_cone")
    assert np.allclose(scene.object_velocities[:, cone], 0.0)
    assert scene.object_boxes.shape[0] == 11 and scene.object_present.all()


def test_route_lights_and_history(scoring: dict) -> None:
    scene = next(iter(scoring.values()))
    assert set(scene.route_lane_ids) == {
        "lane:11",
        "lane:12",
        "lane_connector:21",
        "lane_connector:22",
        "lane:31",
        "lane:32",
    }
    local = np.array([fixture_local_pose(np.r_[p, 0.0])[:2] for p in scene.centerline])
    assert np.allclose(local[:, 1], 0.0, atol=1e-6)  # lane 11 -> 21 -> 31, all on y = 0
    assert local[0, 0] == pytest.approx(-100.0) and local[-1, 0] == pytest.approx(240.0)
    assert scene.traffic_light_lane_ids == ("lane_connector:21", "lane_connector:22")
    assert scene.traffic_light_red.shape == (11, 2)
    assert scene.traffic_light_red[:, 0].all() and not scene.traffic_light_red[:, 1].any()
    assert np.allclose(scene.past_times_s, [-1.5, -1.0, -0.5, 0.0])
    assert np.allclose(scene.human_trajectory.poses[:, 0], 5.0 * np.arange(1, 9))
    assert np.allclose(scene.human_trajectory.poses[:, 1:], 0.0, atol=1e-9)


def test_lane_following_plan_scores_one_on_every_metric(scoring: dict) -> None:
    plans = {
        t: Trajectory(np.column_stack([5.0 * np.arange(1, 9), np.zeros(8), np.zeros(8)])) for t in scoring
    }
    result = score_scenes(scoring, plans, protocol="epdms")
    for name in ("nc", "dac", "ddc", "tlc", "ep", "ttc", "lk", "hc", "ec", "score"):
        assert result.aggregate[name] == pytest.approx(1.0), name


def test_plan_off_the_road_scores_dac_zero(scoring: dict) -> None:
    # a right turn onto the south walkway and beyond (local y < -5 is off every drivable polygon)
    poses = np.array([[1.5 * k, -1.5 * k, -np.pi / 4] for k in range(1, 9)])
    result = score_scenes(scoring, {t: Trajectory(poses) for t in scoring}, protocol="epdms")
    assert result.aggregate["dac"] == 0.0 and result.aggregate["score"] == 0.0


def test_lane_graph_follows_the_nuplan_map(scoring: dict) -> None:
    """Fixture map: lanes 11, 12 (roadblock 10) -> connectors 21, 22 (roadblock connector 20) -> lanes
    31, 32 (roadblock 30, beyond the 100 m map radius here, so the edges into them are dropped); lane 41
    (roadblock 40) drives the other way, unconnected."""
    from superad_navsim.fixture import FIXTURE_SPEED_LIMIT

    scene = next(iter(scoring.values()))
    g = scene.lane_graph
    assert g is not None
    assert g.successors[g.index("lane:11")] == ("lane_connector:21",)
    assert g.predecessors[g.index("lane_connector:22")] == ("lane:12",)
    assert "lane:31" not in g.lane_ids and g.successors[g.index("lane_connector:21")] == ()
    assert g.roadblock_ids[g.index("lane_connector:22")] == "roadblock_connector:20"
    assert g.roadblock_ids[g.index("lane:12")] == "roadblock:10"
    assert g.is_connector[g.index("lane_connector:21")] and not g.is_connector[g.index("lane:41")]
    assert g.successors[g.index("lane:41")] == () and g.predecessors[g.index("lane:41")] == ()
    np.testing.assert_allclose(g.speed_limits, FIXTURE_SPEED_LIMIT)
