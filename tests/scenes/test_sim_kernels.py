"""The simulation's exact speed-ups (issue 17) give bit for bit what the code they replaced gave.

Each reference below is the previous implementation, kept here verbatim in spirit (numpy where it was
numpy), and compared on random inputs built to hit the edge cases (ties, signed zeros, path ends) and on
generated worlds.
"""

from __future__ import annotations

import bisect
import math

import numpy as np
import pytest
import shapely

from superad_scenes import profile
from superad_scenes.frames import _vehicle_states, extract_frames
from superad_scenes.generate import _rngs
from superad_scenes.geometry import FastPath, project_onto, project_segments, unwrap_angles
from superad_scenes.scenarios import build_episode, run_episode
from superad_scenes.scoring import MAP_RADIUS, near_map_item
from superad_scenes.traffic import _EGO_TAUS, _ENTER_BY, EGO_FRONT, EGO_WIDTH, _corridor_pick


def _same(a, b) -> bool:
    a, b = np.asarray(a), np.asarray(b)
    return a.shape == b.shape and a.dtype == b.dtype and a.tobytes() == b.tobytes()


def _polyline(rng: np.random.Generator, n: int) -> np.ndarray:
    heading = np.cumsum(rng.normal(0, 0.2, n))
    step = rng.uniform(0.3, 3.0, n)
    return np.cumsum(np.stack([step * np.cos(heading), step * np.sin(heading)], 1), axis=0)


@pytest.mark.parametrize("seed", range(6))
def test_unwrap_angles_is_np_unwrap(seed: int) -> None:
    rng = np.random.default_rng(seed)
    cases = [
        np.cumsum(rng.normal(0, 0.3, 50)),
        rng.uniform(-4, 4, 40),  # jumps beyond pi: np.unwrap's own path
        np.array([0.0, -0.0, -0.0, 0.5, -0.0]),
        np.array([0.0, np.pi, 0.0, -np.pi]),  # steps of exactly pi
        np.array([0.1, np.nan, 0.2]),
        np.array([-0.0]),
        np.cumsum(rng.normal(0, 0.3, 30))[::2],  # strided view
    ]
    for p in cases:
        assert _same(unwrap_angles(p), np.unwrap(p))


def _pose1_reference(path: FastPath, s: float, lateral: float = 0.0) -> tuple[float, float, float]:
    ss = path._s
    if s <= 0.0:
        h = path._h[0]
        x, y = path._x[0] + s * math.cos(h), path._y[0] + s * math.sin(h)
    elif s >= ss[-1]:
        h = path._h[-1]
        over = s - ss[-1]
        x, y = path._x[-1] + over * math.cos(h), path._y[-1] + over * math.sin(h)
    else:
        k = bisect.bisect_right(ss, s) - 1
        u = (s - ss[k]) / (ss[k + 1] - ss[k])
        x = path._x[k] + u * (path._x[k + 1] - path._x[k])
        y = path._y[k] + u * (path._y[k + 1] - path._y[k])
        h = path._h[k] + u * (path._h[k + 1] - path._h[k])
    if lateral:
        x -= math.sin(h) * lateral
        y += math.cos(h) * lateral
    return x, y, h


@pytest.mark.parametrize("seed", range(4))
def test_pose1_and_xy_many_match_the_reference(seed: int) -> None:
    rng = np.random.default_rng(seed)
    path = FastPath(_polyline(rng, 80))
    arcs = [*rng.uniform(-20, path.length + 20, 400).tolist(), *path._s, 0.0, -0.0, path.length]
    lats = rng.normal(0, 2, len(arcs)).tolist()
    for s, lat in zip(arcs, lats):
        assert path.pose1(s, lat) == _pose1_reference(path, s, lat)
        assert path.pose1(s) == _pose1_reference(path, s)
    flat = path.xy_many(arcs)
    assert flat == [v for s in arcs for v in _pose1_reference(path, s)[:2]]


@pytest.mark.parametrize("seed", range(4))
def test_sliced_segment_table_projects_like_the_slice(seed: int) -> None:
    rng = np.random.default_rng(seed)
    path = FastPath(_polyline(rng, 60))
    xy = rng.uniform(-30, 80, (50, 2))
    xy[:5] = path.points[10:15]  # on the line: zero cross products
    for lo, hi in ((0, 60), (3, 20), (40, 60), (7, 9)):
        got = project_segments(path.segments(lo, hi), path.s[lo:hi], xy)
        want = project_onto(path.points[lo:hi], path.s[lo:hi], xy)
        assert all(_same(g, w) for g, w in zip(got, want))
    assert all(_same(g, w) for g, w in zip(path.project(xy), project_onto(path.points, path.s, xy)))


def _pick_reference(path, ego_s, ego_v, s_abs, lat, heads, half_len, half_wid, vels):
    """The ego corridor's selection as numpy arrays (the code _corridor_pick replaced)."""
    n_tau = len(_EGO_TAUS)
    hl, hw = np.array(half_len)[None], np.array(half_wid)[None]
    s_abs = s_abs.reshape(len(heads), n_tau).T
    lat = np.abs(lat).reshape(len(heads), n_tau).T
    rel = np.asarray(heads)[None] - np.interp(s_abs, path.s, path.vertex_heading)
    sin_rel, cos_rel = np.sin(rel), np.cos(rel)
    across = np.abs(hl * sin_rel) + np.abs(hw * cos_rel)
    along = np.abs(hl * cos_rel) + np.abs(hw * sin_rel)
    reach = EGO_WIDTH / 2 + 0.35 + across
    ahead = s_abs > ego_s + 0.5
    in_now = (lat[0] < reach[0]) & ahead[0]
    rel_s = s_abs - ego_s
    gap = rel_s - EGO_FRONT - along
    arrive = rel_s / max(ego_v, 2.0)
    ego_future = np.array([ego_s + ego_v * tau for tau in _EGO_TAUS])[:, None]
    entering = (lat < reach) & ahead & (s_abs + along > ego_future) & ~in_now[None] & (arrive < _ENTER_BY)
    entering[0] = False
    best_gap, best_v = math.inf, 0.0
    if in_now.any():
        j = int(np.argmin(np.where(in_now, gap[0], np.inf)))
        best_gap = float(gap[0, j])
        k = min(max(bisect.bisect_right(path._s, float(s_abs[0, j])) - 1, 0), len(path._h) - 1)
        h = path._h[k]
        best_v = max(0.0, float(vels[j][0] * math.cos(h) + vels[j][1] * math.sin(h)))
    if entering.any():
        masked = np.where(entering, gap, np.inf)
        k, j = np.unravel_index(int(np.argmin(masked)), masked.shape)
        g = float(masked[k, j])
        if g < best_gap:
            m = min(max(bisect.bisect_right(path._s, float(s_abs[k, j])) - 1, 0), len(path._h) - 1)
            h = path._h[m]
            best_gap, best_v = g, max(0.0, float(vels[j][0] * math.cos(h) + vels[j][1] * math.sin(h)))
    return max(best_gap, 0.0), best_v


@pytest.mark.parametrize("seed", range(40))
def test_corridor_pick_matches_the_numpy_reference(seed: int) -> None:
    rng = np.random.default_rng(seed)
    path = FastPath(np.stack([np.linspace(0, 120, 61), 0.02 * np.linspace(0, 120, 61) ** 1.5], 1))
    n_act = int(rng.integers(1, 12))
    ego_s, ego_v = float(rng.uniform(0, 30)), float(rng.choice([0.0, 1.0, rng.uniform(0, 15)]))
    s_abs = rng.uniform(ego_s - 5, ego_s + 70, n_act * 4)
    lat = rng.normal(0, 2.5, n_act * 4)
    if seed % 3 == 0:  # ties: duplicated actors, quantised gaps, exact zeros
        s_abs = np.round(s_abs)
        lat[::3] = 0.0
        lat[1::5] = -0.0
        if n_act > 1:
            s_abs[4:8], lat[4:8] = s_abs[:4], lat[:4]
    if seed % 4 == 1:  # nothing in the corridor now: the entering test decides
        lat[0::4] = 8.0
    heads = rng.uniform(-np.pi, np.pi, n_act).tolist()
    half_len = rng.choice([0.5, 2.3, 2.4], n_act).tolist()
    half_wid = rng.choice([0.5, 0.95, 1.0], n_act).tolist()
    if seed % 3 == 0 and n_act > 1:
        heads[1], half_len[1], half_wid[1] = heads[0], half_len[0], half_wid[0]
    vels = [tuple(v) for v in rng.normal(0, 5, (n_act, 2)).tolist()]
    args = (path, ego_s, ego_v, s_abs, lat, heads, half_len, half_wid, vels)
    assert _corridor_pick(*args) == _pick_reference(*args)


@pytest.mark.parametrize(("split", "index"), [("navtest", 0), ("navtest", 3), ("navhard", 1), ("navsafe", 2)])
def test_corridor_pick_matches_the_reference_in_generated_worlds(split: str, index: int, monkeypatch) -> None:
    import superad_scenes.traffic as traffic

    calls = []

    def both(*args):
        got = _corridor_pick(*args)
        assert got == _pick_reference(*args)
        calls.append(got)
        return got

    monkeypatch.setattr(traffic, "_corridor_pick", both)
    world, _ = _rngs(split, 0, index)
    run_episode(build_episode(split, world, profile("smoke")), world, until=4.0)
    assert calls


def test_near_map_item_matches_the_polygon_distance() -> None:
    rng = np.random.default_rng(0)
    for index in range(6):
        world, _ = _rngs("navtest", 0, index)
        rmap = build_episode("navtest", world, profile("smoke")).map
        items = list(rmap.roadblocks.values()) + [
            a for a in rmap.areas if a.kind in ("intersection", "carpark")
        ]
        for x, y in rng.uniform(-250, 250, (25, 2)).tolist():
            point = shapely.Point(x, y)
            for item in items:
                fresh = type(item).__new__(type(item))  # no polygon built yet: the outline decides
                fresh.__dict__.update({k: v for k, v in item.__dict__.items() if k != "polygon"})
                want = item.polygon.distance(point) <= MAP_RADIUS
                assert near_map_item(fresh, x, y, point) == want
                assert near_map_item(item, x, y, point) == want


def _frames_reference(rmap, vehicles, pedestrians, t_list):
    """Boxes and velocities per agent as the per-vehicle column_stack code built them."""
    f = len(t_list)
    boxes, vels = [], []
    for veh in vehicles[1:]:
        p, sp, _, _ = _vehicle_states(veh, t_list)
        boxes.append(np.column_stack([p, np.full(f, veh.length), np.full(f, veh.width)]))
        vels.append(np.column_stack([sp * np.cos(p[:, 2]), sp * np.sin(p[:, 2])]))
    for ped in pedestrians:
        st = np.array([ped.state(t) for t in t_list])
        boxes.append(np.column_stack([st[:, :3], np.full(f, ped.length), np.full(f, ped.width)]))
        vels.append(st[:, 3:5])
    for obj in rmap.static_objects:
        boxes.append(np.tile(np.array([*obj.pose, obj.length, obj.width]), (f, 1)))
        vels.append(np.zeros((f, 2)))
    if not boxes:
        return np.zeros((f, 0, 5)), np.zeros((f, 0, 2))
    return np.stack(boxes, axis=1), np.stack(vels, axis=1)


@pytest.mark.parametrize(("split", "index"), [("navtest", 1), ("navtest", 4), ("navsafe", 0)])
def test_frames_agent_arrays_match_the_per_vehicle_reference(split: str, index: int) -> None:
    world, _ = _rngs(split, 0, index)
    ep = build_episode(split, world, profile("smoke"))
    sim = run_episode(ep, world, until=4.0)
    times = 0.5 * np.arange(-3, 9)
    frames = extract_frames(ep.map, sim.vehicles, ep.pedestrians, times)
    boxes, vels = _frames_reference(ep.map, sim.vehicles, ep.pedestrians, times.tolist())
    assert _same(frames.boxes, boxes)
    assert _same(frames.velocities, vels)


def _lateral_offset_reference(lat0, lat_t0, lat_dur, t):
    """lateral_offset without drift before its finished-manoeuvre shortcut."""
    from superad_scenes.traffic import smoothstep5, smoothstep5_rate

    u = (t - lat_t0) / lat_dur
    return lat0 * (1.0 - smoothstep5(u)), -lat0 * smoothstep5_rate(u) / lat_dur


def test_lateral_offset_shortcut_matches_the_formula() -> None:
    """lateral_offset's shortcut for a finished manoeuvre (no drift) gives the general formula's bits."""
    import itertools

    from superad_scenes.traffic import lateral_offset

    offsets = [0.0, -0.0, 1.3, -2.7, 1e-300, -5e-324, 3.5]
    for lat0, lat_t0, lat_dur, t in itertools.product(
        offsets, [-1e9, -3.0, 0.0, 1.5], [1.0, 3.0, 4.5, 0.7], [-1.5, 0.0, 0.5, 1.5, 3.0, 4.5, 7.0, 2.2]
    ):
        ref = _lateral_offset_reference(lat0, lat_t0, lat_dur, t)
        assert _same(lateral_offset(lat0, lat_t0, lat_dur, None, t), ref)


@pytest.mark.parametrize("seed", range(4))
def test_project_many_rows_are_the_per_path_projections(seed: int) -> None:
    """build_index's batched ring projection: each row is ``paths[l].project`` bit for bit (paths of
    different lengths, points on vertices, and a point collinear with an axis-aligned path beyond its end,
    whose offset is a signed zero)."""
    from superad_scenes.geometry import project_many

    rng = np.random.default_rng(seed)
    for _ in range(60):
        paths = [FastPath(_polyline(rng, int(rng.integers(2, 40)))) for _ in range(int(rng.integers(1, 12)))]
        paths.append(FastPath(np.stack([np.linspace(0.0, 30.0, 7), np.full(7, 2.0)], axis=1)))
        xy = rng.uniform(-25, 25, (int(rng.integers(2, 9)), 2))
        xy[0] = paths[0].points[int(rng.integers(len(paths[0].points)))]
        xy[1] = (40.0, 2.0)
        s, lat = project_many(paths, xy)
        for row, path in enumerate(paths):
            ref_s, ref_lat = path.project(xy)
            assert _same(s[row], ref_s) and _same(lat[row], ref_lat)
