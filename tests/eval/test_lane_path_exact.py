"""The float fast paths of reactive traffic equal the numpy forms they replace, bit for bit, on random
paths and boxes: `LanePath.pose_at` vs np.interp + wrap_angle, `to_go` / `between` vs the vertex
selection written with np.flatnonzero, and the agents' box polygon vs `geometry.box_corners`."""

from __future__ import annotations

import numpy as np
import shapely

from superad_eval.geometry import box_corners, wrap_angle
from superad_eval.idm_traffic import _box_polygon
from superad_eval.lane_paths import LanePath


def _random_path(rng: np.random.Generator) -> LanePath:
    k = int(rng.integers(2, 30))
    pts = np.cumsum(rng.normal(0.0, 3.0, (k, 2)), axis=0) + rng.uniform(-500, 500, 2)
    return LanePath(pts, rng.uniform(-4.0, 4.0, k), drop_last=bool(rng.integers(2)))


def _queries(path: LanePath, rng: np.random.Generator) -> list[float]:
    """Inside the path, on its vertices and at both ends (where np.interp takes its special branches)."""
    return [*rng.uniform(0.0, path.end, 12).tolist(), *path.s.tolist(), 0.0, path.end]


def test_pose_at_equals_np_interp_and_wrap_angle() -> None:
    rng = np.random.default_rng(0)
    for _ in range(300):
        path = _random_path(rng)
        for q in _queries(path, rng):
            want = np.array(
                [
                    np.interp(q, path.s, path.points[:, 0]),
                    np.interp(q, path.s, path.points[:, 1]),
                    wrap_angle(np.interp(q, path.s, path.headings)),
                ]
            )
            assert np.array_equal(np.array(path.pose_at(q)), want), (q, path.s)


def test_to_go_and_between_equal_the_flatnonzero_forms() -> None:
    rng = np.random.default_rng(1)
    for _ in range(300):
        path = _random_path(rng)
        qs = _queries(path, rng)
        for q in qs:
            after = np.flatnonzero(path.s > q)
            pts, hds = path.to_go(q)
            if len(after) == 0:
                want_p, want_h = path.points[-2:], path.headings[-2:]
            else:
                p0 = np.array(path.pose_at(q))
                want_p = np.concatenate([p0[None, :2], path.points[after[0] :]])
                want_h = np.concatenate([[p0[2]], path.headings[after[0] :]])
            assert np.array_equal(pts, want_p) and np.array_equal(hds, want_h)
        for a, b in zip(qs, rng.permutation(qs)):
            a, b = min(a, b), max(a, b)
            front, tail = np.flatnonzero(path.s > a), np.flatnonzero(path.s < b)
            if len(front) == 0:
                want = path.points[-2:]
            elif len(tail) == 0:
                want = path.points[:2]
            else:
                ends = np.array([path.pose_at(a)[:2], path.pose_at(b)[:2]])
                want = np.concatenate([ends[:1], path.points[front[0] : tail[-1] + 1], ends[1:]])
            assert np.array_equal(path.between(a, b), want)


def test_box_polygon_has_box_corners_coordinates() -> None:
    rng = np.random.default_rng(2)
    for _ in range(2000):
        x, y = rng.uniform(-1000.0, 1000.0, 2)
        h = rng.uniform(-7.0, 7.0)
        length, width = rng.uniform(0.5, 20.0, 2)
        want = box_corners(np.float64(x), np.float64(y), np.float64(h), length / 2.0, width / 2.0)
        got = shapely.get_coordinates(_box_polygon(float(x), float(y), float(h), float(length), float(width)))
        assert np.array_equal(got[:4], want) and np.array_equal(got[4], want[0])
