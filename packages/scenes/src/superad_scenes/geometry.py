"""Polyline helpers shared by the world, traffic and targets: arc length, offsets, resampling, paths."""

from __future__ import annotations

import bisect
import math
from bisect import bisect_right
from functools import cached_property

import numpy as np


def wrap_angle(a: np.ndarray | float) -> np.ndarray | float:
    """Angle(s) wrapped to [-pi, pi)."""
    return (np.asarray(a) + np.pi) % (2 * np.pi) - np.pi


def segment_lengths(d: np.ndarray) -> np.ndarray:
    """Lengths ``(m,)`` of segment vectors ``d (m, 2)``: ``np.linalg.norm(d, axis=1)`` written out.

    The norm's reduction over an axis of two is the one addition x * x + y * y before the square root,
    so the values are bit-identical, without the reduction machinery (this runs for every lane, route
    and path)."""
    if d.dtype.kind not in "fc":  # np.issubdtype(d.dtype, np.inexact), without its Python overhead
        d = d.astype(np.float64)  # as np.linalg.norm converts integer input
    x, y = d[:, 0], d[:, 1]
    return np.sqrt(x * x + y * y)


def arc_lengths(points: np.ndarray) -> np.ndarray:
    """Cumulative arc length ``(n,)`` of a polyline ``(n, 2)``, starting at 0."""
    points = np.asarray(points)
    seg = segment_lengths(points[1:] - points[:-1])  # np.diff(points, axis=0)
    return np.concatenate([[0.0], np.cumsum(seg)])


def vertex_headings(points: np.ndarray) -> np.ndarray:
    """Heading at each vertex ``(n,)``: the mean direction of its adjacent segments (radians)."""
    d = np.empty_like(points, dtype=np.float64)
    d[1:-1] = points[2:] - points[:-2]
    d[0] = points[1] - points[0]
    d[-1] = points[-1] - points[-2]
    return np.arctan2(d[:, 1], d[:, 0])


def unwrap_angles(p: np.ndarray) -> np.ndarray:
    """``np.unwrap(p)`` of angles ``(n,)``, bit for bit, with a shortcut for the common case.

    When no step reaches pi, every correction np.unwrap forms is replaced by an exact 0.0, so its cumulative
    sum is 0.0 throughout and the result is ``p[1:] + 0.0`` after ``p[0]`` (the addition only turns a
    -0.0 into 0.0, as np.unwrap's does); any other input goes to np.unwrap itself."""
    p = np.asarray(p)
    if p.ndim != 1 or p.dtype.char != "d" or len(p) < 2:
        return np.unwrap(p)
    dd = p[1:] - p[:-1]
    if not (np.abs(dd) < np.pi).all():  # NaN fails the test too
        return np.unwrap(p)
    up = p + 0.0
    up[0] = p[0]
    return up


def vertex_normals(points: np.ndarray) -> np.ndarray:
    """Unit left normals ``(n, 2)`` of a polyline ``(n, 2)`` at its vertices (from ``vertex_headings``)."""
    h = vertex_headings(points)
    return np.stack([-np.sin(h), np.cos(h)], axis=1)


def offset_polyline(
    points: np.ndarray, offset: np.ndarray | float, normals: np.ndarray | None = None
) -> np.ndarray:
    """Shift a polyline sideways by ``offset`` (metres, positive = left of travel), per vertex or constant.

    ``normals``: ``vertex_normals(points)`` if the caller already has them (a road offsets one reference
    line many times); computed here otherwise."""
    if normals is None:
        normals = vertex_normals(points)
    if np.ndim(offset) == 0:
        # A constant offset multiplies every normal by the same float64: the products a broadcast
        # (n, 1) column of it would give, without building the column.
        return points + normals * float(offset)
    return points + normals * np.broadcast_to(np.asarray(offset, dtype=np.float64), len(normals))[:, None]


def resample(points: np.ndarray, num: int) -> np.ndarray:
    """``num`` points evenly spaced by arc length along a polyline ``(n, 2)``."""
    s = arc_lengths(points)
    if s[-1] <= 0:
        return np.repeat(points[:1], num, axis=0)
    t = np.linspace(0.0, s[-1], num)
    return np.stack([np.interp(t, s, points[:, 0]), np.interp(t, s, points[:, 1])], axis=1)


def resample_step(points: np.ndarray, step: float) -> np.ndarray:
    """A polyline resampled to spacing <= ``step`` metres (both ends kept)."""
    length = arc_lengths(points)[-1]
    return resample(points, max(2, int(np.ceil(length / step)) + 1))


def to_local(xy: np.ndarray, pose: np.ndarray) -> np.ndarray:
    """Global points ``(..., 2)`` into the frame of ``pose = (x, y, heading)``."""
    c, s = np.cos(pose[2]), np.sin(pose[2])
    d = np.asarray(xy, dtype=np.float64) - pose[:2]
    return np.stack([c * d[..., 0] + s * d[..., 1], -s * d[..., 0] + c * d[..., 1]], axis=-1)


def to_global(xy: np.ndarray, pose: np.ndarray) -> np.ndarray:
    """Points ``(..., 2)`` in the frame of ``pose`` into the global frame."""
    c, s = np.cos(pose[2]), np.sin(pose[2])
    xy = np.asarray(xy, dtype=np.float64)
    return np.stack([c * xy[..., 0] - s * xy[..., 1], s * xy[..., 0] + c * xy[..., 1]], axis=-1) + pose[:2]


def poses_to_local(poses: np.ndarray, pose: np.ndarray) -> np.ndarray:
    """Global poses ``(..., 3)`` into the frame of ``pose``; headings wrapped."""
    xy = to_local(poses[..., :2], pose)
    return np.concatenate([xy, wrap_angle(poses[..., 2:3] - pose[2])], axis=-1)


def box_corners(x, y, heading, length, width) -> np.ndarray:
    """Corners ``(..., 4, 2)`` of oriented boxes centred at (x, y): FL, RL, RR, FR (NAVSIM's order)."""
    x, y, heading, length, width = np.broadcast_arrays(
        *(np.asarray(v, np.float64) for v in (x, y, heading, length, width))
    )
    c, s = np.cos(heading), np.sin(heading)
    lon = np.array([1.0, -1.0, -1.0, 1.0]) * 0.5
    lat = np.array([1.0, 1.0, -1.0, -1.0]) * 0.5
    dx = lon * length[..., None]
    dy = lat * width[..., None]
    cx = x[..., None] + c[..., None] * dx - s[..., None] * dy
    cy = y[..., None] + s[..., None] * dx + c[..., None] * dy
    return np.stack([cx, cy], axis=-1)


class Path:
    """A polyline parameterised by arc length, for fast vectorised pose lookup along lanes and routes."""

    def __init__(self, points: np.ndarray) -> None:
        pts = np.asarray(points, dtype=np.float64)
        # pts[1:] - pts[:-1] is what np.diff(pts, axis=0) computes, without its argument handling.
        d = pts[1:] - pts[:-1]
        seg = segment_lengths(d)
        keep = seg > 1e-6
        all_kept = bool(keep.all())
        self.points = pts.copy() if all_kept else pts[np.concatenate([[True], keep])]
        """Vertices ``(n, 2)`` in the global frame."""
        if not all_kept:
            # Only when a vertex was dropped do the segments differ from those just measured.
            d = self.points[1:] - self.points[:-1]
            seg = segment_lengths(d)
        if len(self.points) < 2:
            raise ValueError("Path needs at least two distinct points")
        # np.concatenate([[0.0], np.cumsum(seg)]) written into one array (cumsum is the same sequential
        # accumulation with an ``out``).
        self.s = np.empty(len(seg) + 1)
        """Cumulative arc length ``(n,)`` (``arc_lengths(points)``)."""
        self.s[0] = 0.0
        seg.cumsum(out=self.s[1:])
        self.vertex_heading = unwrap_angles(vertex_headings(self.points))
        """Smoothed, unwrapped heading at each vertex ``(n,)``."""

    @cached_property
    def seg_heading(self) -> np.ndarray:
        """Heading of each segment ``(n-1,)`` (computed when first asked: the simulation never does)."""
        d = self.points[1:] - self.points[:-1]
        return np.arctan2(d[:, 1], d[:, 0])

    @property
    def length(self) -> float:
        """Total arc length (metres)."""
        return float(self.s[-1])

    def pose(self, s: np.ndarray | float, lateral: np.ndarray | float = 0.0) -> np.ndarray:
        """Poses ``(..., 3)`` at arc length ``s`` (extrapolated linearly past the ends) and left offset."""
        s = np.asarray(s, dtype=np.float64)
        x = np.interp(s, self.s, self.points[:, 0])
        y = np.interp(s, self.s, self.points[:, 1])
        h = np.interp(s, self.s, self.vertex_heading)
        # Extrapolate straight past both ends so agents leaving the map keep moving smoothly.
        before, after = s < 0, s > self.s[-1]
        h0, h1 = self.vertex_heading[0], self.vertex_heading[-1]
        x = np.where(before, self.points[0, 0] + s * np.cos(h0), x)
        y = np.where(before, self.points[0, 1] + s * np.sin(h0), y)
        over = s - self.s[-1]
        x = np.where(after, self.points[-1, 0] + over * np.cos(h1), x)
        y = np.where(after, self.points[-1, 1] + over * np.sin(h1), y)
        lateral = np.asarray(lateral, dtype=np.float64)
        x = x - np.sin(h) * lateral
        y = y + np.cos(h) * lateral
        return np.stack(np.broadcast_arrays(x, y, h), axis=-1)

    def curvature(self, s: np.ndarray | float) -> np.ndarray:
        """Signed curvature (1/m) at arc length ``s``, from the vertex headings."""
        kappa = np.gradient(self.vertex_heading, self.s)
        return np.interp(np.asarray(s, dtype=np.float64), self.s, kappa)

    def project(self, xy: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Arc length and signed lateral offset (left positive) of points ``(m, 2)`` nearest on the path."""
        return project_onto(self.points, self.s, xy)


def project_onto(points: np.ndarray, s_at: np.ndarray, xy: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Nearest-point arc length and signed lateral offset of ``xy (m, 2)`` on the polyline ``points (n, 2)``
    whose vertices sit at arc lengths ``s_at (n,)``."""
    return project_segments(segment_table(points), s_at, xy)


def segment_table(points: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Per-segment arrays ``(n-1,)`` of a polyline ``(n, 2)`` for ``project_segments``: start x, start y,
    dx, dy and the squared length (floored at 1e-12). Elementwise, so a slice of a path's table is the
    table of the matching slice of its vertices."""
    ax, ay = points[:-1, 0], points[:-1, 1]
    dx, dy = points[1:, 0] - ax, points[1:, 1] - ay
    return ax, ay, dx, dy, np.maximum(dx * dx + dy * dy, 1e-12)


def project_segments(
    table: tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray], s_at: np.ndarray, xy: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """``project_onto`` from a polyline's ``segment_table`` (its vertices' arc lengths ``s_at (n,)``)."""
    xy = np.atleast_2d(np.asarray(xy, dtype=np.float64))
    # Written per coordinate on (m, n) arrays rather than as sums over a trailing axis of 2: the same
    # floating-point operations in the same order (a two-term sum is x0 + x1 either way), so results are
    # bit-identical, without the (m, n, 2) temporaries and reductions. This runs every simulation step.
    ax, ay, dx, dy, seg_len2 = table
    px, py = xy[:, 0:1], xy[:, 1:2]
    rx, ry = px - ax, py - ay
    # minimum(maximum(.)) is np.clip's value (only the sign of a zero t may differ, which no output
    # below keeps: it is added to a non-negative s or to a vertex, then squared), at a fraction of the
    # call overhead.
    t = np.minimum(np.maximum((rx * dx + ry * dy) / seg_len2, 0.0), 1.0)
    ex, ey = px - (ax + t * dx), py - (ay + t * dy)
    dist2 = ex * ex + ey * ey
    k = np.argmin(dist2, axis=1)
    idx = np.arange(len(xy))
    s = s_at[k] + t[idx, k] * np.sqrt(seg_len2[k])
    cross = dx[k] * ry[idx, k] - dy[k] * rx[idx, k]
    lat = np.sign(cross) * np.sqrt(dist2[idx, k])
    return s, lat


def project_many(paths: list[FastPath], xy: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``paths[l].project(xy)`` for every l at once: arc lengths and signed offsets, each ``(L, m)``.

    The paths' segment tables are padded to the longest and the padded segments' squared distances set
    to +inf, so each path's argmin (numpy's first minimum, a NaN first) lands on its own segments; every
    other value is ``project_segments``' elementwise arithmetic on the same operands, so the rows equal
    the per-path calls bit for bit, in one set of numpy operations instead of one per path."""
    xy = np.atleast_2d(np.asarray(xy, dtype=np.float64))
    sizes = np.array([len(p._s) - 1 for p in paths])
    width = int(sizes.max())
    # Padding: a unit-length zero segment at the origin, finite everywhere (no warnings); its distance is
    # replaced by +inf below.
    table = np.zeros((6, len(paths), width))
    table[4] = 1.0
    for row, p in enumerate(paths):
        n = sizes[row]
        table[:5, row, :n] = p.segments()
        table[5, row, :n] = p.s[:-1]
    ax, ay, dx, dy, seg_len2, s_at = (a[:, None, :] for a in table)  # (L, 1, S)
    px, py = xy[None, :, 0:1], xy[None, :, 1:2]  # (1, m, 1)
    rx, ry = px - ax, py - ay
    t = np.minimum(np.maximum((rx * dx + ry * dy) / seg_len2, 0.0), 1.0)
    ex, ey = px - (ax + t * dx), py - (ay + t * dy)
    dist2 = ex * ex + ey * ey
    dist2[np.broadcast_to((np.arange(width) >= sizes[:, None])[:, None, :], dist2.shape)] = np.inf
    k = np.argmin(dist2, axis=2)[..., None]  # (L, m, 1)

    def at(a: np.ndarray) -> np.ndarray:
        return np.take_along_axis(np.broadcast_to(a, dist2.shape), k, axis=2)[..., 0]

    s = at(s_at) + at(t) * np.sqrt(at(seg_len2))
    cross = at(dx) * at(ry) - at(dy) * at(rx)
    lat = np.sign(cross) * np.sqrt(at(dist2))
    return s, lat


class FastPath(Path):
    """A Path with a pure-Python scalar lookup (numpy call overhead dominates single-point queries)."""

    def __init__(self, points: np.ndarray) -> None:
        super().__init__(points)
        self._s = self.s.tolist()
        self._x = self.points[:, 0].tolist()
        self._y = self.points[:, 1].tolist()
        self._h = self.vertex_heading.tolist()
        self._segments: tuple[np.ndarray, ...] | None = None

    def project(self, xy: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """``Path.project`` from the path's cached segment table."""
        return project_segments(self.segments(), self.s, xy)

    def segments(self, lo: int = 0, hi: int | None = None) -> tuple[np.ndarray, ...]:
        """``segment_table`` of the vertices ``lo:hi`` (at least two), sliced from one table per path."""
        if self._segments is None:
            self._segments = segment_table(self.points)
        if lo == 0 and hi is None:
            return self._segments
        stop = len(self._s) - 1 if hi is None else hi - 1
        return tuple(a[lo:stop] for a in self._segments)

    def _curvature_table(self) -> None:
        if not hasattr(self, "_kappa"):
            n = len(self.s)
            self._kappa = np.abs(np.gradient(self.vertex_heading, self.s)) if n > 2 else np.zeros(n)
            self._kappa_max = float(self._kappa.max()) if n else 0.0
            self._v2_curve: dict[float, list[float]] = {}

    def _curve_speed2(self, a_lat: float) -> list[float]:
        """Squared speed each vertex's curve allows, ``a_lat / kappa`` (n values); fixed per path, so it is
        computed once instead of on every simulation step."""
        table = self._v2_curve.get(a_lat)
        if table is None:
            table = self._v2_curve[a_lat] = (a_lat / np.maximum(self._kappa, 1e-6)).tolist()
        return table

    def max_curvature(self) -> float:
        """Largest absolute curvature along the path (1/m)."""
        self._curvature_table()
        return self._kappa_max

    def speed_cap(self, s: float, v: float, a_lat: float = 2.0, b: float = 1.5) -> float:
        """Highest speed now that lets a vehicle at arc length ``s`` slow (at ``b`` m/s^2) to the speed each
        curve ahead allows (lateral acceleration ``a_lat``), looking ``3 v + 15`` m ahead."""
        self._curvature_table()
        if self._kappa_max < a_lat / 40.0**2:
            return math.inf
        lo = max(bisect.bisect_left(self._s, s) - 1, 0)
        hi = bisect.bisect_right(self._s, s + 3.0 * v + 15.0) + 1
        # The window holds ~12 vertices on average, where a Python loop beats numpy's per-call overhead; the
        # float operations are the same IEEE ones. sqrt is correctly rounded and monotone, so taking it of
        # the minimum is exactly the minimum of the square roots.
        v2, ss = self._curve_speed2(a_lat), self._s
        two_b = 2.0 * b
        best = math.inf
        for j in range(lo, min(hi, len(ss))):
            d = ss[j] - s
            val = v2[j] + two_b * (d if d > 0.0 else 0.0)
            if val < best:
                best = val
        return math.sqrt(best) if best < math.inf else math.inf

    def pose1(self, s: float, lateral: float = 0.0) -> tuple[float, float, float]:
        """(x, y, heading) at one arc length (linear extrapolation past the ends) and left offset."""
        ss = self._s
        if s <= 0.0:
            h = self._h[0]
            x, y = self._x[0] + s * math.cos(h), self._y[0] + s * math.sin(h)
        elif s >= ss[-1]:
            h = self._h[-1]
            over = s - ss[-1]
            x, y = self._x[-1] + over * math.cos(h), self._y[-1] + over * math.sin(h)
        else:
            # The same operations as `x_k + u * (x_k+1 - x_k)` written with each operand loaded once.
            k = bisect_right(ss, s) - 1
            k1 = k + 1
            s0 = ss[k]
            u = (s - s0) / (ss[k1] - s0)
            xs, ys, hs = self._x, self._y, self._h
            x0, y0, h0 = xs[k], ys[k], hs[k]
            x = x0 + u * (xs[k1] - x0)
            y = y0 + u * (ys[k1] - y0)
            h = h0 + u * (hs[k1] - h0)
        if lateral:
            x -= math.sin(h) * lateral
            y += math.cos(h) * lateral
        return x, y, h

    def xy_many(self, arcs: list[float]) -> list[float]:
        """``pose1(s)[:2]`` for each arc length in ``arcs`` (no lateral offset), flat: [x0, y0, x1, ...].

        One call for a vehicle's look-ahead points instead of one per point: the same branches and float
        operations as pose1 (the heading, which pose1 interpolates too, is not needed here)."""
        ss = self._s
        end = ss[-1]
        xs, ys, hs = self._x, self._y, self._h
        out: list[float] = []
        for s in arcs:
            if s <= 0.0:
                h = hs[0]
                out += (xs[0] + s * math.cos(h), ys[0] + s * math.sin(h))
            elif s >= end:
                h = hs[-1]
                over = s - end
                out += (xs[-1] + over * math.cos(h), ys[-1] + over * math.sin(h))
            else:
                k = bisect_right(ss, s) - 1
                k1 = k + 1
                s0 = ss[k]
                u = (s - s0) / (ss[k1] - s0)
                x0, y0 = xs[k], ys[k]
                out += (x0 + u * (xs[k1] - x0), y0 + u * (ys[k1] - y0))
        return out
