"""Vectorised geometry against brute-force shapely references."""

from __future__ import annotations

import numpy as np
import shapely

from superad_eval.config import ScorerConfig
from superad_eval.geometry import box_corners, ego_corners, rectangles_intersect, relative_angle
from superad_eval.handbuilt import ObjectSpec, straight_road_scene
from superad_eval.interpolation import interpolate_objects
from superad_eval.metrics import _overlaps
from superad_eval.observation import log_replay_observation
from superad_eval.polyline import Polyline
from superad_eval.scene_map import SceneMap


def _random_boxes(rng: np.random.Generator, n: int) -> np.ndarray:
    return box_corners(
        rng.uniform(-10, 10, n), rng.uniform(-10, 10, n), rng.uniform(-np.pi, np.pi, n),
        rng.uniform(0.2, 4, n), rng.uniform(0.2, 2, n),
    )  # fmt: skip


def test_separating_axis_equals_shapely_intersects() -> None:
    rng = np.random.default_rng(0)
    a, b = _random_boxes(rng, 4000), _random_boxes(rng, 4000)
    want = shapely.intersects(shapely.polygons(a), shapely.polygons(b))
    assert 0.05 < want.mean() < 0.95
    np.testing.assert_array_equal(rectangles_intersect(a, b), want)
    # Exactly touching edges and corners count, as in shapely.
    sq = box_corners(np.zeros(1), np.zeros(1), np.zeros(1), np.ones(1), np.ones(1))
    for shift in ([2.0, 0.0], [2.0, 2.0], [2.0 + 1e-6, 0.0]):
        other = sq + np.array(shift)
        assert rectangles_intersect(sq, other)[0] == shapely.intersects(
            shapely.polygons(sq[0]), shapely.polygons(other[0])
        )


def test_overlaps_equal_brute_force() -> None:
    rng = np.random.default_rng(1)
    objs = []
    for k in range(30):
        x, y, h, vx, vy = rng.uniform([0, -4, -3, -5, -1], [60, 8, 3, 5, 1])
        objs.append(ObjectSpec(f"o{k}", "vehicle", x, y, heading=h, vx=vx, vy=vy))
    scene = straight_road_scene(objects=objs)
    cfg = ScorerConfig()
    obs = log_replay_observation(scene, SceneMap(scene), cfg.vehicle)
    t = np.arange(41) * 0.1
    states = np.zeros((3, 41, 3))
    for p, (v, y, w) in enumerate([(10, 0, 0.0), (14, 1.0, 0.05), (5, -1.0, -0.1)]):
        states[p, :, 0], states[p, :, 1], states[p, :, 2] = v * t, y + 0.5 * np.sin(t), w * t
    corners = ego_corners(states, cfg.vehicle)
    frames = np.arange(41)
    got = _overlaps(corners, obs, frames)
    ego = shapely.polygons(corners)
    obj = shapely.polygons(obs.corners)
    want = shapely.intersects(ego[:, :, None], obj[None]) & obs.present[None]
    assert want.any()
    np.testing.assert_array_equal(got, want)


def test_relative_angle_ahead_and_behind() -> None:
    ang = relative_angle(
        np.array([0.0, 0.0, np.pi / 2]), np.zeros((3, 2)), np.array([[5, 1], [-5, 0.5], [0, 3]])
    )
    np.testing.assert_allclose(ang, [np.arctan2(1, 5), np.pi - np.arctan2(0.5, 5), 0.0], atol=1e-12)


def test_polyline_matches_shapely() -> None:
    rng = np.random.default_rng(2)
    pts = np.cumsum(rng.normal(size=(30, 2)) + [1.0, 0.0], axis=0)
    line = Polyline(pts)
    q = rng.uniform(pts.min(0) - 3, pts.max(0) + 3, size=(500, 2))
    ls = shapely.linestrings(pts)
    np.testing.assert_allclose(line.distance(q), shapely.distance(ls, shapely.points(q)), atol=1e-9)
    np.testing.assert_allclose(line.length, shapely.length(ls))
    s = np.linspace(0, line.length, 50)
    np.testing.assert_allclose(
        line.interpolate(s)[:, :2], shapely.get_coordinates(shapely.line_interpolate_point(ls, s)), atol=1e-9
    )
    # Projection agrees except at ties between equidistant segments.
    proj = line.project(q)
    ref = shapely.line_locate_point(ls, shapely.points(q))
    assert np.mean(np.abs(proj - ref) < 1e-6) > 0.97


def test_vectorised_object_interpolation_matches_per_object_interp() -> None:
    rng = np.random.default_rng(3)
    objs = [ObjectSpec(f"o{k}", "vehicle", float(rng.uniform(0, 50)), 0.0) for k in range(5)]
    base = straight_road_scene(objects=objs)
    boxes = base.object_boxes.copy()
    boxes[..., :3] += rng.normal(size=boxes[..., :3].shape)
    boxes[..., 2] = np.cumsum(rng.uniform(0.5, 1.5, size=(9, 5)), axis=0)  # headings wrap past pi
    import dataclasses

    scene = dataclasses.replace(base, object_boxes=boxes, object_velocities=rng.normal(size=(9, 5, 2)))
    obs = interpolate_objects(scene)
    q = np.arange(41) * 0.1
    ft = np.arange(9) * 0.5
    for j in range(5):
        np.testing.assert_allclose(obs.boxes[:, j, 0], np.interp(q, ft, boxes[:, j, 0]), atol=1e-12)
        np.testing.assert_allclose(
            obs.boxes[:, j, 2], np.interp(q, ft, np.unwrap(boxes[:, j, 2])), atol=1e-12
        )
        np.testing.assert_allclose(
            obs.velocities[:, j, 1], np.interp(q, ft, scene.object_velocities[:, j, 1]), atol=1e-12
        )
