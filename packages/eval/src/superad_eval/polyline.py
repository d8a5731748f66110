"""A planar polyline with arc-length parametrisation (numpy), for PDM-Closed's paths."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

#: Elements (lines x points) per chunk of `project_and_distance_many`: 64 KB temporaries stay in cache and
#: are reused by the allocator (megabyte chunks spent more time on fresh pages than on the arithmetic).
_CHUNK_ELEMENTS = 1 << 13


class Polyline:
    """Points (K, 2), K >= 2, with consecutive duplicates removed; arc length from the first point."""

    def __init__(self, points: np.ndarray) -> None:
        pts = np.asarray(points, dtype=np.float64)
        keep = np.concatenate([[True], np.linalg.norm(np.diff(pts, axis=0), axis=1) > 1e-9])
        pts = pts[keep]
        if len(pts) < 2:
            raise ValueError("Polyline: needs at least two distinct points")
        self.points = pts
        seg = np.diff(pts, axis=0)
        self.seg_len = np.linalg.norm(seg, axis=1)
        self.seg_heading = np.arctan2(seg[:, 1], seg[:, 0])
        self.s = np.concatenate([[0.0], np.cumsum(self.seg_len)])
        self._seg_start, self._seg_vec, self._seg_len_sq = pts[:-1], seg, self.seg_len**2

    @property
    def length(self) -> float:
        """Total arc length, m."""
        return float(self.s[-1])

    def interpolate(self, s: np.ndarray) -> np.ndarray:
        """Poses (..., 3) (x, y, heading of the segment) at arc lengths s (...,), clipped to the ends."""
        s = np.clip(np.asarray(s, dtype=np.float64), 0.0, self.length)
        i = np.clip(np.searchsorted(self.s, s, side="right") - 1, 0, len(self.seg_len) - 1)
        frac = (s - self.s[i]) / self.seg_len[i]
        xy = self.points[i] + frac[..., None] * (self.points[i + 1] - self.points[i])
        return np.concatenate([xy, self.seg_heading[i][..., None]], axis=-1)

    def _nearest(self, xy: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Nearest segment index, its parameter in [0, 1] and the distance, for points xy (..., 2).

        Written with elementwise products and plain indexing (no einsum / take_along_axis): this runs
        for every path of every PDM-Closed scene, where their per-call overhead dominated."""
        p = np.asarray(xy, dtype=np.float64)
        shape = p.shape[:-1]
        px, py = p.reshape(-1, 1, 2)[..., 0], p.reshape(-1, 1, 2)[..., 1]  # (M, 1)
        a, d = self._seg_start, self._seg_vec  # (K, 2)
        t = np.clip(((px - a[:, 0]) * d[:, 0] + (py - a[:, 1]) * d[:, 1]) / self._seg_len_sq, 0.0, 1.0)
        off_x = px - (a[:, 0] + t * d[:, 0])  # point minus its foot on segment k, (M, K)
        off_y = py - (a[:, 1] + t * d[:, 1])
        dist2 = off_x * off_x + off_y * off_y
        k = np.argmin(dist2, axis=-1)
        rows = np.arange(len(k))
        return k.reshape(shape), t[rows, k].reshape(shape), np.sqrt(dist2[rows, k]).reshape(shape)

    def project(self, xy: np.ndarray) -> np.ndarray:
        """Arc length (...,) of the nearest polyline point to each xy (..., 2)."""
        k, tk, _ = self._nearest(xy)
        return self.s[k] + tk * self.seg_len[k]

    def distance(self, xy: np.ndarray) -> np.ndarray:
        """Euclidean distance (...,) from each xy (..., 2) to the polyline."""
        return self._nearest(xy)[2]

    def offset(self, lateral: float) -> Polyline:
        """The polyline shifted `lateral` metres to the left of its direction (vertex bisector normals)."""
        if lateral == 0.0:
            return Polyline(self.points)
        h = self.seg_heading
        # Interior vertices use the mean direction of their two segments; unwrap so the mean is valid.
        hv = np.concatenate([[h[0]], h[:-1] + 0.5 * np.angle(np.exp(1j * (h[1:] - h[:-1]))), [h[-1]]])
        normal = np.stack([-np.sin(hv), np.cos(hv)], axis=1)
        return Polyline(self.points + lateral * normal)


def project_and_distance_many(
    lines: Sequence[Polyline], points: Sequence[np.ndarray]
) -> list[tuple[np.ndarray, np.ndarray]]:
    """`(lines[g].project(points[g]), lines[g].distance(points[g]))` for every g, points (M_g, 2), bit for
    bit: `Polyline._nearest`'s formulas on every line's points padded to one count, one segment index at a
    time over all lines together (instead of two calls per line, whose per-call overhead dominated
    PDM-Closed's preparation). The running minimum takes a segment only when it is strictly nearer (or
    the first NaN), so it keeps the segment `np.argmin` picks; padding segments are at distance inf and
    never taken, padding points are dropped."""
    out: list[tuple[np.ndarray, np.ndarray]] = []
    if not lines:
        return out
    k_max = max(len(ln.seg_len) for ln in lines)
    m_max = max(1, max(len(p) for p in points))
    step = max(1, _CHUNK_ELEMENTS // m_max)
    for lo in range(0, len(lines), step):
        chunk = range(lo, min(lo + step, len(lines)))
        g = len(chunk)
        a = np.zeros((k_max, 2, g, 1))  # segment, coordinate, line: each (g, 1) operand a plain slice
        d = np.zeros((k_max, 2, g, 1))
        len_sq = np.ones((k_max, g, 1))
        valid = np.zeros((k_max, g, 1), dtype=bool)
        px, py = np.zeros((g, m_max)), np.zeros((g, m_max))
        for i, j in enumerate(chunk):
            kk, mm = len(lines[j].seg_len), len(points[j])
            a[:kk, :, i, 0], d[:kk, :, i, 0] = lines[j]._seg_start, lines[j]._seg_vec
            len_sq[:kk, i, 0] = lines[j]._seg_len_sq
            valid[:kk, i, 0] = True
            px[i, :mm], py[i, :mm] = points[j][:, 0], points[j][:, 1]
        for k in range(k_max):
            t = np.clip(((px - a[k, 0]) * d[k, 0] + (py - a[k, 1]) * d[k, 1]) / len_sq[k], 0.0, 1.0)
            off_x = px - (a[k, 0] + t * d[k, 0])
            off_y = py - (a[k, 1] + t * d[k, 1])
            dist2 = np.where(valid[k], off_x * off_x + off_y * off_y, np.inf)
            if k == 0:
                best, kb, tk = dist2, np.zeros(dist2.shape, dtype=np.int64), t
                continue
            take = (dist2 < best) | (np.isnan(dist2) & ~np.isnan(best))
            best = np.where(take, dist2, best)
            kb = np.where(take, k, kb)
            tk = np.where(take, t, tk)
        dk = np.sqrt(best)
        for i, j in enumerate(chunk):
            mm = len(points[j])
            ki = kb[i, :mm]
            out.append((lines[j].s[ki] + tk[i, :mm] * lines[j].seg_len[ki], dk[i, :mm]))
    return out


def padded_points(points: Sequence[np.ndarray]) -> tuple[np.ndarray, np.ndarray]:
    """Point arrays (K_g, 2) stacked into (G, K_max, 2), each row padded at its tail with its last point,
    and their counts (G,). Row-wise numpy along the vertex axis (diff, cumsum, unwrap) gives every row's
    first K_g entries the bits of the same call on that row alone: none of them reads the tail."""
    counts = np.array([len(p) for p in points])
    k_max = int(counts.max())
    out = np.empty((len(points), k_max, 2))
    for g, p in enumerate(points):
        out[g, : len(p)] = p
        out[g, len(p) :] = p[-1]
    return out, counts


def distinct_vertices(points: np.ndarray, counts: np.ndarray) -> np.ndarray:
    """bool (G,): whether row g's first counts[g] points (G, K, 2) have no consecutive duplicate (within
    1e-9 m, `Polyline`'s test), so `Polyline` keeps them all."""
    d = np.diff(points, axis=1)
    step = np.linalg.norm(d, axis=2) > 1e-9  # (G, K - 1)
    valid = np.arange(points.shape[1] - 1)[None] < (counts - 1)[:, None]
    return np.all(step | ~valid, axis=1)


def polylines_batch(points: np.ndarray, counts: np.ndarray) -> list[Polyline]:
    """`[Polyline(points[g, :counts[g]]) for g]`, bit for bit, for rows whose vertices are all distinct
    (`distinct_vertices`): segment lengths, headings and arc lengths of every row in one set of numpy calls
    (elementwise, or along the vertex axis in order), then sliced per row."""
    seg = np.diff(points, axis=1)  # (G, K - 1, 2)
    seg_len = np.linalg.norm(seg, axis=2)
    seg_heading = np.arctan2(seg[..., 1], seg[..., 0])
    s = np.concatenate([np.zeros((len(points), 1)), np.cumsum(seg_len, axis=1)], axis=1)
    len_sq = seg_len**2
    out = []
    for g, k in enumerate(counts.tolist()):
        line = object.__new__(Polyline)
        line.points = points[g, :k]
        line.seg_len, line.seg_heading, line.s = seg_len[g, : k - 1], seg_heading[g, : k - 1], s[g, :k]
        line._seg_start, line._seg_vec, line._seg_len_sq = (
            line.points[:-1],
            seg[g, : k - 1],
            len_sq[g, : k - 1],
        )
        out.append(line)
    return out


def offset_polylines_batch(lines: Sequence[np.ndarray], laterals: Sequence[float]) -> list[list[Polyline]]:
    """Per point array c (K_g, 2): `[Polyline(c).offset(lat) for lat in laterals]`, bit for bit, the
    bisector normals and shifted points of every line in one set of numpy calls (rows padded at the tail,
    `padded_points`). A line whose own or shifted points have a consecutive duplicate gets the per-line
    code."""
    pts, counts = padded_points([np.asarray(c, dtype=np.float64) for c in lines])
    rows = np.arange(len(pts))
    ok = distinct_vertices(pts, counts) & (counts >= 2)
    d = np.diff(pts, axis=1)
    h = np.arctan2(d[..., 1], d[..., 0])  # (G, K - 1): Polyline.seg_heading
    # Polyline.offset's vertex headings: the first and last segment's at the ends, else the mean direction.
    hv = np.empty(pts.shape[:2])
    hv[:, 0] = h[:, 0]
    hv[:, 1:-1] = h[:, :-1] + 0.5 * np.angle(np.exp(1j * (h[:, 1:] - h[:, :-1])))
    hv[rows, counts - 1] = h[rows, counts - 2]
    normal = np.stack([-np.sin(hv), np.cos(hv)], axis=-1)
    shifted = [pts if lat == 0.0 else pts + lat * normal for lat in laterals]
    for p in shifted:
        ok &= distinct_vertices(p, counts)
    built = [polylines_batch(p, counts) for p in shifted]
    out = []
    for g in range(len(pts)):
        if ok[g]:
            out.append([b[g] for b in built])
        else:
            line = Polyline(lines[g])
            out.append([line.offset(lat) for lat in laterals])
    return out
