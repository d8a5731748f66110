"""Per-scene map index: shapely polygons by layer, point-in-layer queries and the route centerline."""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass
from operator import attrgetter

import numpy as np
import shapely

from superad_eval.geos_linear import line_locate_points, point_segment_distances
from superad_eval.types import DRIVABLE_LAYERS, LANE_LAYERS, MapLayer, ScoringScene

_LAYER_CODES = {layer: i for i, layer in enumerate(MapLayer)}
#: Per layer code: whether the layer is a lane layer / a drivable layer.
_IS_LANE = np.array([layer in LANE_LAYERS for layer in MapLayer], dtype=bool)
_IS_DRIVABLE = np.array([layer in DRIVABLE_LAYERS for layer in MapLayer], dtype=bool)


@dataclass(frozen=True)
class AreaFlags:
    """Per-step ego-area flags (NAVSIM `_calculate_ego_area`), arrays of shape (P, T)."""

    multiple_lanes: np.ndarray
    """Corners touch more than one lane / lane connector and no single one holds all four."""
    non_drivable: np.ndarray
    """Some corner lies in no roadblock / intersection / carpark polygon."""
    oncoming: np.ndarray
    """The box centre lies in no on-route lane / lane connector."""
    center_in_intersection: np.ndarray
    """The box centre lies in an intersection polygon (DDC, LK exclusions)."""
    rear_axle_in_intersection: np.ndarray
    """The rear axle lies in an intersection polygon (TTC)."""


class SceneMap:
    """Map polygons of one scene (within the map radius of the ego), indexed for vectorised queries."""

    def __init__(self, scene: ScoringScene, map_radius: float = 100.0) -> None:
        _build_maps([self], [scene], map_radius)

    def polygon_of(self, map_id: str) -> shapely.Polygon:
        """The polygon with this id (whether or not inside the map radius); KeyError naming it if absent."""
        if map_id in self._by_id:
            return self.geoms[self._by_id[map_id]]
        if map_id in self._all_ids:
            return shapely.polygons(self._all_ids[map_id].exterior)
        raise KeyError(f"ScoringScene {self.token!r}: no map polygon with id {map_id!r}")

    def points_in_polygons(self, xy: np.ndarray) -> np.ndarray:
        """bool (M, G): point m lies strictly inside polygon g (boundary excluded, like
        `shapely.vectorized.contains`); xy (M, 2)."""
        return _points_in_polygons([self], np.zeros(1, dtype=np.int64), xy[None])[0]

    def area_flags(self, corners: np.ndarray, centers: np.ndarray, rear_axles: np.ndarray) -> AreaFlags:
        """Ego-area flags from corners (P, T, 4, 2), box centres (P, T, 2) and rear axles (P, T, 2)."""
        return area_flags_batch([self], np.zeros(len(centers), dtype=np.int64), corners, centers, rear_axles)

    def progress(self, xy: np.ndarray) -> np.ndarray:
        """Arc length (...,) of the nearest centerline point to each point xy (..., 2)."""
        return centerline_progress_batch([self], np.zeros(1, dtype=np.int64), xy[None])[0]

    def centerline_distance(self, xy: np.ndarray) -> np.ndarray:
        """Euclidean distance (...,) from points xy (..., 2) to the centerline polyline."""
        return centerline_distance_batch([self], np.zeros(1, dtype=np.int64), xy[None])[0]


def scene_maps(scenes: Sequence[ScoringScene], map_radius: float = 100.0) -> list[SceneMap]:
    """`SceneMap(scene, map_radius)` of every scene, each shapely step run once for all of them (every
    geometry and value is computed polygon by polygon, so these are the maps one scene at a time gives;
    on any error the scenes are built one at a time, which raises it as `SceneMap` does)."""
    maps = [SceneMap.__new__(SceneMap) for _ in scenes]
    try:
        _build_maps(maps, scenes, map_radius)
    except Exception:  # rebuilt one by one below, which raises the scene's own error
        if len(scenes) <= 1:
            raise
        return [SceneMap(sc, map_radius) for sc in scenes]
    return maps


def _build_maps(maps: Sequence[SceneMap], scenes: Sequence[ScoringScene], map_radius: float) -> None:
    """Fill `maps[i]` with the index of `scenes[i]` (`SceneMap.__init__`'s work for all scenes at once)."""
    polys = [list(sc.map_polygons) for sc in scenes]
    counts = np.array([len(p) for p in polys], dtype=np.int64)
    all_geoms = _polygons([p.exterior for ps in polys for p in ps])
    keep_all = np.zeros(len(all_geoms), dtype=bool)
    if len(all_geoms):
        invalid = ~shapely.is_valid(all_geoms)
        if invalid.any():
            ends = np.cumsum(counts)
            i = int(np.searchsorted(ends, np.flatnonzero(invalid)[0], side="right"))  # the first such scene
            bad = [polys[i][j].id for j in np.flatnonzero(invalid[ends[i] - counts[i] : ends[i]])[:5]]
            raise ValueError(
                f"ScoringScene {scenes[i].token!r}: invalid (self-intersecting?) map polygons {bad}"
            )
        ego = np.array([sc.ego_state[:2] for sc in scenes], dtype=np.float64)
        ego_xy = shapely.points(np.repeat(ego, counts, axis=0))
        keep_all = shapely.distance(all_geoms, ego_xy) <= map_radius
    kept = all_geoms[keep_all]
    shapely.prepare(kept)
    bounds_all = shapely.bounds(kept).reshape(-1, 4)
    is_box_all = _axis_aligned_boxes(kept)
    lines = _linestrings([sc.centerline for sc in scenes])
    shapely.prepare(lines)
    line_counts = shapely.get_num_coordinates(lines)
    line_starts = np.concatenate([[0], np.cumsum(line_counts)])
    coords = shapely.get_coordinates(lines)
    line_points = np.split(coords, line_starts[1:-1])
    # Every line's segments as views of one stack (the segments joining two lines are never viewed).
    segments = np.stack([coords[:-1], coords[1:]], axis=1)  # (sum K - 1, 2 ends, 2)
    kept_before = np.concatenate([[0], np.cumsum(keep_all)])
    lo = 0
    for i, (m, scene) in enumerate(zip(maps, scenes)):
        k = keep_all[lo : lo + counts[i]] if len(all_geoms) else np.zeros(0, dtype=bool)
        mine = [p for p, keep in zip(polys[i], k) if keep]
        first = int(kept_before[lo])
        rows = slice(first, first + len(mine))
        lo += int(counts[i])
        m.token = scene.token
        m.ids = tuple(p.id for p in mine)
        m.layers = np.array([_LAYER_CODES[p.layer] for p in mine], dtype=np.int64)
        # A scene without polygons keeps `_polygons`' empty array, as the one-scene build did.
        m.geoms = kept[rows] if counts[i] else np.zeros(0, dtype=object)
        m.bounds = bounds_all[rows].copy()
        route = set(scene.route_lane_ids)
        is_lane = _IS_LANE[m.layers]
        m.lane_mask = is_lane
        m.drivable_mask = _IS_DRIVABLE[m.layers]
        m.route_lane_mask = is_lane & np.array([j in route for j in m.ids], dtype=bool)
        m.intersection_mask = m.layers == _LAYER_CODES[MapLayer.INTERSECTION]
        m.is_box = is_box_all[rows].copy()
        m.centerline = lines[i]
        m.centerline_points = line_points[i]  # (K, 2), as GEOS holds them
        k0, k1 = int(line_starts[i]), int(line_starts[i + 1])
        m.centerline_segments = segments[k0 : max(k0, k1 - 1)]  # (K - 1, 2 ends, 2)
        m._by_id = {j: n for n, j in enumerate(m.ids)}
        m._all_ids = {p.id: p for p in scene.map_polygons}


def _linestrings(coords: Sequence[np.ndarray]) -> np.ndarray:
    """Object array (L,) of `shapely.linestrings(c)` of every coordinate array c (K_l, 2), one call."""
    arrays = [np.asarray(c, dtype=np.float64) for c in coords]
    which = np.repeat(np.arange(len(arrays)), [len(c) for c in arrays])
    return shapely.linestrings(np.concatenate(arrays), indices=which)


def _polygons(exteriors: Sequence[np.ndarray]) -> np.ndarray:
    """Object array (G,) of the polygons `shapely.polygons(exterior)` gives one ring at a time (rings
    closed where open), made by one shapely call for all rings."""
    if not exteriors:
        return np.zeros(0, dtype=object)
    rings = [np.asarray(e, dtype=np.float64) for e in exteriors]
    which = np.repeat(np.arange(len(rings)), [len(r) for r in rings])
    return shapely.polygons(shapely.linearrings(np.concatenate(rings), indices=which))


def _axis_aligned_boxes(geoms: np.ndarray) -> np.ndarray:
    """bool (G,): polygon g is an axis-aligned rectangle, so its interior is exactly the open box of its
    bounds: a hole-free ring of 4 vertices, each edge moving along x or along y alone."""
    out = np.zeros(len(geoms), dtype=bool)
    if not len(geoms):
        return out
    rings = shapely.get_exterior_ring(geoms)
    four = np.flatnonzero(
        (shapely.get_num_coordinates(rings) == 5) & (shapely.get_num_interior_rings(geoms) == 0)
    )
    if len(four):
        moves = np.diff(shapely.get_coordinates(rings[four]).reshape(-1, 5, 2), axis=1) != 0.0  # (G', 4, 2)
        out[four] = np.all(moves[..., 0] != moves[..., 1], axis=1)
    return out


def _centerlines(
    maps: Sequence[SceneMap], scene_of: np.ndarray, xy: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Each point's own centerline and the points, as shapely arrays shaped like xy (P, ..., 2) less
    its last axis."""
    lines = np.array([m.centerline for m in maps], dtype=object)[scene_of]
    lines = np.broadcast_to(lines.reshape((-1,) + (1,) * (xy.ndim - 2)), xy.shape[:-1])
    return lines, shapely.points(xy)


def centerline_progress_batch(maps: Sequence[SceneMap], scene_of: np.ndarray, xy: np.ndarray) -> np.ndarray:
    """`SceneMap.progress` of points xy (P, ..., 2), row p measured on `maps[scene_of[p]]`: GEOS's
    `line_locate_point` floats (`line_locate_points`), without a shapely point per query."""
    per_row = int(np.prod(xy.shape[1:-1], dtype=np.int64))
    line_of = np.repeat(np.asarray(scene_of, dtype=np.int64), per_row)
    got = line_locate_points([m.centerline_points for m in maps], line_of, xy.reshape(-1, 2))
    return got.reshape(xy.shape[:-1])


def centerline_distance_batch(maps: Sequence[SceneMap], scene_of: np.ndarray, xy: np.ndarray) -> np.ndarray:
    """`SceneMap.centerline_distance` of points xy (P, ..., 2), row p measured on `maps[scene_of[p]]`."""
    return shapely.distance(*_centerlines(maps, scene_of, xy))


#: Points whose numpy centerline distance is this close (m) to the limit are decided by GEOS. The numpy
#: distance follows GEOS's formula and is off by rounding only (~1e-13 m at map scale), far inside it.
_DISTANCE_SLACK = 1e-6
#: Elements (points x segments) per chunk of `centerline_beyond_batch`, bounding its memory.
_DISTANCE_CHUNK = 1 << 21


def centerline_beyond_batch(
    maps: Sequence[SceneMap], scene_of: np.ndarray, xy: np.ndarray, limit: float
) -> np.ndarray:
    """bool (P, T): `centerline_distance_batch(maps, scene_of, xy) > limit` for points xy (P, T, 2).

    Only the comparison is needed (lane keeping), so the distance is computed in numpy (GEOS's
    point-to-segment formula, minimum over the segments) and the few points within `_DISTANCE_SLACK`
    of the limit, or not finite, are measured by GEOS itself: the same answers without building a
    shapely point per (proposal, step).
    """
    p, t = xy.shape[:2]
    out = np.zeros((p, t), dtype=bool)
    if p == 0 or t == 0:
        return out
    k_max = max(len(m.centerline_segments) for m in maps)
    seg = np.full((len(maps), k_max, 2, 2), np.nan)
    for i, m in enumerate(maps):
        seg[i, : len(m.centerline_segments)] = m.centerline_segments
    dist = np.empty((p, t))
    step = max(1, _DISTANCE_CHUNK // max(1, t * k_max))
    for lo in range(0, p, step):
        rows = slice(lo, min(lo + step, p))
        s = seg[scene_of[rows]][:, None]  # (p', 1, K, 2, 2)
        ax, ay, bx, by = s[..., 0, 0], s[..., 0, 1], s[..., 1, 0], s[..., 1, 1]  # (p', 1, K)
        px, py = xy[rows, :, None, 0], xy[rows, :, None, 1]  # (p', T, 1)
        dist[rows] = point_segment_distances(px, py, ax, ay, bx, by)[0].min(axis=-1)
    out = dist > limit
    unsure = ~(np.abs(dist - limit) > _DISTANCE_SLACK)  # NaN included
    if unsure.any():
        pi, ti = np.nonzero(unsure)
        lines = np.array([m.centerline for m in maps], dtype=object)[scene_of[pi]]
        out[pi, ti] = shapely.distance(lines, shapely.points(xy[pi, ti])) > limit
    return out


def _padded(maps: Sequence[SceneMap], values: Callable[[SceneMap], np.ndarray], fill: object) -> np.ndarray:
    """(S, G_max, ...) stack of a per-polygon array of every map, padded with `fill`."""
    g_max = max(len(m.geoms) for m in maps)
    first = values(maps[0])
    out = np.full((len(maps), g_max) + first.shape[1:], fill, dtype=first.dtype)
    for i, m in enumerate(maps):
        out[i, : len(m.geoms)] = values(m)
    return out


def _points_in_polygons(maps: Sequence[SceneMap], scene_of: np.ndarray, xy: np.ndarray) -> np.ndarray:
    """bool (P, M, G_max): point xy[p, m] lies strictly inside polygon g of map `scene_of[p]` (padding
    polygons contain nothing); xy (P, M, 2).

    A numpy bounding-box test (strict, as the interior is) decides every pair with an axis-aligned
    rectangle (`SceneMap.is_box`: its interior is that open box) and leaves only nearby pairs of other
    polygons, which go to the prepared polygons' `contains_xy` in one call for every map.
    """
    g_max = max(len(m.geoms) for m in maps)
    if g_max == 0 or xy.shape[1] == 0:
        return np.zeros(xy.shape[:2] + (g_max,), dtype=bool)
    bounds = _padded(maps, lambda m: m.bounds, np.nan)[scene_of]  # (P, G, 4); NaN compares False
    x, y = xy[..., 0, None], xy[..., 1, None]  # (P, M, 1)
    b = bounds[:, None]  # (P, 1, G, 4)
    near = (x > b[..., 0]) & (x < b[..., 2]) & (y > b[..., 1]) & (y < b[..., 3])
    if all(m.is_box.all() for m in maps):
        return near
    box = _padded(maps, lambda m: m.is_box, False)[scene_of][:, None]  # (P, 1, G)
    out = near & box
    pi, mi, gi = np.nonzero(near & ~box)
    if len(pi):
        geoms = _padded(maps, lambda m: m.geoms, None)
        out[pi, mi, gi] = shapely.contains_xy(geoms[scene_of[pi], gi], xy[pi, mi, 0], xy[pi, mi, 1])
    return out


def _point_bits(maps: Sequence[SceneMap], scene_of: np.ndarray, x: np.ndarray, y: np.ndarray) -> np.ndarray:
    """`_bit_sets(_points_in_polygons(maps, scene_of, xy))` (P, M) for maps of at most 64 polygons and
    points x, y (P, M): the same containment tests, built one polygon at a time, so each comparison
    runs along the points (a trailing polygon axis of a few entries makes every numpy loop short)."""
    g_max = max(len(m.geoms) for m in maps)
    dtype = np.dtype(f"<u{next(w for w in (1, 2, 4, 8) if g_max <= 8 * w)}")
    bits = np.zeros(x.shape, dtype=dtype)
    if g_max == 0 or x.shape[1] == 0:
        return bits
    bounds = _padded(maps, lambda m: m.bounds, np.nan)[scene_of][:, :, :, None]  # (P, G, 4, 1)
    is_box = _padded(maps, lambda m: m.is_box, False)[scene_of]  # (P, G)
    geoms = None if is_box.all() else _padded(maps, lambda m: m.geoms, None)
    inside, cmp = np.empty(x.shape, dtype=bool), np.empty(x.shape, dtype=bool)
    for g in range(g_max):
        b = bounds[:, g]  # (P, 4, 1); NaN (padding) compares False
        np.greater(x, b[:, 0], out=inside)
        inside &= np.less(x, b[:, 2], out=cmp)
        inside &= np.greater(y, b[:, 1], out=cmp)
        inside &= np.less(y, b[:, 3], out=cmp)
        if geoms is not None and not is_box[:, g].all():
            pi, mi = np.nonzero(inside & ~is_box[:, g, None])
            if len(pi):
                inside[pi, mi] = shapely.contains_xy(geoms[scene_of[pi], g], x[pi, mi], y[pi, mi])
        bits |= inside.view(np.uint8).astype(dtype) << dtype.type(g)
    return bits


def _class_bits(maps: Sequence[SceneMap], scene_of: np.ndarray, name: str) -> np.ndarray:
    """(P, 1): the bit set (`_bit_sets` width) of the polygons of mask `name` (e.g. ``"lane_mask"``)
    of each row's map."""
    return _bit_sets(_padded(maps, attrgetter(name), False))[scene_of][:, None]


def area_flags_batch(
    maps: Sequence[SceneMap],
    scene_of: np.ndarray,
    corners: np.ndarray,
    centers: np.ndarray,
    rear_axles: np.ndarray,
) -> AreaFlags:
    """`SceneMap.area_flags` of proposals from several scenes at once: proposal p (corners (P, T, 4, 2),
    centres and rear axles (P, T, 2)) is measured on `maps[scene_of[p]]`.

    With at most 64 polygons per map, each point's polygons are one bit set (`_point_bits`) and every
    flag is a few elementwise bit operations; the polygon-axis form (`_area_flags_dense`, the
    reference of tests/eval/test_exact_speedups.py) serves larger maps."""
    p, t = centers.shape[:2]
    g_max = max(len(m.geoms) for m in maps)
    if g_max > 64:
        pts = np.concatenate([corners, centers[:, :, None], rear_axles[:, :, None]], axis=2).reshape(p, -1, 2)
        inside = _points_in_polygons(maps, scene_of, pts).reshape(p, t, 6, -1)
        masks = [
            _padded(maps, attrgetter(name), False)[scene_of][:, None]  # (P, 1, G)
            for name in ("lane_mask", "drivable_mask", "route_lane_mask", "intersection_mask")
        ]
        return _area_flags_dense(inside, *masks)
    xy = np.empty((2, p, t, 6))  # the six points of each step, x and y planes
    xy[:, :, :, :4] = np.moveaxis(corners, -1, 0)
    xy[:, :, :, 4] = np.moveaxis(centers, -1, 0)
    xy[:, :, :, 5] = np.moveaxis(rear_axles, -1, 0)
    bits = _point_bits(maps, scene_of, xy[0].reshape(p, -1), xy[1].reshape(p, -1)).reshape(p, t, 6)
    names = ("lane_mask", "drivable_mask", "route_lane_mask", "intersection_mask")
    return _flags_from_bits(bits, *(_class_bits(maps, scene_of, n) for n in names))


def _area_flags_bits(
    inside: np.ndarray, lane: np.ndarray, drivable: np.ndarray, route: np.ndarray, isec: np.ndarray
) -> AreaFlags:
    """`_area_flags_dense` for G <= 64 polygons, each point's polygons and each class as bit sets."""
    return _flags_from_bits(_bit_sets(inside), *(_bit_sets(m) for m in (lane, drivable, route, isec)))


def _flags_from_bits(
    bits: np.ndarray, lane: np.ndarray, drivable: np.ndarray, route: np.ndarray, isec: np.ndarray
) -> AreaFlags:
    """The flags from each point's polygon bit set (P, T, 6) and the classes' bit sets (P, 1)."""
    p, t = bits.shape[:2]
    c0, c1, c2, c3 = (bits[:, :, k] & lane for k in range(4))  # each corner's lane polygons
    touched = c0 | c1 | c2 | c3
    # More than one lane touched (two or more bits set) and no lane holding all four corners.
    multiple = ((touched & (touched - touched.dtype.type(1))) != 0) & ((c0 & c1 & c2 & c3) == 0)
    non_drivable = np.zeros((p, t), dtype=bool)
    for k in range(4):
        non_drivable |= (bits[:, :, k] & drivable) == 0
    centre, rear = bits[:, :, 4], bits[:, :, 5]
    return AreaFlags(multiple, non_drivable, (centre & route) == 0, (centre & isec) != 0, (rear & isec) != 0)


def _bit_sets(b: np.ndarray) -> np.ndarray:
    """Unsigned integers (...,) with bit g set where b[..., g] (G <= 64 booleans): the smallest of
    uint8 .. uint64 that holds G bits."""
    g = b.shape[-1]
    width = next(w for w in (1, 2, 4, 8) if g <= 8 * w)
    packed = np.packbits(b, axis=-1, bitorder="little")  # (..., ceil(G / 8)) bytes, bit g of byte g // 8
    if packed.shape[-1] < width:
        pad = np.zeros(packed.shape[:-1] + (width - packed.shape[-1],), dtype=np.uint8)
        packed = np.concatenate([packed, pad], axis=-1)
    return np.ascontiguousarray(packed).view(np.dtype(f"<u{width}"))[..., 0]


def _area_flags_dense(
    inside: np.ndarray, lane: np.ndarray, drivable: np.ndarray, route: np.ndarray, isec: np.ndarray
) -> AreaFlags:
    """The flags from `inside` (P, T, 6 points, G) and the polygon classes (P, 1, G), reduced over the
    polygon axis."""
    corner_in = inside[:, :, :4]  # (P, T, 4, G)
    lane_counts = (corner_in & lane[:, :, None]).sum(axis=2)  # (P, T, G): 0 off the lanes
    multiple = ((lane_counts > 0).sum(axis=-1) > 1) & ~(lane_counts == 4).any(axis=-1)
    corner_drivable = (corner_in & drivable[:, :, None]).any(axis=-1)  # (P, T, 4)
    non_drivable = ~corner_drivable.all(axis=-1)
    center_in = inside[:, :, 4]
    oncoming = ~(center_in & route).any(axis=-1)
    center_isec = (center_in & isec).any(axis=-1)
    rear_isec = (inside[:, :, 5] & isec).any(axis=-1)
    return AreaFlags(multiple, non_drivable, oncoming, center_isec, rear_isec)
