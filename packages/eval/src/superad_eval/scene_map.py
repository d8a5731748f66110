"""Per-scene map index: shapely polygons by layer, point-in-layer queries and the route centerline."""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np
import shapely

from superad_eval.types import DRIVABLE_LAYERS, LANE_LAYERS, MapLayer, ScoringScene

_LAYER_CODES = {layer: i for i, layer in enumerate(MapLayer)}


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
        ego_xy = shapely.points(scene.ego_state[0], scene.ego_state[1])
        polys = [p for p in scene.map_polygons]
        geoms = np.array([shapely.polygons(p.exterior) for p in polys], dtype=object)
        if len(geoms):
            invalid = ~shapely.is_valid(geoms)
            if invalid.any():
                bad = [polys[i].id for i in np.flatnonzero(invalid)[:5]]
                raise ValueError(
                    f"ScoringScene {scene.token!r}: invalid (self-intersecting?) map polygons {bad}"
                )
            keep = shapely.distance(geoms, ego_xy) <= map_radius
            polys = [p for p, k in zip(polys, keep) if k]
            geoms = geoms[keep]
        self.token = scene.token
        self.ids: tuple[str, ...] = tuple(p.id for p in polys)
        self.layers = np.array([_LAYER_CODES[p.layer] for p in polys], dtype=np.int64)
        self.geoms = geoms
        shapely.prepare(self.geoms)
        self.bounds = shapely.bounds(self.geoms).reshape(-1, 4)
        route = set(scene.route_lane_ids)
        is_lane = np.isin(self.layers, [_LAYER_CODES[x] for x in LANE_LAYERS])
        self.lane_mask = is_lane
        self.drivable_mask = np.isin(self.layers, [_LAYER_CODES[x] for x in DRIVABLE_LAYERS])
        self.route_lane_mask = is_lane & np.array([i in route for i in self.ids], dtype=bool)
        self.intersection_mask = self.layers == _LAYER_CODES[MapLayer.INTERSECTION]
        self.centerline = shapely.linestrings(scene.centerline)
        shapely.prepare(self.centerline)
        self._by_id = {i: k for k, i in enumerate(self.ids)}
        self._all_ids = {p.id: p for p in scene.map_polygons}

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


def _centerlines(
    maps: Sequence[SceneMap], scene_of: np.ndarray, xy: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Each point's own centerline and the points, as shapely arrays shaped like xy (P, ..., 2) less
    its last axis."""
    lines = np.array([m.centerline for m in maps], dtype=object)[scene_of]
    lines = np.broadcast_to(lines.reshape((-1,) + (1,) * (xy.ndim - 2)), xy.shape[:-1])
    return lines, shapely.points(xy)


def centerline_progress_batch(maps: Sequence[SceneMap], scene_of: np.ndarray, xy: np.ndarray) -> np.ndarray:
    """`SceneMap.progress` of points xy (P, ..., 2), row p measured on `maps[scene_of[p]]`."""
    return shapely.line_locate_point(*_centerlines(maps, scene_of, xy))


def centerline_distance_batch(maps: Sequence[SceneMap], scene_of: np.ndarray, xy: np.ndarray) -> np.ndarray:
    """`SceneMap.centerline_distance` of points xy (P, ..., 2), row p measured on `maps[scene_of[p]]`."""
    return shapely.distance(*_centerlines(maps, scene_of, xy))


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

    A numpy bounding-box test (strict, as the interior is) leaves only nearby (point, polygon) pairs,
    which go to the prepared polygons' `contains_xy` in one call for every map.
    """
    g_max = max(len(m.geoms) for m in maps)
    out = np.zeros(xy.shape[:2] + (g_max,), dtype=bool)
    if g_max == 0 or xy.shape[1] == 0:
        return out
    bounds = _padded(maps, lambda m: m.bounds, np.nan)[scene_of]  # (P, G, 4); NaN compares False
    x, y = xy[..., 0, None], xy[..., 1, None]  # (P, M, 1)
    b = bounds[:, None]  # (P, 1, G, 4)
    near = (x > b[..., 0]) & (x < b[..., 2]) & (y > b[..., 1]) & (y < b[..., 3])
    pi, mi, gi = np.nonzero(near)
    if len(pi):
        geoms = _padded(maps, lambda m: m.geoms, None)
        out[pi, mi, gi] = shapely.contains_xy(geoms[scene_of[pi], gi], xy[pi, mi, 0], xy[pi, mi, 1])
    return out


def area_flags_batch(
    maps: Sequence[SceneMap],
    scene_of: np.ndarray,
    corners: np.ndarray,
    centers: np.ndarray,
    rear_axles: np.ndarray,
) -> AreaFlags:
    """`SceneMap.area_flags` of proposals from several scenes at once: proposal p (corners (P, T, 4, 2),
    centres and rear axles (P, T, 2)) is measured on `maps[scene_of[p]]`."""
    p, t = centers.shape[:2]
    pts = np.concatenate([corners, centers[:, :, None], rear_axles[:, :, None]], axis=2).reshape(p, -1, 2)
    inside = _points_in_polygons(maps, scene_of, pts).reshape(p, t, 6, -1)
    g = inside.shape[-1]

    def mask(name: str) -> np.ndarray:  # (P, 1, G): the polygon class of each proposal's own map
        if g == 0:
            return np.zeros((p, 1, 0), dtype=bool)
        return _padded(maps, lambda m: getattr(m, name), False)[scene_of][:, None]

    lane, drivable = mask("lane_mask"), mask("drivable_mask")
    route, isec = mask("route_lane_mask"), mask("intersection_mask")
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
