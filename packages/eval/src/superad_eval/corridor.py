"""Which boxes meet a path corridor, decided without shapely wherever the answer is certain.

PDM-Closed's leader search tests forecast boxes against each path's corridor: the path (NAVSIM mode: its
substring) buffered by the ego half width (`shapely.buffer`, square caps in NAVSIM mode, round in spec).
Building a shapely polygon for every box cost more than the rest of the rollout preparation, so
`classify_boxes` first settles each (corridor, box) pair with separating-axis tests against rectangles
that bound the corridor:

- outside: the corridor lies within the union, over its segments, of the segment rectangles
  `OUTER_FRACTION` x half width wide and lengthened by as much at both ends (that covers the round
  joins, square or round caps, and GEOS's simplification of inside corners, which moves the buffer out
  by at most 1 % of the distance) — a box separated from every one of them by more than `MARGIN` does
  not meet it;
- inside: the corridor contains every point within `INNER_FRACTION` x half width of the polyline (GEOS
  simplifies buffer input by 1 % of the distance, and approximates round joins by chords) — a box that
  overlaps one such thin segment rectangle by more than `MARGIN` on every axis meets it (convex shapes
  overlapping on every edge normal intersect).

Only the pairs in neither case (within `MARGIN` of a boundary, or partly over a join) are left for
shapely, so the answer is shapely's for every pair; `tests/eval/test_corridor.py` checks the two bounds
against shapely on boxes placed around curved, kinked and straight corridors, square and round caps.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

#: Distance (m) a box must clear a bounding rectangle by for the answer to count as certain; far above the
#: rounding of coordinates and of GEOS's buffer vertices.
MARGIN = 1e-5
#: The outer rectangles' half width and end extension as a fraction of the corridor's half width.
OUTER_FRACTION = 1.05
#: The inner rectangles' half width as a fraction of the corridor's (GEOS's input simplification removes
#: at most 1 %, join chords stay within cos(pi / 32) of the radius).
INNER_FRACTION = 0.95
#: (pairs x segments) per chunk: each temporary 64 KB, so they stay in cache and are reused by the
#: allocator (chunks of 1 << 16 spent more time on fresh pages than on the arithmetic).
_CHUNK = 1 << 13

HIT, MISS, UNDECIDED = 1, 0, -1


def _outer_reach(half_width: float, square_caps: bool) -> float:
    """How far (m) from its line a corridor point can lie: `OUTER_FRACTION` x half width, x sqrt(2) at
    square caps' corners (the MISS bound of `classify_by_centre_distance` and `beyond_reach`)."""
    return OUTER_FRACTION * half_width * (np.sqrt(2.0) if square_caps else 1.0)


def classify_by_centre_distance(
    dist: np.ndarray, radius: np.ndarray, half_width: float, square_caps: bool
) -> np.ndarray:
    """int8 (P,): HIT, MISS or UNDECIDED for a box whose centre lies `dist` (P,) m from the corridor's line
    (the whole line, not a substring) and whose corners lie within `radius` (P,) of that centre.

    A cheaper first pass than `classify_boxes`, by the same bounds: the corridor contains every point
    within `INNER_FRACTION` x half width of the line, so a box whose centre (a point of the box) is that
    close meets it; every corridor point lies within `OUTER_FRACTION` x half width of the line (x sqrt(2)
    at square caps' corners), so a box farther than that by its radius does not."""
    reach = _outer_reach(half_width, square_caps)
    out = np.full(len(dist), UNDECIDED, dtype=np.int8)
    out[dist < INNER_FRACTION * half_width - MARGIN] = HIT
    out[dist - radius > reach + MARGIN] = MISS
    return out


#: Slack (m) of `beyond_reach` over `classify_by_centre_distance`'s MISS bound: far above the rounding of
#: the distances it bounds (1e-9 m at 1e6 m coordinates), so every object it drops would be MISS there.
BOUNDS_SLACK = 1e-3


def beyond_reach(
    line_lo: np.ndarray,
    line_hi: np.ndarray,
    centre_lo: np.ndarray,
    centre_hi: np.ndarray,
    radius: np.ndarray,
    half_width: float,
    square_caps: bool,
) -> np.ndarray:
    """bool (..., N): objects whose every box is MISS by `classify_by_centre_distance` for certain, against
    lines whose points lie in the boxes [line_lo, line_hi] (..., 1, 2): their centres lie in the boxes
    [centre_lo, centre_hi] (N, 2) and their corners within `radius` (N,) of them, and a centre is at
    least as far from a line as from the line's bounding box. NaN bounds are never beyond reach."""
    reach = _outer_reach(half_width, square_caps)
    gap = np.maximum(np.maximum(centre_lo - line_hi, line_lo - centre_hi), 0.0)  # NaN stays NaN
    return np.hypot(gap[..., 0], gap[..., 1]) - radius > reach + MARGIN + BOUNDS_SLACK


def classify_boxes(
    lines: Sequence[np.ndarray], half_width: float, line_of: np.ndarray, corners: np.ndarray
) -> np.ndarray:
    """int8 (P,): HIT, MISS or UNDECIDED for box p (corners (P, 4, 2), a rectangle in the order of
    `geometry.box_corners`) against the corridor of line `line_of[p]` (points (K, 2), buffered by
    `half_width` with square or round caps). A line with a segment shorter than 1e-6 m leaves its pairs
    undecided."""
    out = np.full(len(line_of), UNDECIDED, dtype=np.int8)
    if not len(line_of):
        return out
    s_max = max(1, max(len(ln) - 1 for ln in lines))
    p0 = np.zeros((len(lines), s_max, 2))
    p1 = np.zeros((len(lines), s_max, 2))
    valid = np.zeros((len(lines), s_max), dtype=bool)
    usable = np.zeros(len(lines), dtype=bool)
    for g, ln in enumerate(lines):
        pts = np.asarray(ln, dtype=np.float64)
        k = len(pts) - 1
        if k < 1 or np.hypot(*np.diff(pts, axis=0).T).min() < 1e-6:
            continue
        p0[g, :k], p1[g, :k], valid[g, :k] = pts[:-1], pts[1:], True
        usable[g] = True
    seg = p1 - p0
    seg_len = np.hypot(seg[..., 0], seg[..., 1])
    u = seg / np.where(valid, seg_len, 1.0)[..., None]
    n = np.stack([-u[..., 1], u[..., 0]], axis=-1)
    mid = 0.5 * (p0 + p1)
    todo = np.flatnonzero(usable[line_of])
    step = max(1, _CHUNK // s_max)
    for lo in range(0, len(todo), step):
        idx = todo[lo : lo + step]
        out[idx] = _classify_chunk(
            corners[idx],
            u[line_of[idx]],
            n[line_of[idx]],
            mid[line_of[idx]],
            seg_len[line_of[idx]],
            valid[line_of[idx]],
            half_width,
        )
    return out


def _classify_chunk(
    corners: np.ndarray,
    u: np.ndarray,
    n: np.ndarray,
    mid: np.ndarray,
    seg_len: np.ndarray,
    valid: np.ndarray,
    half_width: float,
) -> np.ndarray:
    """`classify_boxes` for P boxes (P, 4, 2) against their lines' S padded segments: unit directions u,
    normals n, midpoints mid (P, S, 2), lengths and validity (P, S).

    Rectangle against rectangle on the four edge normals, written out in x and y (reductions over tiny axes
    cost more than the arithmetic). The box is taken as centre, unit axes and half extents from its corners;
    that rounds by far less than MARGIN."""
    e1 = corners[:, 0] - corners[:, 1]  # box length axis (FL - RL)
    e2 = corners[:, 0] - corners[:, 3]  # box width axis (FL - FR)
    hl_b = 0.5 * np.hypot(e1[:, 0], e1[:, 1])
    hw_b = 0.5 * np.hypot(e2[:, 0], e2[:, 1])
    e1x, e1y = (e1[:, 0] / (2 * hl_b))[:, None], (e1[:, 1] / (2 * hl_b))[:, None]  # (P, 1)
    e2x, e2y = (e2[:, 0] / (2 * hw_b))[:, None], (e2[:, 1] / (2 * hw_b))[:, None]
    hl_b, hw_b = hl_b[:, None], hw_b[:, None]
    centre = 0.5 * (corners[:, 0] + corners[:, 2])
    dx, dy = centre[:, None, 0] - mid[..., 0], centre[:, None, 1] - mid[..., 1]  # (P, S)
    ux, uy, nx, ny = u[..., 0], u[..., 1], n[..., 0], n[..., 1]
    u1, u2 = np.abs(ux * e1x + uy * e1y), np.abs(ux * e2x + uy * e2y)  # |u . e1|, |u . e2|
    n1, n2 = np.abs(nx * e1x + ny * e1y), np.abs(nx * e2x + ny * e2y)
    d_u, d_n = np.abs(dx * ux + dy * uy), np.abs(dx * nx + dy * ny)
    d_1, d_2 = np.abs(dx * e1x + dy * e1y), np.abs(dx * e2x + dy * e2y)
    box_u, box_n = hl_b * u1 + hw_b * u2, hl_b * n1 + hw_b * n2  # box half extent along u and n

    def separation(half_len: np.ndarray, half_wid: float) -> np.ndarray:
        """Largest gap (P, S) over the four axes between the box and the segment rectangle (< 0: overlap)."""
        gap = np.maximum(d_u - box_u - half_len, d_n - box_n - half_wid)
        gap = np.maximum(gap, d_1 - hl_b - (half_len * u1 + half_wid * n1))
        return np.maximum(gap, d_2 - hw_b - (half_len * u2 + half_wid * n2))

    outer = separation(0.5 * seg_len + OUTER_FRACTION * half_width, OUTER_FRACTION * half_width)
    inner = separation(0.5 * seg_len, INNER_FRACTION * half_width)
    miss = np.where(valid, outer > MARGIN, True).all(axis=1)
    hit = np.where(valid, inner < -MARGIN, False).any(axis=1)
    return np.where(hit, HIT, np.where(miss, MISS, UNDECIDED)).astype(np.int8)
