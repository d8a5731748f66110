"""GEOS's linear referencing restated in numpy, for many points at once without shapely point objects.

`shapely.line_locate_point(line, point)` needs one GEOS point per query, and building those cost more
than the projections themselves where PDM-Closed projects every forecast box centre on its paths. The
function below evaluates GEOS's own formulas (`LengthIndexOfPoint::indexOfFromStart`,
`LineSegment::projectionFactor`, `Distance::pointToSegment`, GEOS 3.14) operation for operation, so it
returns the very floats GEOS does where GEOS is built without fused multiply-adds (the x86-64 wheels;
tests/eval/test_exact_speedups.py compares the two bit for bit).
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
import shapely

#: Elements (points x segments) per chunk, bounding memory.
_CHUNK = 1 << 20


def point_segment_distances(
    px: np.ndarray, py: np.ndarray, ax: np.ndarray, ay: np.ndarray, bx: np.ndarray, by: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """GEOS's `Distance::pointToSegment` of points (px, py) and segments a -> b (broadcast together) and
    the segments' unclipped projection factors r; segments padded with NaN are at +inf."""
    dx, dy = bx - ax, by - ay
    len2 = dx * dx + dy * dy
    with np.errstate(invalid="ignore", divide="ignore"):
        r = ((px - ax) * dx + (py - ay) * dy) / len2
        s = ((ay - py) * dx - (ax - px) * dy) / len2
    to_a = np.sqrt((px - ax) * (px - ax) + (py - ay) * (py - ay))
    to_b = np.sqrt((px - bx) * (px - bx) + (py - by) * (py - by))
    perp = np.abs(s) * np.sqrt(len2)
    same = (ax == bx) & (ay == by)
    dist = np.where(same | (r <= 0.0), to_a, np.where(r >= 1.0, to_b, perp))
    return np.where(np.isnan(ax), np.inf, dist), r


def line_locate_points(lines: Sequence[np.ndarray], line_of: np.ndarray, xy: np.ndarray) -> np.ndarray:
    """`shapely.line_locate_point(shapely.linestrings(lines[line_of[m]]), shapely.points(xy[m]))` (M,)
    for line vertices lines[g] (K_g >= 2, 2) and points xy (M, 2).

    Per GEOS: along the segments in order, the first with the strictly least point-to-segment distance
    gives the measure start + f len (f its projection factor clipped to [0, 1], start the sum of the
    earlier segment lengths in order). Points or lines that are not finite go to shapely itself (GEOS
    raises for such points, as the direct call did).
    """
    out = np.empty(len(line_of))
    if not len(line_of):
        return out
    k_max = max(len(ln) - 1 for ln in lines)
    a = np.full((len(lines), k_max, 2), np.nan)
    b = np.full((len(lines), k_max, 2), np.nan)
    for g, ln in enumerate(lines):
        pts = np.asarray(ln, dtype=np.float64)
        a[g, : len(pts) - 1], b[g, : len(pts) - 1] = pts[:-1], pts[1:]
    dx, dy = b[..., 0] - a[..., 0], b[..., 1] - a[..., 1]  # (G, K)
    len2 = dx * dx + dy * dy
    seg_len = np.sqrt(len2)  # LineSegment::getLength: p0.distance(p1)
    start = np.zeros_like(seg_len)
    start[:, 1:] = np.cumsum(seg_len[:, :-1], axis=1)  # sequential, as the GEOS loop adds them
    line_ok = np.array([bool(np.isfinite(ln).all()) for ln in lines])
    finite = line_ok[line_of] & np.isfinite(xy).all(axis=1)
    step = max(1, _CHUNK // k_max)
    for lo in range(0, len(line_of), step):
        m = np.arange(lo, min(lo + step, len(line_of)))
        g = line_of[m]
        px, py = xy[m, 0, None], xy[m, 1, None]  # (m, 1)
        ax, ay, bx, by = a[g, :, 0], a[g, :, 1], b[g, :, 0], b[g, :, 1]  # (m, K)
        dist, r = point_segment_distances(px, py, ax, ay, bx, by)  # padding segments are never nearest
        k = np.argmin(dist, axis=1)
        rows = np.arange(len(m))
        # projectionFactor: 0 at p0 (tested first), 1 at p1, else r.
        f = np.where((px[:, 0] == bx[rows, k]) & (py[:, 0] == by[rows, k]), 1.0, r[rows, k])
        f = np.where((px[:, 0] == ax[rows, k]) & (py[:, 0] == ay[rows, k]), 0.0, f)
        st, ln_k = start[g, k], seg_len[g, k]
        measure = np.where(f <= 0.0, st, np.where(f <= 1.0, st + f * ln_k, st + ln_k))
        # No segment nearer than DBL_MAX (overflowing distances): GEOS returns its minIndex, -1.
        out[m] = np.where(dist[rows, k] < np.finfo(np.float64).max, measure, -1.0)
    bad = np.flatnonzero(~finite)
    if len(bad):
        geoms = np.array([shapely.linestrings(ln) for ln in lines], dtype=object)
        out[bad] = shapely.line_locate_point(geoms[line_of[bad]], shapely.points(xy[bad]))
    return out
