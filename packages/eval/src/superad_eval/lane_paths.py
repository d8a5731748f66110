"""Lane centerlines as the paths reactive IDM agents drive along (nuPlan's baseline paths, restated).

A `LanePath` is nuPlan's `InterpolatedPath`: vertices that carry their own headings, with (x, y) and the
unwrapped heading interpolated linearly in arc length. `starting_lane` is nuPlan's `get_starting_segment`
(which lane a vehicle is on and how far along it), `lane_curvature` its three-point curvature estimate.
Everything is in the global frame (metres, radians).
"""

from __future__ import annotations

import bisect
import math
from dataclasses import dataclass

import numpy as np
import shapely

from superad_eval.geometry import wrap_angle
from superad_eval.pdm_navsim import vertex_headings
from superad_eval.polyline import Polyline
from superad_eval.types import MapLayer, MapPolygon, ScoringScene

#: nuPlan's `distance_for_heading_estimation`: the heading of a projected pose looks this far ahead, m.
HEADING_LOOKAHEAD = 0.5
#: nuPlan's `distance_for_curvature_estimation`: spacing of the three curvature points, m.
CURVATURE_SPACING = 2.0


class LanePath:
    """Vertices (K, 2) with headings (K,) and arc lengths (K,) from 0; poses interpolate linearly."""

    def __init__(self, points: np.ndarray, headings: np.ndarray, drop_last: bool) -> None:
        """nuPlan's `create_path_from_se2`: a vertex followed by one at the same arc length is dropped;
        with `drop_last` the final vertex is dropped too (nuPlan zips the vertices with their K - 1
        progress differences, so the last one never survives) unless that left a single vertex (nuPlan
        would fail on such a two-point line; it is kept whole here)."""
        pts = np.asarray(points, dtype=np.float64)
        hd = np.asarray(headings, dtype=np.float64)
        s = np.concatenate([[0.0], np.cumsum(np.hypot(*np.diff(pts, axis=0).T))])
        keep = np.concatenate([~np.isclose(np.diff(s), 0.0), [True]])
        if drop_last and keep.sum() > 2:
            keep[-1] = False
        if keep.sum() < 2:
            raise ValueError(f"LanePath: needs two distinct vertices, got {keep.sum()} of {len(pts)}")
        self.points = pts[keep]
        self.headings = np.unwrap(hd[keep])
        self.s = s[keep] - s[keep][0]
        # Python-float copies for `pose_at`: agents ask for one pose at a time, where np.interp's call
        # overhead is most of the cost.
        self._s = self.s.tolist()
        self._x = self.points[:, 0].tolist()
        self._y = self.points[:, 1].tolist()
        self._h = self.headings.tolist()

    @property
    def end(self) -> float:
        """Arc length of the last vertex, m (the path starts at 0)."""
        return float(self.s[-1])

    def clamp(self, progress: float) -> float:
        """`progress` clipped to [0, end]."""
        return float(min(max(progress, 0.0), self.end))

    def poses(self, progress: np.ndarray) -> np.ndarray:
        """Poses (..., 3) at arc lengths (...,) inside [0, end]; heading wrapped to (-pi, pi]."""
        q = np.asarray(progress, dtype=np.float64)
        x = np.interp(q, self.s, self.points[:, 0])
        y = np.interp(q, self.s, self.points[:, 1])
        h = wrap_angle(np.interp(q, self.s, self.headings))
        return np.stack([x, y, h], axis=-1)

    def _interp(self, q: float, f: list[float]) -> float:
        """np.interp(q, s, f) for one float, with the same float operations (binary search for the
        segment, the vertex value on an exact hit, slope * (q - s_j) + f_j inside), so bit-identical."""
        s = self._s
        j = bisect.bisect_right(s, q) - 1
        if j < 0:
            return f[0]
        if j >= len(s) - 1:
            return f[-1]
        if s[j] == q:
            return f[j]
        slope = (f[j + 1] - f[j]) / (s[j + 1] - s[j])
        return slope * (q - s[j]) + f[j]

    def pose_at(self, progress: float) -> tuple[float, float, float]:
        """`poses` of one arc length inside [0, end] as floats (x, y, heading), bit-identical to it."""
        h = self._interp(progress, self._h)
        return (
            self._interp(progress, self._x),
            self._interp(progress, self._y),
            (h + math.pi) % (2.0 * math.pi) - math.pi,  # wrap_angle's operations, on floats
        )

    def to_go(
        self, progress: float, pose: tuple[float, float, float] | None = None
    ) -> tuple[np.ndarray, np.ndarray]:
        """nuPlan's `trim_path_up_to_progress`: the pose at `progress` then every vertex beyond it (the last
        two vertices when none is); points (M, 2) and headings (M,). `pose` is `pose_at(progress)` when
        the caller has it."""
        after = bisect.bisect_right(self._s, progress)  # the first vertex with s > progress
        if after == len(self._s):
            return self.points[-2:], self.headings[-2:]
        x, y, h = self.pose_at(progress) if pose is None else pose
        pts = np.empty((len(self._s) - after + 1, 2))
        pts[0] = x, y
        pts[1:] = self.points[after:]
        hds = np.empty(len(pts))
        hds[0] = h
        hds[1:] = self.headings[after:]
        return pts, hds

    def between(self, start: float, end: float) -> np.ndarray:
        """nuPlan's `trim_path` points (M, 2): the poses at `start` and `end` around the vertices strictly
        between them (the last / first two vertices when the interval sits on an end)."""
        front = bisect.bisect_right(self._s, start)  # the first vertex with s > start
        if front == len(self._s):
            return self.points[-2:]
        tail = bisect.bisect_left(self._s, end)  # one past the last vertex with s < end
        if tail == 0:
            return self.points[:2]
        inner = self.points[front:tail]
        out = np.empty((len(inner) + 2, 2))
        out[0] = self._interp(start, self._x), self._interp(start, self._y)
        out[1:-1] = inner
        out[-1] = self._interp(end, self._x), self._interp(end, self._y)
        return out


@dataclass(frozen=True)
class Lane:
    """One lane or lane connector an agent can drive on."""

    id: str
    """Map id."""
    polygon: shapely.Polygon
    """Its outline."""
    baseline: Polyline
    """Its centerline, in driving order."""
    headings: np.ndarray
    """float64 (K,): nuPlan's discrete-path vertex headings (towards the next vertex, the last repeated)."""
    speed_limit: float
    """m/s; NaN where the map has none."""
    is_connector: bool
    """A lane connector (inside an intersection)."""

    def path(self, drop_last: bool) -> LanePath:
        """The centerline as an agent path."""
        return LanePath(self.baseline.points, self.headings, drop_last)

    def nearest_pose(self, xy: np.ndarray) -> tuple[float, np.ndarray]:
        """nuPlan's `get_nearest_arc_length_from_position` and `get_nearest_pose_from_position`: the arc
        length of the projection of xy (2,) and the pose there, its heading from the point
        HEADING_LOOKAHEAD further on (or behind, at the end of the line)."""
        s = float(self.baseline.project(xy))
        p1 = self.baseline.interpolate(np.array(s))[:2]
        p2 = self.baseline.interpolate(np.array(s + HEADING_LOOKAHEAD))[:2]
        if np.array_equal(p1, p2):
            p0 = self.baseline.interpolate(np.array(s - HEADING_LOOKAHEAD))[:2]
            heading = np.arctan2(p1[1] - p0[1], p1[0] - p0[0])
        else:
            heading = np.arctan2(p2[1] - p1[1], p2[0] - p1[0])
        return s, np.array([p1[0], p1[1], heading])


def scene_lanes(scene: ScoringScene) -> dict[str, Lane]:
    """Every lane and lane connector of the scene by id; a lane without a centerline raises ValueError."""
    out: dict[str, Lane] = {}
    for p in scene.map_polygons:
        if p.layer not in (MapLayer.LANE, MapLayer.LANE_CONNECTOR):
            continue
        if p.centerline is None:
            raise ValueError(
                f"ScoringScene {scene.token!r}: lane {p.id!r} has no centerline (reactive traffic "
                "drives on it)"
            )
        line = Polyline(p.centerline)
        out[p.id] = Lane(
            p.id,
            shapely.polygons(p.exterior),
            line,
            vertex_headings(line.points),
            p.speed_limit,
            p.layer == MapLayer.LANE_CONNECTOR,
        )
    return out


def starting_lane(
    xy: np.ndarray,
    heading: float,
    lanes: dict[str, Lane],
    intersections: list[MapPolygon],
    wrap_heading_error: bool,
) -> tuple[Lane, float] | None:
    """nuPlan's `get_starting_segment`: the lanes whose polygon holds xy (2,), or, when none does but an
    intersection does, the lane connectors holding it; of those the one whose projected pose has the least
    absolute heading error (nuPlan subtracts the raw headings; `wrap_heading_error` wraps the difference),
    and the arc length of the projection. None when no lane qualifies."""
    x, y = float(xy[0]), float(xy[1])
    on = [ln for ln in lanes.values() if not ln.is_connector and shapely.contains_xy(ln.polygon, x, y)]
    if not on:
        in_isec = any(shapely.contains_xy(shapely.polygons(p.exterior), x, y) for p in intersections)
        if not in_isec:
            return None
        on = [ln for ln in lanes.values() if ln.is_connector and shapely.contains_xy(ln.polygon, x, y)]
    if not on:
        return None
    best, best_err, best_s = None, np.inf, 0.0
    for ln in on:
        s, pose = ln.nearest_pose(np.array([x, y]))
        err = pose[2] - heading
        err = abs(float(wrap_angle(err))) if wrap_heading_error else abs(float(err))
        if err < best_err:
            best, best_err, best_s = ln, err, s
    return (best, best_s) if best is not None else None


def lane_curvature(lane: Lane) -> float:
    """|curvature| at the start of the centerline from three points CURVATURE_SPACING apart (nuPlan's
    `estimate_curvature_along_path` at arc length 0; a short line uses its start, middle and end), 1/m."""
    length = lane.baseline.length
    if length < 2.0 * CURVATURE_SPACING:
        s = np.array([0.0, length / 2.0, length])
    else:
        s = np.array([0.0, CURVATURE_SPACING, 2.0 * CURVATURE_SPACING])
    a, b, c = lane.baseline.interpolate(s)[:, :2]
    cross = (b[0] - a[0]) * (c[1] - a[1]) - (b[1] - a[1]) * (c[0] - a[0])
    sides = np.linalg.norm(b - a) * np.linalg.norm(c - b) * np.linalg.norm(c - a)
    return 0.0 if sides == 0.0 else float(abs(2.0 * cross / sides))
