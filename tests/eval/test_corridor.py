"""`corridor.classify_boxes` never contradicts shapely's intersects against the buffered path, and decides
most pairs (so the shapely calls it saves are real)."""

from __future__ import annotations

import numpy as np
import pytest
import shapely

from superad_eval.corridor import (
    HIT,
    MISS,
    UNDECIDED,
    beyond_reach,
    classify_boxes,
    classify_by_centre_distance,
)
from superad_eval.geometry import box_corners
from superad_eval.polyline import Polyline, project_and_distance_many

HALF_WIDTH = 1.1485


def _lines(rng: np.random.Generator) -> list[np.ndarray]:
    """A straight two-point path, a sampled arc, a sharp kink, a zig-zag with short segments, an S-bend."""
    t = np.linspace(0.0, 1.0, 40)
    arc = np.stack([30.0 * np.sin(1.2 * t), 30.0 * (1 - np.cos(1.2 * t))], axis=1)
    s_bend = np.stack([60.0 * t, 4.0 * np.sin(6.0 * t)], axis=1)
    zig = np.stack([np.arange(12) * 1.5, 0.4 * (np.arange(12) % 2)], axis=1)
    return [
        np.array([[0.0, 0.0], [40.0, 0.0]]) + rng.normal(size=2),
        arc,
        np.array([[0.0, 0.0], [15.0, 0.0], [18.0, 9.0]]),
        zig,
        s_bend,
    ]


def _boxes_near(rng: np.random.Generator, lines: list[np.ndarray], cap: str, grouped: bool = False):
    """6000 random boxes near `lines` and shapely's verdict on each against its line's corridor.

    Box centres are a random vertex of their line plus up to 6 m of noise; sizes run from pedestrians to
    trucks. `grouped` sorts the boxes by line. Returns (line_of (n,), centres (n, 2), half_length (n,),
    half_width (n,), corners (n, 4, 2), intersects (n,) bool)."""
    corridors = shapely.buffer(
        np.array([shapely.linestrings(ln) for ln in lines], dtype=object), HALF_WIDTH, cap_style=cap
    )
    n = 6000
    line_of = rng.integers(0, len(lines), n)
    if grouped:
        line_of = np.sort(line_of)
    base = np.array([lines[g][rng.integers(0, len(lines[g]))] for g in line_of])
    xy = base + rng.uniform(-6.0, 6.0, (n, 2))
    heading = rng.uniform(-np.pi, np.pi, n)
    half_length, half_width = rng.uniform(0.2, 3.0, n), rng.uniform(0.2, 1.3, n)
    corners = box_corners(xy[:, 0], xy[:, 1], heading, half_length, half_width)
    want = shapely.intersects(corridors[line_of], shapely.polygons(corners))
    return line_of, xy, half_length, half_width, corners, want


@pytest.mark.parametrize("seed,cap", [(0, "square"), (1, "square"), (2, "round")])
def test_decided_pairs_agree_with_shapely(seed: int, cap: str) -> None:
    rng = np.random.default_rng(seed)
    lines = _lines(rng)
    line_of, _, _, _, corners, want = _boxes_near(rng, lines, cap)
    got = classify_boxes(lines, HALF_WIDTH, line_of, corners)
    assert not np.any((got == HIT) & ~want)
    assert not np.any((got == MISS) & want)
    assert np.mean(got != UNDECIDED) > 0.8
    assert np.any(got == HIT) and np.any(got == MISS)


def test_boxes_grazing_the_corridor_edge_are_left_to_shapely() -> None:
    line = np.array([[0.0, 0.0], [50.0, 0.0]])
    # Boxes whose near edge lies 1e-7 m inside and outside the corridor's side, and past its square cap.
    ys = HALF_WIDTH + 1.0 + np.array([-1e-7, 1e-7])
    corners = box_corners(
        np.array([20.0, 20.0, 50.0 + HALF_WIDTH + 1.0 + 1e-7]),
        np.array([ys[0], ys[1], 0.0]),
        np.zeros(3),
        np.full(3, 1.0),
        np.full(3, 1.0),
    )
    got = classify_boxes([line], HALF_WIDTH, np.zeros(3, dtype=np.int64), corners)
    np.testing.assert_array_equal(got, [UNDECIDED, UNDECIDED, UNDECIDED])


def test_degenerate_lines_are_left_undecided() -> None:
    line = np.array([[0.0, 0.0], [0.0, 0.0], [5.0, 0.0]])
    corners = box_corners(np.array([2.0]), np.array([0.0]), np.zeros(1), np.ones(1), np.ones(1))
    assert classify_boxes([line], HALF_WIDTH, np.zeros(1, dtype=np.int64), corners)[0] == UNDECIDED


@pytest.mark.parametrize("seed,cap", [(3, "square"), (4, "round")])
def test_centre_distance_verdicts_agree_with_shapely(seed: int, cap: str) -> None:
    rng = np.random.default_rng(seed)
    lines = _lines(rng)
    line_of, xy, half_length, half_width, _, want = _boxes_near(rng, lines, cap, grouped=True)
    polylines = [Polyline(ln) for ln in lines]
    dist = np.concatenate(
        [d for _, d in project_and_distance_many(polylines, [xy[line_of == g] for g in range(len(lines))])]
    )
    radius = np.hypot(half_length, half_width)
    got = classify_by_centre_distance(dist, radius, HALF_WIDTH, square_caps=cap == "square")
    assert not np.any((got == HIT) & ~want)
    assert not np.any((got == MISS) & want)
    assert np.mean(got != UNDECIDED) > 0.5
    assert np.any(got == HIT) and np.any(got == MISS)


@pytest.mark.parametrize("square_caps", [False, True])
def test_objects_beyond_reach_are_missed_in_every_frame(square_caps: bool) -> None:
    rng = np.random.default_rng(5)
    lines = _lines(rng)
    # 400 objects per line on straight tracks of 21 frames, some ending next to the line, some never near.
    n, t = 400, 21
    start = rng.uniform(-40.0, 100.0, (n, 2))
    velocity = rng.uniform(-8.0, 8.0, (n, 2)) * (rng.uniform(size=(n, 1)) < 0.7)  # 30 % at rest
    centres = start[None] + velocity[None] * np.linspace(0.0, 2.0, t)[:, None, None]  # (T, N, 2)
    radius = rng.uniform(0.3, 3.5, n)
    centres[:, 0] = np.nan  # a non-finite object is never dropped
    flagged = missed = 0
    for ln in lines:
        lo, hi = centres.min(axis=0), centres.max(axis=0)
        far = beyond_reach(ln.min(axis=0), ln.max(axis=0), lo, hi, radius, HALF_WIDTH, square_caps)
        assert not far[0]
        ((_, dist),) = project_and_distance_many([Polyline(ln)], [centres[:, far].reshape(-1, 2)])
        verdict = classify_by_centre_distance(dist, np.tile(radius[far], t), HALF_WIDTH, square_caps)
        assert np.all(verdict == MISS)
        # Not vacuous: most objects that miss the corridor in every frame are dropped without a distance.
        ((_, d_all),) = project_and_distance_many([Polyline(ln)], [centres[:, 1:].reshape(-1, 2)])
        v_all = classify_by_centre_distance(d_all, np.tile(radius[1:], t), HALF_WIDTH, square_caps)
        missed += int((v_all.reshape(t, n - 1) == MISS).all(axis=0).sum())
        flagged += int(far.sum())
    assert flagged > 0.5 * missed > 0
