"""The optimised kernels of superad_scenes equal their original formulations bit for bit.

Each reference below is the implementation the package had before the performance work (one point, edge
or object at a time, numpy reductions over a trailing axis of 2). Random inputs exercise far more cases
than the golden scenes in test_golden_bytes.py; both must hold for caches to stay valid.
"""

from __future__ import annotations

import bisect
import math

import numpy as np
import pytest

from superad_scenes.geometry import FastPath, project_onto, to_local
from superad_scenes.render import TextureGrid, _clip_near, _fixed_point, _local_many, _object_corners
from superad_scenes.traffic import _inside


def _same(a: np.ndarray, b: np.ndarray) -> bool:
    a, b = np.asarray(a), np.asarray(b)
    return a.shape == b.shape and a.dtype == b.dtype and a.tobytes() == b.tobytes()


def ref_project_onto(points, s_at, xy):
    xy = np.atleast_2d(np.asarray(xy, dtype=np.float64))
    a = points[:-1]
    d = points[1:] - a
    seg_len2 = np.maximum((d**2).sum(1), 1e-12)
    rel = xy[:, None, :] - a[None]
    t = np.clip((rel * d[None]).sum(-1) / seg_len2, 0.0, 1.0)
    foot = a[None] + t[..., None] * d[None]
    dist2 = ((xy[:, None, :] - foot) ** 2).sum(-1)
    k = np.argmin(dist2, axis=1)
    idx = np.arange(len(xy))
    s = s_at[k] + t[idx, k] * np.sqrt(seg_len2[k])
    cross = d[k, 0] * rel[idx, k, 1] - d[k, 1] * rel[idx, k, 0]
    return s, np.sign(cross) * np.sqrt(dist2[idx, k])


def ref_inside(ring, xs, ys):
    inside = np.zeros(xs.shape, dtype=bool)
    x0, y0 = ring[:, 0], ring[:, 1]
    x1, y1 = np.roll(x0, -1), np.roll(y0, -1)
    for a, b, c, d in zip(x0, y0, x1, y1):
        cond = (b > ys) != (d > ys)
        with np.errstate(divide="ignore", invalid="ignore"):
            xint = a + (ys - b) * (c - a) / (d - b)
        inside ^= cond & (xs < xint)
    return inside


def ref_speed_cap(path: FastPath, s, v, a_lat=2.0, b=1.5):
    kappa = np.abs(np.gradient(path.vertex_heading, path.s))
    if kappa.max() < a_lat / 40.0**2:
        return math.inf
    lo = max(bisect.bisect_left(path._s, s) - 1, 0)
    hi = bisect.bisect_right(path._s, s + 3.0 * v + 15.0) + 1
    k = kappa[lo:hi]
    if not len(k):
        return math.inf
    d = np.maximum(path.s[lo:hi] - s, 0.0)
    return float(np.sqrt(a_lat / np.maximum(k, 1e-6) + 2.0 * b * d).min())


def ref_corners(p, pose, length, width, height):
    c, s = math.cos(p[2] - pose[2]), math.sin(p[2] - pose[2])
    centre = to_local(np.asarray(p[:2]), pose)
    lon = np.array([1, 1, -1, -1]) * length / 2
    lat = np.array([1, -1, -1, 1]) * width / 2
    xy = np.stack([centre[0] + c * lon - s * lat, centre[1] + s * lon + c * lat], 1)
    return np.concatenate([np.column_stack([xy, np.zeros(4)]), np.column_stack([xy, np.full(4, height)])])


def ref_clip_near(poly, near=0.2):
    out = []
    n = len(poly)
    for i in range(n):
        a, b = poly[i], poly[(i + 1) % n]
        ina, inb = a[2] >= near, b[2] >= near
        if ina:
            out.append(a)
        if ina != inb:
            out.append(a + (near - a[2]) / (b[2] - a[2]) * (b - a))
    return np.array(out)


def _curvy_polyline(rng: np.random.Generator, n: int) -> np.ndarray:
    heading = np.cumsum(rng.normal(0, 0.15, n))
    step = rng.uniform(0.3, 3.0, n)
    return np.cumsum(np.stack([step * np.cos(heading), step * np.sin(heading)], 1), axis=0) * 3.0


@pytest.mark.parametrize("seed", range(6))
def test_project_onto_matches_reference(seed: int) -> None:
    rng = np.random.default_rng(seed)
    path = FastPath(_curvy_polyline(rng, 40))
    xy = rng.uniform(path.points.min(0) - 20, path.points.max(0) + 20, (57, 2))
    xy[:5] = path.points[rng.integers(0, len(path.points), 5)]  # exactly on vertices
    got, want = project_onto(path.points, path.s, xy), ref_project_onto(path.points, path.s, xy)
    assert _same(got[0], want[0]) and _same(got[1], want[1])


@pytest.mark.parametrize("seed", range(6))
def test_point_in_polygon_matches_reference(seed: int) -> None:
    rng = np.random.default_rng(seed)
    ang = np.sort(rng.uniform(0, 2 * np.pi, 11))
    ring = np.stack([np.cos(ang), np.sin(ang)], 1) * rng.uniform(2, 6, (11, 1)) + rng.uniform(-3, 3, 2)
    pts = rng.uniform(-9, 9, (300, 2))
    pts[:11] = ring  # on vertices: the half-open rule decides, identically in both
    got = _inside(ring, pts[:, 0], pts[:, 1])
    assert _same(got, ref_inside(ring, pts[:, 0], pts[:, 1]))
    assert 0 < got.sum() < len(got)


@pytest.mark.parametrize("seed", range(4))
def test_speed_cap_matches_reference(seed: int) -> None:
    rng = np.random.default_rng(seed)
    path = FastPath(_curvy_polyline(rng, 60))
    for s, v in zip(rng.uniform(-5, path.length + 5, 40), rng.uniform(0, 20, 40)):
        got, want = path.speed_cap(float(s), float(v)), ref_speed_cap(path, float(s), float(v))
        assert got == want and math.copysign(1, got) == math.copysign(1, want)


def test_batched_transforms_match_per_polyline_calls() -> None:
    rng = np.random.default_rng(3)
    pose = np.array([12.3, -40.1, 0.7])
    grid = TextureGrid(-6.0, -88.0, 0.25, 380, 704)
    lines = [rng.uniform(-100, 100, (int(n), 2)) for n in rng.integers(2, 30, 25)]
    for got, ring in zip(_local_many(lines, pose), lines):
        assert _same(got, to_local(ring, pose))
    for got, line in zip(_fixed_point(grid, lines), lines):
        assert _same(got, np.round(grid.to_cv(line) * 8).astype(np.int32))


def test_object_corners_match_per_object_reference() -> None:
    rng = np.random.default_rng(4)
    pose = np.array([5.0, 3.0, -2.1])
    boxes = rng.uniform(-120, 120, (40, 5))
    boxes[:, 2] = rng.uniform(-np.pi, np.pi, 40)
    objects = [(f"t{i}", "vehicle", b[:3], b[3] % 6, b[4] % 3, 1.5 + i * 0.01) for i, b in enumerate(boxes)]
    kept, corners, dists = _object_corners(objects, pose, 90.0)
    expect = [o for o in objects if np.hypot(*to_local(np.asarray(o[2][:2]), pose)) <= 90.0]
    assert [o[0] for o in kept] == [o[0] for o in expect] and 0 < len(kept) < len(objects)
    for o, c in zip(kept, corners):
        assert _same(c, ref_corners(o[2], pose, o[3], o[4], o[5]))


def test_near_clip_fast_path_matches_reference() -> None:
    rng = np.random.default_rng(5)
    for _ in range(50):
        quad = rng.uniform(-3, 3, (4, 3)) + np.array([0, 0, rng.choice([0.0, 3.0])])
        assert _same(_clip_near(quad), ref_clip_near(quad))


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_scalar_light_status_matches_array_status(seed: int) -> None:
    from superad_scenes.roadmap import TrafficLight

    rng = np.random.default_rng(seed)
    for _ in range(20):
        green, yellow = float(rng.uniform(5, 15)), 4.0
        light = TrafficLight(
            "c", float(rng.uniform(0, 60)), green, yellow, green + yellow + float(rng.uniform(1, 20))
        )
        # Steps of the simulation (multiples of 0.5 s, rounded as it rounds them) and arbitrary floats,
        # including the exact phase boundaries.
        ts = np.concatenate([np.round(np.arange(-3.0, 12.0, 0.5), 6), rng.uniform(-100, 100, 200)])
        ts = np.concatenate([ts, [light.green - light.offset, light.cycle - light.offset, -light.offset]])
        assert [light.status1(float(t)) for t in ts] == [int(light.status(float(t))) for t in ts]


def ref_offset_polyline(points, offset):
    from superad_scenes.geometry import vertex_headings

    h = vertex_headings(points)
    normal = np.stack([-np.sin(h), np.cos(h)], axis=1)
    return points + normal * np.broadcast_to(np.asarray(offset, dtype=np.float64), h.shape)[:, None]


def ref_bezier(p0, h0, p1, h1, n=16):
    from superad_scenes.geometry import wrap_angle

    d = np.linalg.norm(p1 - p0)
    turn = abs(float(wrap_angle(h1 - h0)))
    k = d * (0.35 if turn < 0.3 else 0.5)
    c0 = p0 + k * np.array([np.cos(h0), np.sin(h0)])
    c1 = p1 - k * np.array([np.cos(h1), np.sin(h1)])
    t = np.linspace(0.0, 1.0, n)[:, None]
    return (1 - t) ** 3 * p0 + 3 * (1 - t) ** 2 * t * c0 + 3 * (1 - t) * t**2 * c1 + t**3 * p1


def test_offset_polyline_with_shared_normals_and_constant_offsets_matches_reference() -> None:
    from superad_scenes.geometry import offset_polyline, vertex_normals

    rng = np.random.default_rng(11)
    for _ in range(200):
        pts = np.cumsum(rng.normal(size=(int(rng.integers(2, 40)), 2)) * rng.uniform(0.1, 20.0), axis=0)
        normals = vertex_normals(pts)
        for off in (float(rng.normal() * 5), np.float32(rng.normal()), int(rng.integers(-3, 4)),
                    rng.normal(size=len(pts)) * 3):  # fmt: skip
            ref = ref_offset_polyline(pts, off)
            assert _same(offset_polyline(pts, off), ref)
            assert _same(offset_polyline(pts, off, normals), ref)


def test_junction_bezier_from_cached_weights_matches_reference() -> None:
    from superad_scenes.network import _bezier

    rng = np.random.default_rng(12)
    for _ in range(300):
        p0, p1 = rng.uniform(-60, 60, 2), rng.uniform(-60, 60, 2)
        h0, h1 = rng.uniform(-4, 4, 2)
        n = int(rng.choice([2, 5, 16]))
        assert _same(_bezier(p0, h0, p1, h1, n), ref_bezier(p0, h0, p1, h1, n))


def test_arc_lengths_and_path_tables_match_the_norm_formulation() -> None:
    """arc_lengths and Path's arc lengths / segment headings (np.linalg.norm written out as one sqrt of
    x * x + y * y) equal the norm-based originals, with and without repeated vertices to drop."""
    from superad_scenes.geometry import Path, arc_lengths

    rng = np.random.default_rng(13)
    for _ in range(300):
        pts = np.cumsum(rng.normal(size=(int(rng.integers(2, 50)), 2)) * rng.uniform(1e-3, 30.0), axis=0)
        if rng.random() < 0.4:  # repeated and near-repeated vertices, which Path drops
            k = int(rng.integers(1, len(pts)))
            pts = np.insert(pts, k, pts[k - 1] + rng.choice([0.0, 1e-8]), axis=0)
        ref_s = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(pts, axis=0), axis=1))])
        assert _same(arc_lengths(pts), ref_s)
        assert _same(arc_lengths(pts.astype(np.float32)), np.concatenate(
            [[0.0], np.cumsum(np.linalg.norm(np.diff(pts.astype(np.float32), axis=0), axis=1))]))  # fmt: skip
        keep = np.concatenate([[True], np.linalg.norm(np.diff(pts, axis=0), axis=1) > 1e-6])
        kept = pts[keep]
        if len(kept) < 2:
            continue
        path = Path(pts)
        d = np.diff(kept, axis=0)
        assert _same(path.points, kept)
        assert _same(path.s, np.concatenate([[0.0], np.cumsum(np.linalg.norm(d, axis=1))]))
        assert _same(path.seg_heading, np.arctan2(d[:, 1], d[:, 0]))
