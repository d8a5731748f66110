"""PDM-Closed as NAVSIM's metric caching runs it (`EvalMode.NAVSIM`), restated from its source.

Where it departs from the spec's PDM-Closed (`pdm_closed.py`, `EvalMode.SPEC`), largest effect first:

- the leading agent is refreshed on even steps only; odd steps reuse the previous one, and step 1 reuses
  the zero-initialised entry (a leader at progress 0: the first step brakes at the -3 m/s^2 limit);
- explicit Euler IDM integration (s += v dt, then v += a dt) with no v >= 0 clip, from the ego's
  longitudinal speed (not clipped either);
- the leader search covers only the path substring [s0, s0 + v_max * 5 s] buffered by the ego half width
  with square caps (taking only the path vertices inside that interval when there are two or more);
- the leader gap is the distance from the ego footprint (at the previous step) to the object polygon;
  free driving brakes for the path end with the ego half length as rear length;
- the paths carry per-vertex headings (direction to the next vertex, the last repeated), offsets move
  each vertex along its own heading's normal, and poses interpolate (x, y, heading) linearly in arc
  length (clipped to [1e-5, length]);
- the forecast moves agents at |v| along their box heading (reversed when driving backwards), samples
  positions every 0.2 s and holds them, keeps the 50 vehicles / 25 pedestrians / 10 bicycles / 50 static
  objects nearest to the ego centre within 100 m, and drops objects that overlap the ego at t = 0;
  red lights are the on-route lane connectors red at t = 0 (the corrected route);
- each proposal starts at the ego's projection onto its path, not at the ego pose;
- the starting lane is the on-route lane under the rear axle whose nearest centerline vertex has the
  least heading error (else the route lane holding the ego centre, else the nearest route lane); its
  speed limit, or 15 m/s when it has none, sets the IDM targets.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import shapely

from superad_eval.config import VehicleParameters
from superad_eval.geometry import box_corners, ego_centers, ego_corners, rectangles_intersect
from superad_eval.observation import ScoringObservation
from superad_eval.polyline import Polyline, distinct_vertices, padded_points, polylines_batch
from superad_eval.scene_map import SceneMap
from superad_eval.types import AGENT_TYPES, LANE_LAYERS, MapPolygon, ScoringScene

#: NAVSIM's PDMObjectManager keeps this many objects per type, nearest to the ego centre first.
MAX_OBJECTS = {"vehicle": 50, "pedestrian": 25, "bicycle": 10, "static": 50}
#: Forecast positions are sampled every this many steps and held in between (observation_sample_res).
FORECAST_HOLD_STEPS = 2
#: The leading agent is refreshed every this many steps (leading_agent_update_rate).
LEADER_UPDATE_STEPS = 2


def _normalize_angle(a: np.ndarray) -> np.ndarray:
    """NAVSIM's `normalize_angle`: arctan2(sin, cos), range [-pi, pi]."""
    return np.arctan2(np.sin(a), np.cos(a))


def vertex_headings(points: np.ndarray) -> np.ndarray:
    """Heading (K,) of each vertex towards its successor, the last repeating the one before (nuPlan's
    discrete baseline path)."""
    d = np.diff(points, axis=0)
    h = np.arctan2(d[:, 1], d[:, 0])
    return np.concatenate([h, h[-1:]])


class VertexPath:
    """A NAVSIM `PDMPath`: vertices (K, 2) with their own headings, interpolated linearly in arc length."""

    def __init__(self, points: np.ndarray, headings: np.ndarray) -> None:
        self.line = Polyline(points)
        keep = np.concatenate([[True], np.linalg.norm(np.diff(points, axis=0), axis=1) > 1e-9])
        self.points = np.asarray(points, dtype=np.float64)[keep]
        self.headings = np.unwrap(np.asarray(headings, dtype=np.float64)[keep])
        self.s = self.line.s
        self.length = self.line.length

    def offset(self, lateral: float) -> VertexPath:
        """`parallel_discrete_path`: every vertex moved `lateral` m along its heading + pi / 2."""
        h = self.headings
        pts = self.points + lateral * np.stack([np.cos(h + np.pi / 2), np.sin(h + np.pi / 2)], axis=1)
        return VertexPath(pts, h)

    def interpolate(self, s: np.ndarray) -> np.ndarray:
        """Poses (..., 3) at arc lengths s, clipped to [1e-5, length]; heading normalised."""
        q = np.clip(np.asarray(s, dtype=np.float64), 1e-5, self.length)
        out = np.stack(
            [np.interp(q, self.s, self.points[:, 0]), np.interp(q, self.s, self.points[:, 1])], axis=-1
        )
        return np.concatenate(
            [out, _normalize_angle(np.interp(q, self.s, self.headings))[..., None]], axis=-1
        )

    def substring(self, start: float, end: float) -> np.ndarray:
        """`PDMPath.substring`: the vertices with arc length in [start, end] when there are two or more,
        else the exact sub-polyline between the clipped distances. Points (M, 2)."""
        start, end = float(np.clip(start, 0.0, self.length)), float(np.clip(end, 0.0, self.length))
        inside = (start <= self.s) & (self.s <= end)
        if inside.sum() > 1:
            return self.points[inside]
        a, b = self.line.interpolate(np.array([start, end]))[:, :2]
        mid = self.points[(self.s > start) & (self.s < end)]
        return np.concatenate([a[None], mid, b[None]])


@dataclass(frozen=True)
class NavsimForecast:
    """PDM-Closed's own observation: the held constant-velocity forecast of the t = 0 objects."""

    observation: ScoringObservation
    """(T, N) frames at 0.1 s, objects as NAVSIM keeps them (filtered, overlapping-at-t=0 dropped)."""
    agent_speed: np.ndarray
    """float64 (N,): |v| at t = 0 for agents, 0 for static objects (the leader speed projection)."""
    agent_heading: np.ndarray
    """float64 (N,): box heading at t = 0."""
    red_in_leader_search: np.ndarray
    """bool (R,): red light r may lead (False when the ego footprint lies within it at t = 0)."""


def navsim_forecast(
    scene: ScoringScene, vehicle: VehicleParameters, scene_map: SceneMap, num_steps: int, dt: float
) -> NavsimForecast:
    """The forecast over num_steps + 1 frames at dt (see the module docstring)."""
    return navsim_forecasts([scene], vehicle, [scene_map], num_steps, dt)[0]


#: Object kinds of the forecast (agent types, anything else static) and their caps, by code.
_KINDS = ("vehicle", "pedestrian", "bicycle", "static")
_KIND_CAPS = np.array([MAX_OBJECTS[k] for k in _KINDS])
_STATIC = _KINDS.index("static")


def navsim_forecasts(
    scenes: Sequence[ScoringScene],
    vehicle: VehicleParameters,
    scene_maps: Sequence[SceneMap],
    num_steps: int,
    dt: float,
) -> list[NavsimForecast]:
    """`navsim_forecast` of several scenes, their objects side by side in one set of numpy calls: every
    value is computed object by object (or ego by ego), the per-type caps rank each scene's objects by
    a stable lexsort (scene, type, distance) as the per-scene stable argsort ranks them, so each scene
    gets the arrays of a call of its own."""
    counts = [len(sc.object_types) for sc in scenes]
    owner = np.repeat(np.arange(len(scenes)), counts)
    egos = np.stack([sc.ego_state[:3] for sc in scenes])  # (S, 3)
    ego_centre = ego_centers(egos, vehicle)  # (S, 2)
    present0 = np.concatenate([sc.object_present[0] for sc in scenes])
    boxes0 = np.concatenate([sc.object_boxes[0] for sc in scenes]).reshape(-1, 5)
    vel0 = np.concatenate([sc.object_velocities[0] for sc in scenes]).reshape(-1, 2)
    dist = np.hypot(boxes0[:, 0] - ego_centre[owner, 0], boxes0[:, 1] - ego_centre[owner, 1])
    code = {k: i for i, k in enumerate(_KINDS)}
    kind = np.array([code[t] if t in AGENT_TYPES else _STATIC for sc in scenes for t in sc.object_types])
    kind = kind.astype(np.int64).reshape(-1)
    ok = np.flatnonzero(present0 & (dist <= 100.0))
    order = ok[np.lexsort((dist[ok], kind[ok], owner[ok]))]  # stable: ties keep object order
    first = np.ones(len(order), dtype=bool)
    first[1:] = (owner[order][1:] != owner[order][:-1]) | (kind[order][1:] != kind[order][:-1])
    pos = np.arange(len(order))
    rank = pos - np.maximum.accumulate(np.where(first, pos, 0))
    keep = np.zeros(len(kind), dtype=bool)
    keep[order[rank < _KIND_CAPS[kind[order]]]] = True
    corners0 = box_corners(boxes0[:, 0], boxes0[:, 1], boxes0[:, 2], boxes0[:, 3] / 2, boxes0[:, 4] / 2)
    ego_box = ego_corners(egos, vehicle)  # (S, 4, 2)
    keep &= ~rectangles_intersect(corners0, ego_box[owner])  # collided at t = 0: ignored from now on
    sel = np.flatnonzero(keep)
    is_agent = kind[sel] != _STATIC
    speed = np.where(is_agent, np.hypot(vel0[sel, 0], vel0[sel, 1]), 0.0)
    heading = boxes0[sel, 2]
    vel_angle = np.arctan2(vel0[sel, 1], vel0[sel, 0])
    forward = np.abs(_normalize_angle(heading - vel_angle)) < np.pi / 2
    track_heading = np.where(forward, heading, _normalize_angle(heading + np.pi))
    dxy = speed[:, None] * np.stack([np.cos(track_heading), np.sin(track_heading)], axis=1)
    held_t = (np.arange(num_steps + 1) // FORECAST_HOLD_STEPS) * FORECAST_HOLD_STEPS * dt
    shift = held_t[:, None, None] * dxy[None]  # (T, N, 2)
    corners = corners0[sel][None] + shift[:, :, None]
    centres = boxes0[sel, :2][None] + shift
    radius = 0.5 * np.hypot(boxes0[sel, 3], boxes0[sel, 4])
    first_speed = np.hypot(vel0[sel, 0], vel0[sel, 1])
    t_count = num_steps + 1
    bounds = np.searchsorted(owner[sel], np.arange(len(scenes) + 1))
    offsets = np.concatenate([[0], np.cumsum(counts)])
    out = []
    for i, (scene, scene_map) in enumerate(zip(scenes, scene_maps)):
        mine = slice(int(bounds[i]), int(bounds[i + 1]))
        n_i = mine.stop - mine.start
        route = set(scene.route_lane_ids)
        red0 = scene.traffic_light_red[0]
        red_ids = [lid for k, lid in enumerate(scene.traffic_light_lane_ids) if red0[k] and lid in route]
        red_geoms = np.array([scene_map.polygon_of(lid) for lid in red_ids], dtype=object)
        ego_poly = shapely.polygons(ego_box[i])
        red_lead = np.array([not shapely.within(ego_poly, g) for g in red_geoms], dtype=bool)
        obs = ScoringObservation(
            corners=np.ascontiguousarray(corners[:, mine]),
            centers=np.ascontiguousarray(centres[:, mine]),
            radius=np.broadcast_to(radius[mine], (t_count, n_i)).copy(),
            present=np.ones((t_count, n_i), dtype=bool),
            velocities=np.broadcast_to(dxy[None, mine], (t_count, n_i, 2)).copy(),
            first_speed=first_speed[mine].copy(),
            is_agent=is_agent[mine].copy(),
            ids=tuple(scene.object_ids[j - offsets[i]] for j in sel[mine]),
            red_geoms=red_geoms,
            red_active=np.ones((t_count, len(red_ids)), dtype=bool),
        )
        out.append(NavsimForecast(obs, speed[mine].copy(), heading[mine].copy(), red_lead))
    return out


def _lane_vertex_heading_error(lane: MapPolygon, xy: np.ndarray, heading: float) -> float:
    pts = lane.centerline
    k = int(np.argmin(np.sum((pts - xy) ** 2, axis=1) ** 0.5))
    return float(np.abs(_normalize_angle(vertex_headings(pts)[k] - heading)))


def navsim_starting_lane(
    scene: ScoringScene, scene_map: SceneMap, vehicle: VehicleParameters
) -> MapPolygon | None:
    """`_get_starting_lane`: see the module docstring; None when the route has no lanes."""
    by_id = {p.id: p for p in scene.map_polygons}
    route = [by_id[i] for i in scene.route_lane_ids if i in by_id and by_id[i].layer in LANE_LAYERS]
    ego = scene.ego_state
    rear = shapely.points(ego[0], ego[1])
    on = [
        p for p in route if p.centerline is not None and shapely.intersects(scene_map.polygon_of(p.id), rear)
    ]
    if on:
        errors = [_lane_vertex_heading_error(p, ego[:2], float(ego[2])) for p in on]
        return on[int(np.argmin(errors))]
    centre = shapely.points(*ego_centers(ego[None, :3], vehicle)[0])
    footprint = shapely.polygons(ego_corners(ego[None, :3], vehicle)[0])
    best, best_d = None, np.inf
    for p in route:
        geom = scene_map.polygon_of(p.id)
        if shapely.contains(geom, centre):
            return p
        d = float(shapely.distance(geom, footprint))
        if d < best_d:
            best, best_d = p, d
    return best


def _point_segment_distance(p: np.ndarray, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Distance (...,) from points p (..., 2) to segments a-b (..., 2)."""
    # x and y written out: reductions over a length-2 axis cost more than the arithmetic here.
    d = b - a
    pa = p - a
    num = pa[..., 0] * d[..., 0] + pa[..., 1] * d[..., 1]
    t = np.clip(num / np.maximum(d[..., 0] * d[..., 0] + d[..., 1] * d[..., 1], 1e-300), 0.0, 1.0)
    return np.hypot(a[..., 0] + t * d[..., 0] - p[..., 0], a[..., 1] + t * d[..., 1] - p[..., 1])


def rectangle_distance(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Euclidean distance (...,) between rectangles a (..., 4, 2) and b (..., 4, 2) (broadcast); 0 when they
    overlap or touch. Disjoint convex polygons are closest at a vertex of one and an edge of the other."""
    a, b = np.broadcast_arrays(a, b)
    ea, eb = np.roll(a, -1, axis=-2), np.roll(b, -1, axis=-2)
    # (..., 4 vertices, 4 edges) both ways.
    d1 = _point_segment_distance(a[..., :, None, :], b[..., None, :, :], eb[..., None, :, :])
    d2 = _point_segment_distance(b[..., :, None, :], a[..., None, :, :], ea[..., None, :, :])
    d = np.minimum(d1.min(axis=(-1, -2)), d2.min(axis=(-1, -2)))
    return np.where(rectangles_intersect(a, b), 0.0, d)


#: Row 4 i + j of the vertex-edge tables pairs vertex i of one rectangle with edge j -> j + 1 of the other.
_EDGE_OF_ROW = np.tile(np.arange(4), 4)
_VERTEX_OF_ROW = np.repeat(np.arange(4), 4)
_NEXT_VERTEX = np.array([1, 2, 3, 0])


def _vertex_edge_offsets(
    px: np.ndarray, py: np.ndarray, qx: np.ndarray, qy: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Offsets (16, K) (x, y) from each of the 4 vertices p (4, K) of K rectangles to its foot on each
    edge q[j] -> q[j + 1] of the other rectangles q (4, K) (row 4 i + j), by `_point_segment_distance`'s
    formula element for element. The pair axis is last so that every operand is a contiguous row
    gather and the per-pair minima reduce over the first axis (numpy's reductions along a short last
    axis cost several times more)."""
    dx, dy = qx[_NEXT_VERTEX] - qx, qy[_NEXT_VERTEX] - qy  # (4 edges, K)
    den = np.maximum(dx * dx + dy * dy, 1e-300)[_EDGE_OF_ROW]
    ex, ey, dx, dy = qx[_EDGE_OF_ROW], qy[_EDGE_OF_ROW], dx[_EDGE_OF_ROW], dy[_EDGE_OF_ROW]
    vx, vy = px[_VERTEX_OF_ROW], py[_VERTEX_OF_ROW]
    t = np.clip(((vx - ex) * dx + (vy - ey) * dy) / den, 0.0, 1.0)
    return ex + t * dx - vx, ey + t * dy - vy


def rectangle_distance_pairs(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """`rectangle_distance` of K pairs a (K, 4, 2), b (K, 4, 2), bit for bit, for less work:

    - each edge's direction and squared length are computed once, not once per vertex (same operations
      on the same operands per element, so the same offsets); both directions (a's vertices on b's
      edges, b's on a's) run as one set of calls on 2K columns;
    - `hypot` runs only on the offsets whose squared length is within a relative 1e-12 of the pair's
      least: the others are longer by far more than hypot's rounding, so they cannot be the minimum
      (minima are exact, so the order in which they are taken does not matter);
    - the overlap test runs only where the circumscribed discs meet (elsewhere the boxes cannot touch).
    """
    k = len(a)
    ab = np.concatenate([a, b]).transpose(2, 1, 0)  # (2 coordinates, 4 vertices, 2K): a's, then b's
    ba = np.concatenate([b, a]).transpose(2, 1, 0)  # the other rectangle of each column
    ox, oy = _vertex_edge_offsets(
        np.ascontiguousarray(ab[0]),
        np.ascontiguousarray(ab[1]),
        np.ascontiguousarray(ba[0]),
        np.ascontiguousarray(ba[1]),
    )  # (16, 2K)
    sq = ox * ox + oy * oy
    least = sq.min(axis=0)
    least = np.minimum(least[:k], least[k:])
    # The absolute term keeps every candidate whose square underflowed.
    limit = least * (1.0 + 1e-12) + 1e-280
    cand = sq <= np.concatenate([limit, limit])
    h = np.full(sq.shape, np.inf)
    h[cand] = np.hypot(ox[cand], oy[cand])
    d = h.min(axis=0)
    d = np.minimum(d[:k], d[k:])
    ax, ay, bx, by = a[..., 0], a[..., 1], b[..., 0], b[..., 1]
    ca_x, ca_y = 0.5 * (ax[:, 0] + ax[:, 2]), 0.5 * (ay[:, 0] + ay[:, 2])
    cb_x, cb_y = 0.5 * (bx[:, 0] + bx[:, 2]), 0.5 * (by[:, 0] + by[:, 2])
    reach = 0.5 * (
        np.hypot(ax[:, 0] - ax[:, 2], ay[:, 0] - ay[:, 2])
        + np.hypot(bx[:, 0] - bx[:, 2], by[:, 0] - by[:, 2])
    )
    near = np.flatnonzero(np.hypot(ca_x - cb_x, ca_y - cb_y) <= reach + 1e-6 * (1.0 + reach))
    if len(near):
        d[near[rectangles_intersect(a[near], b[near])]] = 0.0
    return d


def vertex_paths_batch(
    centerlines: Sequence[np.ndarray], laterals: Sequence[float]
) -> list[list[VertexPath]]:
    """Per centerline c (K_g, 2): `[VertexPath(c, vertex_headings(c))] + [that.offset(lat) for lat in
    laterals]`, bit for bit, every centerline's headings, offsets and arc lengths in one set of numpy calls
    (rows padded at the tail, `polyline.padded_points`; elementwise or along the vertex axis in order).
    A centerline whose own or offset vertices have a consecutive duplicate gets the per-path code."""
    pts, counts = padded_points([np.asarray(c, dtype=np.float64) for c in centerlines])
    rows = np.arange(len(pts))
    d = np.diff(pts, axis=1)
    h = np.arctan2(d[..., 1], d[..., 0])  # (G, K - 1)
    head = np.concatenate([h, h[:, -1:]], axis=1)
    head[rows, counts - 1] = h[rows, counts - 2]  # vertex_headings: the last repeats the one before
    ok = distinct_vertices(pts, counts) & (counts >= 2)
    head = np.unwrap(head, axis=1)  # the centerline VertexPath's headings
    normal = np.stack([np.cos(head + np.pi / 2), np.sin(head + np.pi / 2)], axis=-1)
    shifted = [pts + lat * normal for lat in laterals]
    for off in shifted:
        ok &= distinct_vertices(off, counts)
    # An offset VertexPath unwraps the (already unwrapped) headings again: the same call, the same bits.
    head_off = np.unwrap(head, axis=1)
    lines = [polylines_batch(p, counts) for p in [pts, *shifted]]
    out = []
    for g, k in enumerate(counts.tolist()):
        if not ok[g]:
            centre = VertexPath(centerlines[g], vertex_headings(np.asarray(centerlines[g], dtype=np.float64)))
            out.append([centre] + [centre.offset(lat) for lat in laterals])
            continue
        paths = [_vertex_path(lines[0][g], pts[g, :k], head[g, :k])]
        paths += [
            _vertex_path(lines[j][g], shifted[j - 1][g, :k], head_off[g, :k]) for j in range(1, len(lines))
        ]
        out.append(paths)
    return out


def _vertex_path(line: Polyline, points: np.ndarray, headings: np.ndarray) -> VertexPath:
    """A `VertexPath` from its parts (distinct vertices, unwrapped headings), as its constructor sets them."""
    path = object.__new__(VertexPath)
    path.line, path.points, path.headings = line, points, headings
    path.s, path.length = line.s, line.length
    return path


def substrings_batch(paths: Sequence[VertexPath], start: np.ndarray, end: np.ndarray) -> list[np.ndarray]:
    """`[paths[g].substring(start[g], end[g]) for g]`, bit for bit: the vertex tests and the end-point
    interpolation (`Polyline.interpolate`'s segment choice and formula) of every path in one set of numpy
    calls on the paths padded to one vertex count (arc length inf past a path's end)."""
    k_max = max(len(p.s) for p in paths)
    s = np.full((len(paths), k_max), np.inf)
    xy = np.zeros((len(paths), k_max, 2))
    seg_len = np.ones((len(paths), k_max - 1))
    for g, p in enumerate(paths):
        s[g, : len(p.s)], xy[g, : len(p.s)] = p.s, p.line.points
        seg_len[g, : len(p.s) - 1] = p.line.seg_len
    length = np.array([p.length for p in paths])
    lo = np.clip(np.asarray(start, dtype=np.float64), 0.0, length)
    hi = np.clip(np.asarray(end, dtype=np.float64), 0.0, length)
    inside = (lo[:, None] <= s) & (s <= hi[:, None])
    n_inside = np.count_nonzero(inside, axis=1)
    strict = (s > lo[:, None]) & (s < hi[:, None])
    # Polyline.interpolate at lo and hi: segment #(s <= q) - 1, clipped to the path's segments.
    q = np.stack([lo, hi], axis=1)  # (G, 2)
    n_seg = np.array([len(p.s) - 1 for p in paths])
    i = np.clip(np.count_nonzero(s[:, None, :] <= q[..., None], axis=2) - 1, 0, (n_seg - 1)[:, None])
    rows = np.arange(len(paths))[:, None]
    frac = (q - s[rows, i]) / seg_len[rows, i]
    ends = xy[rows, i] + frac[..., None] * (xy[rows, i + 1] - xy[rows, i])  # (G, 2, 2)
    out = []
    for g, p in enumerate(paths):
        if n_inside[g] > 1:
            out.append(p.points[inside[g, : len(p.s)]])
        else:
            mid = p.points[strict[g, : len(p.s)]]
            out.append(np.concatenate([ends[g, :1], mid, ends[g, 1:]]))
    return out
