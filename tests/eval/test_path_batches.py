"""The batched PDM-Closed path builders equal the per-path code they replace, bit for bit."""

from __future__ import annotations

import numpy as np
import pytest

from superad_eval.pdm_navsim import VertexPath, substrings_batch, vertex_headings, vertex_paths_batch
from superad_eval.polyline import (
    Polyline,
    offset_polylines_batch,
    padded_points,
    polylines_batch,
    project_and_distance_many,
)

LATERALS = (-1.0, 1.0)


def _centerlines(rng: np.random.Generator) -> list[np.ndarray]:
    """Straight two-point lines, sampled arcs, a kink, a zig-zag, a heading that wraps past pi, and a line
    with a repeated vertex (the per-path fallback)."""
    t = np.linspace(0.0, 1.0, 30)
    out = [np.array([[0.0, 0.0], [60.0, 0.0]]) + rng.normal(size=2) for _ in range(3)]
    out += [np.stack([25.0 * np.sin(a * t), 25.0 * (1 - np.cos(a * t))], axis=1) for a in (0.7, 2.0, 4.0)]
    out.append(np.array([[0.0, 0.0], [15.0, 0.0], [18.0, 9.0]]))
    out.append(np.stack([np.arange(12) * 1.5, 0.4 * (np.arange(12) % 2)], axis=1))
    out.append(np.array([[0.0, 0.0], [-10.0, 0.1], [-20.0, -0.1], [-30.0, 0.2]]))  # heading near +-pi
    out.append(np.array([[0.0, 0.0], [5.0, 0.0], [5.0, 0.0], [9.0, 3.0]]))
    return [c + rng.uniform(-300.0, 300.0, 2) for c in out]


def _same(a: np.ndarray, b: np.ndarray) -> None:
    a, b = np.asarray(a), np.asarray(b)
    assert a.shape == b.shape and a.dtype == b.dtype and a.tobytes() == b.tobytes()


@pytest.mark.parametrize("seed", [0, 1])
def test_vertex_paths_batch_equals_per_path_construction(seed: int) -> None:
    lines = _centerlines(np.random.default_rng(seed))
    got = vertex_paths_batch(lines, LATERALS)
    for c, paths in zip(lines, got):
        centre = VertexPath(c, vertex_headings(c))
        want = [centre] + [centre.offset(lat) for lat in LATERALS]
        assert len(paths) == len(want)
        for p, w in zip(paths, want):
            for name in ("points", "headings", "s"):
                _same(getattr(p, name), getattr(w, name))
            assert p.length == w.length
            for name in ("points", "seg_len", "seg_heading", "s", "_seg_start", "_seg_vec", "_seg_len_sq"):
                _same(getattr(p.line, name), getattr(w.line, name))


def test_polylines_batch_equals_polyline() -> None:
    lines = _centerlines(np.random.default_rng(2))[:-1]  # distinct vertices only
    pts, counts = padded_points(lines)
    for line, w in zip(polylines_batch(pts, counts), [Polyline(c) for c in lines]):
        for name in ("points", "seg_len", "seg_heading", "s", "_seg_start", "_seg_vec", "_seg_len_sq"):
            _same(getattr(line, name), getattr(w, name))


@pytest.mark.parametrize("seed", [3, 4])
def test_substrings_batch_equals_substring(seed: int) -> None:
    rng = np.random.default_rng(seed)
    paths = [p for ps in vertex_paths_batch(_centerlines(rng), LATERALS) for p in ps]
    # Windows inside, across the ends, before the start, past the end, narrower than a segment, on vertices.
    cases = []
    for p in paths:
        cases += [(p, a, a + w) for a, w in rng.uniform([-20.0, 0.0], [p.length + 5.0, 60.0], (6, 2))]
        cases += [(p, float(p.s[1]), float(p.s[-1])), (p, -5.0, -1.0), (p, p.length + 1.0, p.length + 9.0)]
    got = substrings_batch(
        [c[0] for c in cases], np.array([c[1] for c in cases]), np.array([c[2] for c in cases])
    )
    for (p, a, b), sub in zip(cases, got):
        _same(sub, p.substring(a, b))


@pytest.mark.parametrize("seed", [5, 6])
def test_offset_polylines_batch_equals_polyline_offset(seed: int) -> None:
    lines = _centerlines(np.random.default_rng(seed))
    laterals = (0.0, -1.0, 1.0)
    for c, got in zip(lines, offset_polylines_batch(lines, laterals)):
        want = [Polyline(c).offset(lat) for lat in laterals]
        for line, w in zip(got, want):
            for name in ("points", "seg_len", "seg_heading", "s", "_seg_start", "_seg_vec", "_seg_len_sq"):
                _same(getattr(line, name), getattr(w, name))


@pytest.mark.parametrize("seed", [0, 1])
def test_project_and_distance_many_equals_project_and_distance(seed: int) -> None:
    """Points near every line (and on its vertices, equally near two segments: the first wins), a NaN
    point, and lines of different segment counts in one call."""
    rng = np.random.default_rng(seed)
    lines = [Polyline(c) for c in _centerlines(rng)]
    points = []
    for ln in lines:
        s = rng.uniform(-5.0, ln.length + 5.0, 200)
        xy = ln.interpolate(s)[:, :2] + rng.normal(scale=3.0, size=(200, 2))
        points.append(np.concatenate([xy, ln.points, ln.points + [0.0, 1.0], [[np.nan, 0.0]]]))
    points[2] = points[2][:5]  # fewer points than the others
    got = project_and_distance_many(lines, points)
    for ln, xy, (s, d) in zip(lines, points, got):
        with np.errstate(invalid="ignore"):
            _same(s, ln.project(xy))
            _same(d, ln.distance(xy))
