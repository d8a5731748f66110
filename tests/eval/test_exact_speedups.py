"""The faster forms of the scorer's geometry give the very same floats and booleans as the direct forms
they replace (written out here as the references), on crowded random inputs where every branch fires.

No number may move (tests/eval/test_scoring_golden.py pins the outputs to 1e-9); these tests pin the
intermediate arrays bit for bit, which is stricter and catches a reordered float operation at once.
"""

from __future__ import annotations

import numpy as np
import pytest

from superad_eval.geometry import box_bounds, box_corners, cos_sin
from superad_eval.metrics import EgoGeometry, overlaps_batch, projected_overlaps_batch
from superad_eval.observation import ObjectBatch


def _corners_per_corner_formula(x, y, h, half_l, half_w) -> np.ndarray:  # type: ignore[no-untyped-def]
    """The corner formula as it was written before: every corner from its own signed half extents."""
    c, s = np.cos(h), np.sin(h)
    lon = np.array([1.0, -1.0, -1.0, 1.0])
    lat = np.array([1.0, 1.0, -1.0, -1.0])
    hl = np.asarray(half_l)[..., None] * lon
    hw = np.asarray(half_w)[..., None] * lat
    cx = np.asarray(x)[..., None] + c[..., None] * hl - s[..., None] * hw
    cy = np.asarray(y)[..., None] + s[..., None] * hl + c[..., None] * hw
    return np.stack([cx, cy], axis=-1)


@pytest.mark.parametrize("shape", [(), (7,), (41, 40), (3, 5, 6), (41, 203), (5000,)])  # last two: row blocks
def test_box_corners_equal_the_per_corner_formula_bit_for_bit(shape: tuple[int, ...]) -> None:
    rng = np.random.default_rng(len(shape))
    x, y = rng.normal(scale=500.0, size=(2,) + shape)
    h = rng.uniform(-12.0, 12.0, size=shape)
    half_l, half_w = rng.uniform(0.0, 3.0, size=(2,) + shape)
    if shape in ((41, 40), (41, 203)):  # exact zeros, axis-aligned headings and negative zero
        h[0], h[1], x[2], half_l[3] = 0.0, np.pi / 2, -0.0, 0.0
    want = _corners_per_corner_formula(x, y, h, half_l, half_w)
    got = box_corners(x, y, h, half_l, half_w)
    assert got.shape == want.shape == shape + (4, 2)
    assert got.tobytes() == want.tobytes()
    # scalar half extents broadcast like full arrays of them
    assert (
        box_corners(x, y, h, 2.5, 1.1).tobytes()
        == _corners_per_corner_formula(x, y, h, np.full(shape, 2.5), np.full(shape, 1.1)).tobytes()
    )


@pytest.mark.parametrize("shape", [(41, 40), (41, 1280)])  # one block, row blocks
def test_box_corners_of_headings_held_over_all_rows_equal_the_per_corner_formula(shape: tuple) -> None:
    """Headings repeating row 0 bit for bit take cos and sin of row 0 alone (`cos_sin`); a single
    differing bit (here 0.0 against -0.0) takes the direct path. Same bytes either way."""
    rng = np.random.default_rng(7)
    x, y = rng.normal(scale=500.0, size=(2,) + shape)
    h = np.broadcast_to(rng.uniform(-4.0, 4.0, size=shape[1]), shape).copy()
    h[:, :3] = [0.0, -0.0, np.pi]
    boxes = np.stack([x, y, h, *rng.uniform(0.1, 3.0, size=(2,) + shape)], axis=-1)  # strided columns
    for held in (True, False):
        if not held:
            boxes[5, 0, 2] = -0.0
        b = boxes[..., 0], boxes[..., 1], boxes[..., 2], boxes[..., 3], boxes[..., 4]
        assert (cos_sin(b[2])[0].strides[0] == 0) == held  # row 0 broadcast only while held
        assert box_corners(*b).tobytes() == _corners_per_corner_formula(*b).tobytes()


def _crowded(seed: int, counts: list[int], t: int, n: int) -> tuple[EgoGeometry, np.ndarray, ObjectBatch]:
    """Ego boxes of proposals of len(counts) scenes (counts[i] rows each, t steps) among n objects per
    scene packed into the same 30 x 12 m, so that many boxes touch."""
    rng = np.random.default_rng(seed)
    p = sum(counts)
    scene_of = np.repeat(np.arange(len(counts)), counts)
    x = np.cumsum(rng.uniform(0.0, 1.0, size=(p, t)), axis=1) + rng.uniform(-5, 5, size=(p, 1))
    y = rng.uniform(-6.0, 6.0, size=(p, 1)) + np.cumsum(rng.normal(scale=0.1, size=(p, t)), axis=1)
    h = rng.normal(scale=0.4, size=(p, t))
    corners = box_corners(x, y, h, 2.5, 1.1)
    lo, hi = box_bounds(corners)
    speed = rng.uniform(0.0, 12.0, size=(p, t))
    speed[:, :3] = 0.0  # standing still: the projections coincide with the box
    geo = EgoGeometry(
        corners, 0.5 * (corners[:, :, 0] + corners[:, :, 2]), np.stack([x, y], -1), speed, h, lo, hi
    )
    s = len(counts)
    b = np.zeros((s, t, n, 5))
    b[..., 0] = rng.uniform(-5.0, 35.0, size=(s, 1, n)) + np.cumsum(
        rng.uniform(0, 0.8, size=(s, t, n)), axis=1
    )
    b[..., 1] = rng.uniform(-6.0, 6.0, size=(s, 1, n))
    b[..., 2] = rng.normal(scale=0.5, size=(s, t, n))
    b[..., 3], b[..., 4] = rng.uniform(0.3, 5.0, size=(s, 1, n)), rng.uniform(0.3, 2.0, size=(s, 1, n))
    present = rng.uniform(size=(s, t, n)) > 0.1
    obj_corners = box_corners(b[..., 0], b[..., 1], b[..., 2], b[..., 3] / 2, b[..., 4] / 2)
    objects = ObjectBatch(obj_corners, b[..., :2].copy(), 0.5 * np.hypot(b[..., 3], b[..., 4]), present)
    return geo, scene_of, objects


@pytest.mark.parametrize("counts", [[3, 1, 4], [15], [2, 0, 5]])
def test_projected_overlaps_equal_overlaps_of_the_projected_boxes(counts: list[int]) -> None:
    t, n, dt = 41, 30, 0.1
    offsets = np.array([0, 3, 6, 9])
    n_eval = t - int(offsets.max())
    geo, scene_of, objects = _crowded(len(counts), counts, t, n)
    # The former TTC query: every projection as its own box, one overlap query over (P, K * S) boxes.
    ts = np.arange(n_eval)
    u = np.stack([np.cos(geo.heading[:, ts]), np.sin(geo.heading[:, ts])], axis=-1)
    shift = (geo.speed[:, None, ts] * (offsets[:, None] * dt))[..., None] * u[:, None]
    projected = geo.corners[:, None, ts] + shift[:, :, :, None]
    frames = (ts[None, :] + offsets[:, None]).reshape(-1)
    p = len(scene_of)
    want = overlaps_batch(projected.reshape(p, -1, 4, 2), scene_of, objects, frames)
    want = want.reshape(p, len(offsets), n_eval, -1).transpose(0, 2, 1, 3)
    got = projected_overlaps_batch(geo, scene_of, objects, offsets, n_eval, dt)
    assert got.shape == want.shape
    assert want.sum() > 50  # the crowd does collide, at several offsets
    assert want[:, :, 1:].any()
    np.testing.assert_array_equal(got, want)


def _brute_force(
    corners: np.ndarray, scene_of: np.ndarray, objects: ObjectBatch, frames: np.ndarray
) -> np.ndarray:
    """Every (proposal, step, object) pair through the exact rectangle test, no prefilter."""
    from superad_eval.geometry import rectangles_intersect

    obj = objects.corners[scene_of][:, frames]  # (P, S, N, 4, 2)
    present = objects.present[scene_of][:, frames]
    return present & rectangles_intersect(corners[:, :, None], obj)


def test_overlaps_with_given_bounds_frame_runs_and_gathers_equal_brute_force() -> None:
    geo, scene_of, objects = _crowded(5, [4, 2], 41, 30)
    frames = np.arange(41)
    got = overlaps_batch(geo.corners, scene_of, objects, frames, (geo.lo, geo.hi))  # a run: a view
    want = _brute_force(geo.corners, scene_of, objects, frames)
    assert want.sum() > 50
    np.testing.assert_array_equal(got, want)
    for frames in (np.arange(5, 25), np.arange(0, 40, 2), np.array([3, 1, 2, 9])):  # a later run, gathers
        c = geo.corners[:, : len(frames)]
        np.testing.assert_array_equal(
            overlaps_batch(c, scene_of, objects, frames), _brute_force(c, scene_of, objects, frames)
        )


def _varied_scenes() -> list:  # type: ignore[type-arg]
    """Busy demo scenes plus variants: objects missing in some frames (the per-object interpolation
    path), an object on the ego at t = 0 (dropped by log replay), and a scene without objects."""
    import dataclasses

    from superad_eval.handbuilt import demo_scenes

    base = list(demo_scenes(6, seed=3, n_agents=20).values())
    rng = np.random.default_rng(0)
    out = list(base[:3])
    s = base[3]
    present = s.object_present.copy()
    present[rng.uniform(size=present.shape) < 0.25] = False
    present[:, 0] = False
    present[4, 1] = True  # seen in exactly one frame
    out.append(dataclasses.replace(s, token="holes", object_present=present))
    s = base[4]
    boxes = s.object_boxes.copy()
    boxes[:, 2, :3] = s.ego_state[:3]  # object 2 sits on the ego
    out.append(dataclasses.replace(s, token="on-ego", object_boxes=boxes))
    s = base[5]
    out.append(
        dataclasses.replace(
            s,
            token="empty",
            object_boxes=s.object_boxes[:, :0],
            object_velocities=s.object_velocities[:, :0],
            object_present=s.object_present[:, :0],
            object_types=(),
            object_ids=(),
        )
    )
    return out


def test_interpolated_objects_equal_the_gathered_frame_formula() -> None:
    """Objects seen in every frame, interpolated one frame interval at a time, against the former
    (T, N, 5) gather src[k] + frac * step[k] written out."""
    from superad_eval.interpolation import interpolate_objects_joint, scoring_times
    from superad_eval.types import FRAME_INTERVAL_S

    scenes = _varied_scenes()[:3]
    got, _ = interpolate_objects_joint(scenes, 40, 0.1)
    present2 = np.concatenate([s.object_present[:9] for s in scenes], axis=1)
    boxes2 = np.concatenate([s.object_boxes[:9] for s in scenes], axis=1)
    vel2 = np.concatenate([s.object_velocities[:9] for s in scenes], axis=1)
    assert present2.all()
    pos = np.clip(scoring_times(40, 0.1) / FRAME_INTERVAL_S, 0, 8)
    k = np.minimum(np.floor(pos + 1e-9).astype(np.int64), 7)
    frac = (pos - k)[:, None]
    src = np.concatenate([boxes2[..., :3], vel2], axis=-1)
    src[..., 2] = np.unwrap(src[..., 2], axis=0)
    want = src[k] + frac[..., None] * (src[1:] - src[:-1])[k]
    assert got.boxes[..., :3].tobytes() == np.ascontiguousarray(want[..., :3]).tobytes()
    assert got.velocities.tobytes() == np.ascontiguousarray(want[..., 3:]).tobytes()
    assert (
        got.boxes[..., 3:].tobytes()
        == np.broadcast_to(boxes2[0, :, 3:], (41,) + boxes2.shape[1:2] + (2,)).tobytes()
    )


def test_scene_maps_built_together_equal_one_scene_at_a_time() -> None:
    import dataclasses

    import shapely

    from superad_eval.scene_map import SceneMap, scene_maps

    scenes = _varied_scenes()
    far = scenes[1]
    moved = far.ego_state.copy()
    moved[:2] += 150.0  # some polygons beyond the map radius
    scenes.append(dataclasses.replace(far, token="far", ego_state=moved))
    scenes.append(dataclasses.replace(far, token="no-map", map_polygons=()))
    together = scene_maps(scenes, 100.0)
    for scene, got in zip(scenes, together):
        want = SceneMap(scene, 100.0)
        assert got.__dict__.keys() == want.__dict__.keys()
        for k, a in got.__dict__.items():
            b = want.__dict__[k]
            if k in ("geoms", "centerline"):
                assert np.atleast_1d(shapely.to_wkb(a)).tolist() == np.atleast_1d(shapely.to_wkb(b)).tolist()
            elif isinstance(a, np.ndarray):
                assert a.dtype == b.dtype and a.shape == b.shape and a.tobytes() == b.tobytes(), (
                    scene.token,
                    k,
                )
            else:
                assert a == b, (scene.token, k)
    assert len(together[-2].geoms) < len(together[1].geoms) and len(together[-1].geoms) == 0


def test_joint_log_replay_observations_equal_one_scene_at_a_time() -> None:
    from superad_eval.config import VehicleParameters
    from superad_eval.geometry import ego_corners, rectangles_intersect
    from superad_eval.interpolation import interpolate_objects
    from superad_eval.observation import (
        ScoringObservation,
        frames_of_steps,
        log_replay_observations,
        red_lights,
        to_scoring_observation,
    )
    from superad_eval.scene_map import SceneMap

    scenes = _varied_scenes()
    maps = [SceneMap(s) for s in scenes]
    vehicle = VehicleParameters()
    joint = log_replay_observations(scenes, maps, vehicle, 40, 0.1)
    dropped = 0
    for scene, scene_map, got in zip(scenes, maps, joint):
        # The former per-scene construction, written out.
        so = to_scoring_observation(
            interpolate_objects(scene, 40, 0.1), red_lights(scene, scene_map, frames_of_steps(40, 0.1))
        )
        ego0 = ego_corners(scene.ego_state[None, :3], vehicle)[0]
        overlap0 = so.present[0] & rectangles_intersect(so.corners[0], ego0[None])
        dropped += int(overlap0.sum())
        want = ScoringObservation(**{**so.__dict__, "present": so.present & ~overlap0[None]})
        _assert_same_observation(got, want, scene.token)
    assert dropped >= 1
    assert not joint[3].present.all() and joint[5].present.shape == (41, 0)


def test_curvature_normal_equations_equal_the_dense_einsums_bit_for_bit() -> None:
    """`fit_profiles`' structured A^T A and A^T dtheta against the einsums they replace (zero, negative
    zero, negative and tiny values)."""
    from superad_eval.simulation import _curvature_normal_equations, _structure

    rng = np.random.default_rng(11)
    for n, dt, p in [(40, 0.1, 300), (50, 0.1, 7), (1, 0.1, 3), (13, 0.05, 40), (40, 0.2, 1)]:
        v = rng.normal(5.0, 4.0, size=(p, n)) * rng.choice([1e-3, 1.0, 30.0], size=(p, 1))
        v[rng.random(v.shape) < 0.1] = 0.0
        th = rng.normal(0.0, 0.05, size=(p, n)) * rng.choice([1e-6, 1.0, 10.0], size=(p, 1))
        th[rng.random(th.shape) < 0.1] = 0.0
        th[rng.random(th.shape) < 0.05] = -0.0
        w = v * dt
        a = w[:, :, None] * _structure(n, dt)[None]
        ata, aty = _curvature_normal_equations(w, th, dt)
        assert ata.tobytes() == np.einsum("pki,pkj->pij", a, a).tobytes()
        assert aty.tobytes() == np.einsum("pki,pk->pi", a, th).tobytes()


def _scene_with_map(polygons: list[np.ndarray], centerline: np.ndarray):  # type: ignore[no-untyped-def]
    from dataclasses import replace

    from superad_eval.handbuilt import demo_scenes
    from superad_eval.types import MapLayer, MapPolygon

    scene = next(iter(demo_scenes(1, seed=0, n_agents=2).values()))
    polys = tuple(MapPolygon(f"p{i}", MapLayer.ROADBLOCK, ring) for i, ring in enumerate(polygons))
    return replace(scene, map_polygons=polys, route_lane_ids=(), centerline=centerline)


def test_points_in_polygons_equal_contains_xy_for_boxes_and_other_polygons() -> None:
    """Axis-aligned rectangles are decided by their open bounds alone: the answers of GEOS's
    `contains_xy` for every (point, polygon), boundary points included, with other polygons mixed in."""
    import shapely

    from superad_eval.scene_map import SceneMap, _bit_sets, _point_bits, _points_in_polygons

    box = np.array([[-10.0, -2.0], [30.0, -2.0], [30.0, 2.0], [-10.0, 2.0]])
    box_cw = np.array([[0.0, 0.0], [0.0, 5.0], [4.0, 5.0], [4.0, 0.0], [0.0, 0.0]])  # closed, clockwise
    rotated = np.array([[0.0, 0.0], [3.0, 1.0], [2.0, 4.0], [-1.0, 3.0]])
    l_shape = np.array([[0.0, 0.0], [6.0, 0.0], [6.0, 2.0], [2.0, 2.0], [2.0, 6.0], [0.0, 6.0]])
    maps = [
        SceneMap(_scene_with_map([box, box_cw], np.array([[-10.0, 0.0], [30.0, 0.0]]))),
        SceneMap(_scene_with_map([rotated, box, l_shape], np.array([[-10.0, 0.0], [30.0, 0.0]]))),
    ]
    assert maps[0].is_box.tolist() == [True, True]
    assert maps[1].is_box.tolist() == [False, True, False]
    rng = np.random.default_rng(5)
    grid = np.stack(np.meshgrid(np.arange(-11.0, 31.0, 0.5), np.arange(-3.0, 7.0, 0.5)), axis=-1)
    pts = np.concatenate([grid.reshape(-1, 2), rng.uniform([-11, -3], [31, 7], size=(500, 2))])
    xy = np.stack([pts, pts[::-1]])  # (2 rows, M, 2)
    # A third map of 10 polygons (two-byte bit sets): boxes of shared edges and the rotated box moved.
    many = [box + [4.0 * k, 0.0] for k in range(8)] + [rotated + [10.0, 0.0], l_shape]
    maps.append(SceneMap(_scene_with_map(many, np.array([[-10.0, 0.0], [30.0, 0.0]]))))
    for scene_of in map(np.array, ([0, 0], [0, 1], [1, 1], [2, 0], [1, 2])):
        got = _points_in_polygons(maps, scene_of, xy)
        for r, s in enumerate(scene_of):
            for g, geom in enumerate(maps[s].geoms):
                assert got[r, :, g].tolist() == shapely.contains_xy(geom, xy[r, :, 0], xy[r, :, 1]).tolist()
            assert not got[r, :, len(maps[s].geoms) :].any()
        # The one-polygon-at-a-time bit sets of area_flags_batch are these answers' bit sets.
        g_max = max(len(maps[s].geoms) for s in scene_of)
        bits = _point_bits([maps[s] for s in scene_of], np.arange(2), xy[..., 0], xy[..., 1])
        want = _bit_sets(got[:, :, :g_max])
        assert bits.dtype == want.dtype and bits.tolist() == want.tolist()


def test_centerline_beyond_equals_geos_distance_comparison() -> None:
    """Lane keeping's numpy distance test against `shapely.distance(...) > limit` for points exactly at,
    just inside and just beyond the limit, on one- and many-segment centerlines (repeated vertex too)."""
    import shapely

    from superad_eval.scene_map import SceneMap, centerline_beyond_batch

    box = np.array([[-50.0, -50.0], [50.0, -50.0], [50.0, 50.0], [-50.0, 50.0]])
    lines = [
        np.array([[-40.0, 0.0], [40.0, 0.0]]),
        np.array([[-40.0, 0.0], [-10.0, 3.0], [-10.0, 3.0], [5.0, -2.0], [20.0, 10.0], [40.0, 10.5]]),
    ]
    maps = [SceneMap(_scene_with_map([box], line)) for line in lines]
    rng = np.random.default_rng(9)
    limit = 0.5
    xs = rng.uniform(-45.0, 45.0, size=(4, 60))
    exact = np.stack([xs, np.where(rng.random(xs.shape) < 0.5, 0.5, -0.5)], axis=-1)
    exact[..., 1] += rng.choice([0.0, 1e-12, -1e-12, 1e-7, -1e-7, 3.0], size=xs.shape)
    near = np.stack([rng.uniform(-45.0, 45.0, (4, 60)), rng.uniform(-2.0, 12.0, (4, 60))], axis=-1)
    xy = np.concatenate([exact, near], axis=1)  # (4, 120, 2)
    xy[0, 0] = lines[1][1] + [0.0, 0.5]  # exactly 0.5 above a vertex
    scene_of = np.array([0, 0, 1, 1])
    got = centerline_beyond_batch(maps, scene_of, xy, limit)
    line_geoms = np.array([m.centerline for m in maps], dtype=object)[scene_of][:, None]
    want = shapely.distance(line_geoms, shapely.points(xy)) > limit
    assert got.tolist() == want.tolist()


def test_line_locate_points_equal_shapely_bit_for_bit() -> None:
    """The numpy restatement of GEOS's `line_locate_point` on kinked, straight and repeated-vertex lines,
    points on vertices, on the lines, beside and beyond their ends."""
    import shapely

    from superad_eval.geos_linear import line_locate_points

    rng = np.random.default_rng(3)
    lines = [
        np.array([[-60.0, 0.0], [300.0, 0.0]]),
        np.cumsum(rng.normal(size=(9, 2)) * 20.0, axis=0) + 1e3,
        np.array([[0.0, 0.0], [5.0, 5.0], [5.0, 5.0], [10.0, 0.0], [0.0, 0.0]]),  # repeated vertex, closed
        np.array([[1.0, 1.0], [1.0 + 1e-7, 1.0]]),
    ]
    line_of = rng.integers(0, len(lines), size=3000)
    on_vertex = np.array([lines[g][rng.integers(len(lines[g]))] for g in line_of])
    jitter = rng.normal(size=(3000, 2)) * rng.choice([0.0, 1e-9, 0.5, 30.0, 500.0], size=(3000, 1))
    xy = on_vertex + jitter
    xy[:5] = [[-1e6, 0.0], [-100.0, 0.0], [400.0, 1.0], [120.0, 0.0], [300.0, 0.0]]
    line_of[:5] = 0
    geoms = np.array([shapely.linestrings(ln) for ln in lines], dtype=object)
    want = shapely.line_locate_point(geoms[line_of], shapely.points(xy))
    got = line_locate_points(lines, line_of, xy)
    assert np.array_equal(got, want, equal_nan=True)
    assert got.tobytes() == want.tobytes()


def test_references_from_trajectories_equal_one_call_per_scene() -> None:
    """The batched planned-pose interpolation (frame change, unwrap, `np.interp` restated) against
    `reference_from_trajectory` scene by scene: shifted and turned egos, heading wraps."""
    from dataclasses import replace

    from superad_eval.handbuilt import demo_scenes
    from superad_eval.interpolation import reference_from_trajectory, references_from_trajectories
    from superad_eval.types import Trajectory

    rng = np.random.default_rng(4)
    scenes, trajs = [], []
    for k, scene in enumerate(demo_scenes(24, seed=1, n_agents=2).values()):
        ego = scene.ego_state.copy()
        ego[:3] += rng.normal(size=3) * [200.0, 200.0, 4.0]
        poses = np.cumsum(rng.normal(size=(8, 3)) * [3.0, 1.0, 0.4], axis=0)
        if k % 3 == 0:
            poses[:, 2] += np.pi * np.arange(8)  # headings that unwrap
        scenes.append(replace(scene, ego_state=ego))
        trajs.append(Trajectory(poses))
    want = np.stack([reference_from_trajectory(s, t, 40, 0.1) for s, t in zip(scenes, trajs)])
    got = references_from_trajectories(scenes, trajs, 40, 0.1)
    assert got.tobytes() == want.tobytes()


def _forecast_one_scene(scene, vehicle, scene_map, num_steps, dt):  # type: ignore[no-untyped-def]
    """`navsim_forecast` as it was written before the batched form: one scene, types as strings."""
    import shapely

    from superad_eval.geometry import ego_centers, ego_corners, rectangles_intersect
    from superad_eval.pdm_navsim import FORECAST_HOLD_STEPS, MAX_OBJECTS, _normalize_angle
    from superad_eval.types import AGENT_TYPES

    ego = scene.ego_state
    ego_centre = ego_centers(ego[None, :3], vehicle)[0]
    present0, boxes0, vel0 = scene.object_present[0], scene.object_boxes[0], scene.object_velocities[0]
    dist = np.hypot(boxes0[:, 0] - ego_centre[0], boxes0[:, 1] - ego_centre[1])
    types = np.array(["static" if t not in AGENT_TYPES else t for t in scene.object_types])
    ok = present0 & (dist <= 100.0)
    keep = np.zeros(len(types), dtype=bool)
    for kind, cap in MAX_OBJECTS.items():
        idx = np.flatnonzero(ok & (types == kind))
        keep[idx[np.argsort(dist[idx], kind="stable")[:cap]]] = True
    corners0 = box_corners(boxes0[:, 0], boxes0[:, 1], boxes0[:, 2], boxes0[:, 3] / 2, boxes0[:, 4] / 2)
    ego_box = ego_corners(ego[None, :3], vehicle)[0]
    keep &= ~rectangles_intersect(corners0, ego_box[None])
    sel = np.flatnonzero(keep)
    is_agent = types[sel] != "static"
    speed = np.where(is_agent, np.hypot(vel0[sel, 0], vel0[sel, 1]), 0.0)
    heading = boxes0[sel, 2]
    forward = np.abs(_normalize_angle(heading - np.arctan2(vel0[sel, 1], vel0[sel, 0]))) < np.pi / 2
    track_heading = np.where(forward, heading, _normalize_angle(heading + np.pi))
    dxy = speed[:, None] * np.stack([np.cos(track_heading), np.sin(track_heading)], axis=1)
    held_t = (np.arange(num_steps + 1) // FORECAST_HOLD_STEPS) * FORECAST_HOLD_STEPS * dt
    shift = held_t[:, None, None] * dxy[None]
    route = set(scene.route_lane_ids)
    red0 = scene.traffic_light_red[0]
    red_ids = [lid for k, lid in enumerate(scene.traffic_light_lane_ids) if red0[k] and lid in route]
    ego_poly = shapely.polygons(ego_box)
    red_lead = [not shapely.within(ego_poly, scene_map.polygon_of(lid)) for lid in red_ids]
    return {
        "corners": corners0[sel][None] + shift[:, :, None],
        "centers": boxes0[sel, :2][None] + shift,
        "radius": np.broadcast_to(0.5 * np.hypot(boxes0[sel, 3], boxes0[sel, 4]), (num_steps + 1, len(sel))),
        "velocities": np.broadcast_to(dxy[None], (num_steps + 1, len(sel), 2)),
        "first_speed": np.hypot(vel0[sel, 0], vel0[sel, 1]),
        "is_agent": is_agent,
        "ids": tuple(scene.object_ids[i] for i in sel),
        "speed": speed,
        "heading": heading,
        "red_lead": np.array(red_lead, dtype=bool),
    }


def test_navsim_forecasts_equal_the_one_scene_forecast() -> None:
    """The batched NAVSIM forecast against the per-scene code it replaced, with the type caps binding
    (90 vehicles, 90 pedestrians), static objects and a scene without objects in one batch."""
    from dataclasses import replace

    from superad_eval.config import VehicleParameters
    from superad_eval.handbuilt import demo_scenes
    from superad_eval.pdm_navsim import navsim_forecasts
    from superad_eval.scene_map import SceneMap

    base = list(demo_scenes(4, seed=2, n_agents=90).values())
    none = replace(
        base[3],
        object_ids=(),
        object_types=(),
        object_boxes=base[3].object_boxes[:, :0],
        object_velocities=base[3].object_velocities[:, :0],
        object_present=base[3].object_present[:, :0],
    )
    scenes = [
        replace(base[0], object_types=("vehicle",) * 90),
        replace(base[1], object_types=("pedestrian",) * 90),
        base[2],
        none,
        base[3],
    ]
    maps = [SceneMap(s) for s in scenes]
    vehicle = VehicleParameters()
    got = navsim_forecasts(scenes, vehicle, maps, 50, 0.1)
    for scene, scene_map, fc in zip(scenes, maps, got):
        want = _forecast_one_scene(scene, vehicle, scene_map, 50, 0.1)
        obs = fc.observation
        for key in ("corners", "centers", "radius", "velocities", "first_speed", "is_agent"):
            assert getattr(obs, key).tobytes() == np.ascontiguousarray(want[key]).tobytes(), key
        assert obs.ids == want["ids"]
        assert fc.agent_speed.tobytes() == want["speed"].tobytes()
        assert fc.agent_heading.tobytes() == want["heading"].tobytes()
        assert fc.red_in_leader_search.tolist() == want["red_lead"].tolist()
    assert len(got[0].observation.ids) == 50 and len(got[3].observation.ids) == 0


@pytest.mark.parametrize("g", [0, 1, 6, 8, 9, 17, 40, 64])
def test_area_flags_from_bit_sets_equal_the_polygon_axis_reductions(g: int) -> None:
    """The bit-set form of the ego-area flags against the dense reductions, on random containment with
    every flag both ways (lanes sharing corners, boxes inside one lane, corners off the drivable area)."""
    from superad_eval.scene_map import _area_flags_bits, _area_flags_dense

    rng = np.random.default_rng(g)
    p, t = 30, 41
    inside = rng.random((p, t, 6, g)) < rng.choice([0.05, 0.3, 0.8], size=(p, 1, 1, 1))
    inside[: p // 3, :, :4] = inside[: p // 3, :, :1]  # all four corners in the same polygons
    masks = [rng.random((p, 1, g)) < 0.5 for _ in range(4)]
    want, got = _area_flags_dense(inside, *masks), _area_flags_bits(inside, *masks)
    for name in (
        "multiple_lanes",
        "non_drivable",
        "oncoming",
        "center_in_intersection",
        "rear_axle_in_intersection",
    ):
        assert getattr(got, name).tolist() == getattr(want, name).tolist(), name


def _touching_pairs(rng: np.random.Generator, n: int, origin: float) -> tuple[np.ndarray, np.ndarray]:
    """n rectangle pairs around `origin` whose gaps straddle 0 closely: b is a copy of a (or of a
    random box) moved by a's edge vectors times 1 + a tiny factor, or rotated a little, so that
    many touch to within rounding; some are slivers or axis-aligned."""
    x, y = origin + rng.uniform(-20.0, 20.0, size=(2, n))
    h = np.where(rng.uniform(size=n) < 0.2, rng.choice([0.0, np.pi / 2, -np.pi], size=n), rng.normal(size=n))
    hl, hw = rng.uniform(0.0005, 3.0, size=(2, n))
    a = box_corners(x, y, h, hl, hw)
    tiny = rng.choice([0.0, 1e-15, -1e-12, 1e-9, 1e-6], size=(n, 1))
    step = rng.choice([-1.0, 1.0], size=(n, 1)) * (1.0 + tiny)
    edge = np.where(rng.uniform(size=(n, 1)) < 0.5, a[:, 0] - a[:, 1], a[:, 0] - a[:, 3])  # (n, 2)
    b = a + (step * edge)[:, None]
    turn = rng.uniform(size=n) < 0.3  # a rotated box touching at a corner or an edge
    b[turn] = box_corners(
        x[turn] + 2 * hl[turn] * np.cos(h[turn]), y[turn] + 2 * hl[turn] * np.sin(h[turn]),
        h[turn] + rng.normal(scale=0.3, size=turn.sum()), hl[turn], hw[turn],
    )  # fmt: skip
    return a, b


@pytest.mark.parametrize("origin", [0.0, 4.0e3, 3.0e5])
def test_clear_gap_decides_only_what_rectangles_intersect_decides_alike(origin: float) -> None:
    from superad_eval.geometry import clear_gap, gap_margin, rect_frames, rectangles_intersect

    rng = np.random.default_rng(int(origin))
    a, b = _touching_pairs(rng, 20000, origin)
    far_a, far_b = box_corners(*rng.uniform(origin - 9, origin + 9, size=(3, 2, 6000)), 2.4, 1.0)
    a, b = np.concatenate([a, far_a]), np.concatenate([b, far_b])
    b[:50, 2] += 0.01  # not rectangles: never decided
    b[50:60] = np.nan
    fa, fb = rect_frames(a), rect_frames(b)
    gap = clear_gap(fb.cx - fa.cx, fb.cy - fa.cy, (fa.ux, fa.uy, fa.hl, fa.hw), (fb.ux, fb.uy, fb.hl, fb.hw))
    m = gap_margin(max(fa.scale, fb.scale))
    ok = fa.ok & fb.ok
    exact = rectangles_intersect(a, b)
    sep, hit = ok & (gap > m), ok & (gap < -m)
    assert not ok[:60].any()
    assert not exact[sep].any()
    assert exact[hit].all()
    assert sep.sum() > 2000 and hit.sum() > 1000  # both classes are well populated
    assert (~sep & ~hit & exact).sum() > 100 and (~sep & ~hit & ~exact).sum() > 100  # and the band


def test_overlaps_far_from_the_origin_equal_brute_force() -> None:
    """3e5 m out the undecided band of `clear_gap` is 0.3 m wide, so many pairs take the exact test
    inside `_pair_hits`: the answers are still the brute-force ones (and TTC's projected ones)."""
    geo, scene_of, objects = _crowded(7, [4, 3], 41, 30)
    d = np.array([3.0e5, -2.0e5])
    corners = geo.corners + d
    lo, hi = box_bounds(corners)
    geo = EgoGeometry(corners, geo.centers + d, geo.rear_axles + d, geo.speed, geo.heading, lo, hi)
    objects = ObjectBatch(objects.corners + d, objects.centers + d, objects.radius, objects.present)
    frames = np.arange(41)
    want = _brute_force(geo.corners, scene_of, objects, frames)
    assert want.sum() > 50
    np.testing.assert_array_equal(overlaps_batch(geo.corners, scene_of, objects, frames), want)
    offsets, dt = np.array([0, 3, 6, 9]), 0.1
    n_eval = 41 - 9
    ts = np.arange(n_eval)
    u = np.stack([np.cos(geo.heading[:, ts]), np.sin(geo.heading[:, ts])], axis=-1)
    shift = (geo.speed[:, None, ts] * (offsets[:, None] * dt))[..., None] * u[:, None]
    projected = (geo.corners[:, None, ts] + shift[:, :, :, None]).reshape(len(scene_of), -1, 4, 2)
    want = _brute_force(projected, scene_of, objects, (ts[None, :] + offsets[:, None]).reshape(-1))
    want = want.reshape(len(scene_of), len(offsets), n_eval, -1).transpose(0, 2, 1, 3)
    np.testing.assert_array_equal(projected_overlaps_batch(geo, scene_of, objects, offsets, n_eval, dt), want)


def _ttc_per_proposal_loop(geo, flags, scene_of, objects, cfg):  # type: ignore[no-untyped-def]
    """TTC as it was written before: NAVSIM's loop over each proposal's dense overlaps, in row-major
    order, with its ignore list and its break at the first collision."""
    from superad_eval.geometry import relative_angle

    offsets = np.array(cfg.ttc_offsets)
    n_eval = min(geo.speed.shape[1], objects.present.shape[1] - int(offsets.max()))
    hits_arr = projected_overlaps_batch(geo, scene_of, objects, offsets, n_eval, cfg.simulator.dt)
    ttc = np.ones(len(scene_of))
    ahead, behind = np.deg2rad(cfg.ahead_angle_deg), np.deg2rad(cfg.behind_angle_deg)
    for pi in np.flatnonzero(hits_arr.any(axis=(1, 2, 3))):
        centers = objects.centers[scene_of[pi]]
        ignored: set[int] = set()
        for ti, ki, ni in zip(*np.nonzero(hits_arr[pi])):
            if ni in ignored or geo.speed[pi, ti] < cfg.stopped_speed_threshold:
                continue
            ang = relative_angle(
                geo.heading[pi, ti], geo.rear_axles[pi, ti], centers[ti + offsets[ki], ni], cfg.mode
            )
            risky_area = (
                flags.multiple_lanes[pi, ti]
                or flags.non_drivable[pi, ti]
                or flags.rear_axle_in_intersection[pi, ti]
            )
            if ang < ahead or (risky_area and not ang > behind):
                ttc[pi] = 0.0
                break
            ignored.add(ni)
    return ttc


@pytest.mark.parametrize("mode", ["navsim", "spec"])
def test_ttc_from_first_judged_hits_equals_the_per_proposal_loop(mode: str) -> None:
    """Judging only each (proposal, object)'s first hit at a moving step, in row-major order, gives the
    loop's TTC: on crowded proposals with slow steps, risky areas both ways and objects hit again."""
    from superad_eval.config import ScorerConfig
    from superad_eval.metrics import SceneRows, time_to_collision_batch
    from superad_eval.scene_map import AreaFlags

    cfg = ScorerConfig.for_mode(mode)
    geo, scene_of, objects = _crowded(11, [6, 9, 5], 41, 4)  # some proposals stay clear
    rng = np.random.default_rng(3)
    speed = geo.speed.copy()
    speed[rng.uniform(size=speed.shape) < 0.3] = 0.05  # stopped at random steps
    geo = EgoGeometry(geo.corners, geo.centers, geo.rear_axles, speed, geo.heading, geo.lo, geo.hi)
    p, t = speed.shape
    for risky_share in (0.0, 0.3):
        flags = AreaFlags(*(rng.uniform(size=(p, t)) < risky_share for _ in range(5)))
        rows = SceneRows(scene_of, (), objects)  # TTC reads the padded objects only
        want = _ttc_per_proposal_loop(geo, flags, scene_of, objects, cfg)
        assert 0 < want.sum() < p  # some proposals collide, some do not
        np.testing.assert_array_equal(time_to_collision_batch(geo, flags, rows, cfg), want)


def test_nuplan_relative_angle_of_one_contact_equals_the_array_form() -> None:
    """The scalar fast path of NAVSIM's relative angle: the array form's floats and NaNs (targets on
    the heading line, at the origin)."""
    from superad_eval.config import EvalMode
    from superad_eval.geometry import relative_angle

    rng = np.random.default_rng(9)
    h = rng.uniform(-4.0, 4.0, size=400)
    o = rng.normal(scale=300.0, size=(400, 2))
    t = o + rng.normal(scale=5.0, size=(400, 2))
    t[:100] = o[:100] + rng.uniform(0.1, 20.0, size=(100, 1)) * np.stack(
        [np.cos(h[:100]), np.sin(h[:100])], -1
    )
    t[100:105] = o[100:105]
    want = relative_angle(h, o, t, EvalMode.NAVSIM)
    got = np.array([relative_angle(h[i], o[i], t[i], EvalMode.NAVSIM) for i in range(400)])
    assert np.isnan(want).sum() >= 5
    assert got.tobytes() == want.tobytes()


def _tlc_per_scene_loop(geo, scene_of, observations):  # type: ignore[no-untyped-def]
    """TLC as it was written before: per scene, per red connector, the bounding-box candidates."""
    import shapely

    p, t = geo.speed.shape
    hits = np.zeros((p, t), dtype=bool)
    for si, obs in enumerate(observations):
        mine = np.flatnonzero(scene_of == si)
        for r, geom in enumerate(obs.red_geoms):
            steps = np.flatnonzero(obs.red_active[:, r])
            if not len(steps):
                continue
            x0, y0, x1, y1 = shapely.bounds(geom)
            lo_r, hi_r = geo.lo[mine][:, steps], geo.hi[mine][:, steps]
            near = (lo_r[..., 0] <= x1) & (hi_r[..., 0] >= x0) & (lo_r[..., 1] <= y1) & (hi_r[..., 1] >= y0)
            pi, ti = np.nonzero(near)
            if len(pi):
                boxes = shapely.polygons(geo.corners[mine[pi], steps[ti]])
                hits[mine[pi], steps[ti]] |= shapely.intersects(boxes, geom)
    return np.where(hits.any(axis=1), 0.0, 1.0)


def test_tlc_in_one_intersects_call_equals_the_per_scene_loop() -> None:
    """Red connectors of several scenes (none, one never red, rotated ones) against their rows only,
    rows not grouped by scene."""
    from types import SimpleNamespace

    import shapely

    from superad_eval.metrics import SceneRows, traffic_light_compliance_batch

    geo, scene_of, objects = _crowded(13, [5, 4, 6, 3], 41, 2)
    rng = np.random.default_rng(4)
    scene_of = rng.permutation(scene_of)  # the loop takes each scene's rows wherever they are
    observations = []
    for si, n_red in enumerate([3, 0, 2, 4]):
        c = box_corners(*rng.uniform([-5, -6, -1, 0.5, 0.5], [35, 6, 1, 4, 3], size=(n_red, 5)).T)
        active = rng.uniform(size=(41, n_red)) < 0.2
        if si == 0:
            active[:, 1] = False
        observations.append(SimpleNamespace(red_geoms=shapely.polygons(c), red_active=active))
    rows = SceneRows(scene_of, tuple(observations), objects)  # type: ignore[arg-type]
    want = _tlc_per_scene_loop(geo, scene_of, observations)
    assert 0 < want.sum() < len(scene_of)
    np.testing.assert_array_equal(traffic_light_compliance_batch(geo, rows), want)


def _assert_same_observation(got, want, token: str) -> None:  # type: ignore[no-untyped-def]
    from dataclasses import fields

    from superad_eval.observation import ScoringObservation

    for f in fields(ScoringObservation):
        a, b = getattr(got, f.name), getattr(want, f.name)
        if f.name in ("ids", "red_geoms"):
            assert list(a) == list(b), (token, f.name)
        else:
            assert a.dtype == b.dtype and a.shape == b.shape and a.tobytes() == b.tobytes(), (token, f.name)


@pytest.mark.parametrize("equal_counts", [True, False])
def test_constant_velocity_observations_equal_one_scene_at_a_time(equal_counts: bool) -> None:
    import dataclasses

    from superad_eval.handbuilt import demo_scenes, traffic_scene
    from superad_eval.observation import (
        ObjectBatch,
        constant_velocity_observation,
        constant_velocity_observations,
    )
    from superad_eval.scene_map import SceneMap

    scenes = list(demo_scenes(5, seed=4, n_agents=24).values())
    # A red light ahead (held from t = 0), objects absent at t = 0, an object at rest and -0.0 velocities.
    rng = np.random.default_rng(1)
    scenes[1] = traffic_scene(
        "red", rng, 24, ego_speed=9.0, intersection_x=(30.0, 50.0), red_light_frames=range(9)
    )
    present = scenes[2].object_present.copy()
    present[0, :5] = False
    vel = scenes[2].object_velocities.copy()
    vel[0, 6], vel[0, 7] = 0.0, -0.0
    scenes[2] = dataclasses.replace(scenes[2], object_present=present, object_velocities=vel)
    if not equal_counts:
        s, keep = scenes[3], slice(0, 7)
        scenes[3] = dataclasses.replace(
            s,
            object_ids=s.object_ids[keep],
            object_types=s.object_types[keep],
            object_boxes=s.object_boxes[:, keep],
            object_velocities=s.object_velocities[:, keep],
            object_present=s.object_present[:, keep],
        )
    maps = [SceneMap(s) for s in scenes]
    got = constant_velocity_observations(scenes, maps, num_steps=50, dt=0.1)
    for scene, scene_map, g in zip(scenes, maps, got):
        _assert_same_observation(g, constant_velocity_observation(scene, scene_map, 50, 0.1), scene.token)
    assert any(len(g.red_geoms) for g in got)
    if equal_counts:  # scene-major rows: the batch stacks back without a copy
        assert not ObjectBatch.of(got).corners.flags.writeable
