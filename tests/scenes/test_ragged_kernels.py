"""The batched polyline kernels (superad_scenes.ragged, the renderer's dashes and joints) equal the
per-polyline numpy calls they replace, bit for bit.

References are the per-polyline functions themselves (``geometry.arc_lengths``, ``resample_step``,
``np.gradient``, the renderer's former one-line ``_dashes``), on random polylines with repeated points
(zero-length segments), single points, zero-length lines, long and short ones, and points on a grid.
"""

from __future__ import annotations

import numpy as np
import pytest

from superad_scenes import profile
from superad_scenes.geometry import arc_lengths, resample_step
from superad_scenes.ragged import arc_lengths_many, offsets, resample_step_many
from superad_scenes.render import _dashes, _gradient_rows, rig_lookup


def _polylines(rng: np.random.Generator, count: int) -> list[np.ndarray]:
    out = []
    for _ in range(count):
        kind = rng.integers(0, 6)
        if kind == 0:  # a single point, or one point repeated: zero length
            out.append(np.repeat(rng.uniform(-100, 100, (1, 2)), int(rng.integers(1, 4)), axis=0))
            continue
        n = int(rng.integers(2, 60))
        pts = np.cumsum(rng.normal(0, rng.uniform(0.01, 8.0), (n, 2)), axis=0) + rng.uniform(-500, 500, 2)
        if kind == 1:  # repeated vertices
            pts = np.repeat(pts, rng.integers(1, 3, len(pts)), axis=0)
        if kind == 2:  # on a grid: samples that land on knots
            pts = np.round(pts)
        out.append(pts)
    return out


@pytest.mark.parametrize("seed", range(6))
def test_arc_lengths_many_matches_arc_lengths(seed: int) -> None:
    lines = _polylines(np.random.default_rng(seed), 60)
    bounds = offsets(lines)
    got = arc_lengths_many(np.concatenate(lines), bounds)
    for i, line in enumerate(lines):
        assert got[bounds[i] : bounds[i + 1]].tobytes() == arc_lengths(line).tobytes()


@pytest.mark.parametrize("step", [0.5, 1.5, 3.0, 40.0])
def test_resample_step_many_matches_resample_step(step: float) -> None:
    lines = _polylines(np.random.default_rng(int(step * 10)), 80)
    flat, bounds = resample_step_many(lines, step)
    for i, line in enumerate(lines):
        assert flat[bounds[i] : bounds[i + 1]].tobytes() == resample_step(line, step).tobytes()


def test_gradient_rows_matches_np_gradient() -> None:
    lines = [line for line in _polylines(np.random.default_rng(3), 60) if len(line) >= 2]
    bounds = offsets(lines)
    got = _gradient_rows(np.concatenate(lines), bounds)
    for i, line in enumerate(lines):
        assert got[bounds[i] : bounds[i + 1]].tobytes() == np.gradient(line, axis=0).tobytes()


def _ref_dashes(line: np.ndarray, dash: float, grid) -> list[np.ndarray]:
    """The renderer's dashes of one line as it cut them before they were batched."""
    pts = resample_step(line, 0.5)
    s = np.arange(len(pts)) * (arc_lengths(pts)[-1] / max(len(pts) - 1, 1))
    on = (s % (2 * dash)) < dash
    edges = np.flatnonzero(np.diff(np.concatenate([[0], on.astype(np.int8), [0]])))
    fixed = np.round(grid.to_cv(pts) * 8).astype(np.int32)
    return [fixed[a:b] for a, b in zip(edges[::2].tolist(), edges[1::2].tolist()) if b - a >= 2]


@pytest.mark.parametrize("dash", [0.4, 3.0])
def test_batched_dashes_match_per_line_dashes(dash: float) -> None:
    grid = rig_lookup(profile("smoke")).grid
    lines = _polylines(np.random.default_rng(11), 50)
    got = _dashes(lines, dash, grid)
    ref = [d for line in lines for d in _ref_dashes(line, dash, grid)]
    assert len(got) == len(ref)
    assert all(a.tobytes() == b.tobytes() for a, b in zip(got, ref))
