"""NAVSIM scenes as SceneSamples, checked against the fixture's hand-placed world.

The tests use a grid offset by 0.1 m at 0.5 m/px, so no fixture edge (all on whole or half metres)
passes through a pixel centre and every expected pixel set is unambiguous.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path

import cv2
import numpy as np
import pytest

from superad_contracts import BEV_CLASSES, BEVGrid
from superad_navsim.fixture import FIXTURE_SPLIT, LIDAR_TO_EGO_TRANSLATION, fixture_local_pose
from superad_navsim.nuplan_map import NuPlanMap
from superad_navsim.sample import SampleConfig, resized_intrinsics, to_scene_sample
from superad_navsim.scene_filter import SceneFilter
from superad_navsim.scenes import NavsimPaths, load_scenes
from superad_navsim.targets import lane_follow

GRID = BEVGrid(-16.1, 47.9, -32.1, 31.9, 0.5)
CONFIG = SampleConfig(bev=GRID, map_elements=12, map_points=16, map_range=50.0)


@pytest.fixture(scope="module")
def scenes(navsim_root: Path) -> list:
    return load_scenes(NavsimPaths.from_root(navsim_root), FIXTURE_SPLIT, SceneFilter(frame_interval=1))


@pytest.fixture(scope="module")
def sample(scenes: list, fixture_map: NuPlanMap):
    # First scene: t = 1.5 s, ego rear axle at local (-75, 0) heading along local +x, so the ego frame
    # is the fixture's local frame shifted by 75 m.
    return to_scene_sample(scenes[0], fixture_map, "navtrain", CONFIG)


def _cls(name: str) -> int:
    return BEV_CLASSES.index(name)


def _row_col(x: float, y: float) -> tuple[int, int]:
    return int(np.floor((x - GRID.x_min) / GRID.resolution)), int(
        np.floor((y - GRID.y_min) / GRID.resolution)
    )


def test_trajectory_status_and_lane_follow(sample) -> None:
    assert sample.validate() is sample
    expected = np.column_stack([5.0 * np.arange(1, 9), np.zeros(8), np.zeros(8)])
    assert np.allclose(sample.trajectory, expected, atol=1e-5)
    assert sample.lane_follow.all()  # the expert drives lane 11's centerline
    assert sample.ego_status.tolist() == [0, 1, 0, 0, 10, 0, 0, 0]
    assert sample.metadata["log_name"] and sample.metadata["cameras"] == list(CONFIG.cameras)


def test_bev_classes_land_on_hand_computed_pixels(sample) -> None:
    bev = sample.bev_semantic
    assert bev.shape == GRID.shape == (128, 128)
    centres_y = GRID.y_min + GRID.resolution * (np.arange(GRID.width) + 0.5)
    r = _row_col(5.0, 0.0)[0]  # a row at ego x = 5.15, clear of every box
    row = bev[r]
    for lo, hi, name in ((-5, -2, "walkway"), (10, 13, "walkway")):
        sel = (centres_y > lo) & (centres_y < hi)
        assert (row[sel] == _cls(name)).all(), name
    road = (centres_y > -2) & (centres_y < 10)
    centre = np.zeros_like(road)
    for yc in (0.0, 4.0, 8.0):  # baselines of lanes 11, 12, 41; drawn 0.5 m wide -> 0.25 m each side
        centre |= np.abs(centres_y - yc) <= 0.25
    assert (row[centre] == _cls("centerline")).all() and centre.sum() == 3
    assert (row[road & ~centre] == _cls("road")).all()
    assert (row[(centres_y < -5) | (centres_y > 13)] == _cls("background")).all()
    # The lead car: centre (16.4, 4), 4.8 x 2 m, heading 0 -> x in [14, 18.8], y in [3, 5].
    centres = GRID.pixel_centers()
    inside = (np.abs(centres[..., 0] - 16.4) < 2.4) & (np.abs(centres[..., 1] - 4.0) < 1.0)
    assert (bev[inside] == _cls("vehicle")).all() and inside.sum() == 10 * 4
    # The pedestrian (0.6 m) and the cone (0.4 m) are smaller than a pixel box: their centre pixel.
    assert bev[_row_col(17.1, 11.5)] == _cls("pedestrian")
    assert bev[_row_col(45.0, -3.5)] == _cls("static_object")
    # Behind the road's start (local x = -100 -> ego x = -25) only background: the grid starts at -16.
    assert (bev[:, (centres_y > -2) & (centres_y < 10)] != _cls("background")).all()


def test_agents_nearest_first_in_the_ego_frame(sample) -> None:
    rows = sample.agent_boxes[sample.agent_mask]
    assert sample.agent_mask.sum() == 2  # the oncoming car (ego x 83) and the parked car are off the grid
    assert np.allclose(rows[0], [16.4, 4.0, 0.0, 4.8, 2.0], atol=1e-5)  # lead car, 16.9 m away
    assert np.allclose(rows[1], [17.1, 11.5, 0.0, 0.6, 0.6], atol=1e-5)  # pedestrian, 20.6 m away
    assert sample.agent_labels[:2].tolist() == [0, 1]
    assert not sample.agent_boxes[~sample.agent_mask].any()


def test_vector_map_edges_and_dividers(sample) -> None:
    lines = sample.map_polylines[sample.map_mask]
    labels = sample.map_labels[sample.map_mask]
    # Within |x|, |y| <= 50: dividers y = 2 (lanes 11 | 12) and y = 6 (lane 12 | westbound 41), and one
    # road edge around the road's rear end: (50, -2) -> (-25, -2) -> (-25, 10) -> (50, 10) or reversed.
    assert sorted(labels.tolist()) == [0, 1, 1]
    for y in (2.0, 6.0):
        line = next(pl for pl, lab in zip(lines, labels) if lab == 1 and abs(pl[0, 1] - y) < 1e-4)
        assert np.allclose(line[:, 1], y, atol=1e-4)
        assert np.allclose(sorted([line[0, 0], line[-1, 0]]), [-25.0, 50.0], atol=1e-4)
    edge = lines[labels == 0][0]
    ends = sorted(map(tuple, np.round(edge[[0, -1]], 4)))
    assert ends == [(50.0, -2.0), (50.0, 10.0)]
    # 16 points evenly spaced by arc length along 75 + 12 + 75 m: every 10.8 m of path
    if edge[0, 1] > 0:
        edge = edge[::-1]
    arc = 10.8 * np.arange(16)
    first = arc <= 75
    assert np.allclose(
        edge[first], np.column_stack([50.0 - arc[first], np.full(first.sum(), -2.0)]), atol=1e-3
    )
    side = (arc > 75) & (arc <= 87)
    assert np.allclose(
        edge[side], np.column_stack([np.full(side.sum(), -25.0), -2.0 + arc[side] - 75]), atol=1e-3
    )
    top = arc > 87
    assert np.allclose(
        edge[top], np.column_stack([-25.0 + arc[top] - 87, np.full(top.sum(), 10.0)]), atol=1e-3
    )


def test_cameras_front_point_lands_on_the_principal_point(sample) -> None:
    f0 = CONFIG.cameras.index("CAM_F0")
    assert sample.images.shape == (3, 64, 128, 3) and sample.images.dtype == np.uint8
    # The fixture's front camera sits 0.5 m ahead of the lidar and looks along ego +x.
    point = np.append(LIDAR_TO_EGO_TRANSLATION + [10.5, 0.0, 0.0], 1.0)
    cam = np.linalg.inv(sample.cam_to_ego[f0].astype(np.float64)) @ point
    assert np.allclose(cam[:3], [0.0, 0.0, 10.0], atol=1e-5)
    uvw = sample.intrinsics[f0] @ cam[:3]
    # original K: principal point (80, 45) of a 160 x 90 image -> (80.5 * 0.8 - 0.5, 45.5 * 64 / 90 - 0.5)
    assert np.allclose(uvw[:2] / uvw[2], [63.9, 45.5 * 64 / 90 - 0.5], atol=1e-4)


def test_resized_intrinsics_follow_the_resized_pixels() -> None:
    # A bright block whose centroid is at pixel (49.5, 29.5) (index coordinates) of a 160 x 90 image.
    img = np.zeros((90, 160), np.float32)
    img[20:40, 40:60] = 1.0
    K = np.array([[96.0, 0.0, 80.0], [0.0, 96.0, 45.0], [0.0, 0.0, 1.0]])
    small = cv2.resize(img, (128, 64), interpolation=cv2.INTER_AREA)
    ys, xs = np.mgrid[0:64, 0:128]
    centroid = np.array([(xs * small).sum(), (ys * small).sum()]) / small.sum()
    ray = np.linalg.inv(K) @ [49.5, 29.5, 1.0]
    uv = resized_intrinsics(K, (160, 90), (128, 64)) @ ray
    # INTER_AREA at a 1.4 ratio keeps the centroid to ~3e-3 px; ignoring the half-pixel shift would
    # be off by 0.1 px.
    assert np.allclose(uv[:2] / uv[2], centroid, atol=1e-2)


def test_lane_follow_rejects_offsets_and_wrong_way(fixture_map: NuPlanMap, scenes: list) -> None:
    now = scenes[0].current.ego_pose  # local (-75, 0, 0)
    theta = now[2]
    c, s = np.cos(theta), np.sin(theta)

    def pose(x: float, y: float, h: float) -> np.ndarray:
        dx, dy = x + 75.0, y
        return np.array([now[0] + c * dx - s * dy, now[1] + s * dx + c * dy, theta + h])

    poses = np.stack(
        [
            pose(-70, 0.3, 0.0),  # 0.3 m off lane 11's centre: follows (tolerance 0.5 m)
            pose(-70, 1.0, 0.0),  # 1 m off lane 11, 3 m off lane 12: not following
            pose(-70, 0.0, np.pi),  # on lane 11 facing backwards
            pose(-70, 8.2, np.pi),  # westbound lane 41, driving its direction
            pose(-70, 0.0, np.radians(40)),  # turning out of the lane
        ]
    )
    got = lane_follow(
        fixture_map, poses, CONFIG.lane_follow_tolerance, np.radians(CONFIG.lane_follow_heading_deg)
    )
    assert got.tolist() == [True, False, False, True, False]
    assert np.allclose(fixture_local_pose(poses[3])[:2], [-70, 8.2])


def test_missing_camera_names_the_token(scenes: list, fixture_map: NuPlanMap) -> None:
    scene = scenes[0]
    h = scene.num_history
    now = dataclasses.replace(
        scene.current, cameras={k: v for k, v in scene.current.cameras.items() if k != "CAM_L0"}
    )
    broken = dataclasses.replace(scene, frames=(*scene.frames[: h - 1], now, *scene.frames[h:]))
    with pytest.raises(ValueError, match=rf"{scene.token}.*CAM_L0"):
        to_scene_sample(broken, fixture_map, "navtrain", CONFIG)
