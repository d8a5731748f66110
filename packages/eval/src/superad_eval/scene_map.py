"""Per-scene map index: shapely polygons by layer, point-in-layer queries and the route centerline."""

from __future__ import annotations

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
        `shapely.vectorized.contains`); xy (M, 2).

        A numpy bounding-box test leaves only nearby points for the prepared-polygon `contains_xy`.
        """
        out = np.zeros((len(xy), len(self.geoms)), dtype=bool)
        if len(self.geoms) == 0 or len(xy) == 0:
            return out
        x, y = xy[:, 0], xy[:, 1]
        for g, (x0, y0, x1, y1) in enumerate(self.bounds):
            near = np.flatnonzero((x > x0) & (x < x1) & (y > y0) & (y < y1))
            if len(near):
                out[near, g] = shapely.contains_xy(self.geoms[g], x[near], y[near])
        return out

    def area_flags(self, corners: np.ndarray, centers: np.ndarray, rear_axles: np.ndarray) -> AreaFlags:
        """Ego-area flags from corners (P, T, 4, 2), box centres (P, T, 2) and rear axles (P, T, 2)."""
        p, t = centers.shape[:2]
        g = len(self.geoms)
        pts = np.concatenate([corners, centers[:, :, None], rear_axles[:, :, None]], axis=2).reshape(-1, 2)
        inside = self.points_in_polygons(pts).reshape(p, t, 6, g)
        corner_in = inside[:, :, :4]  # (P, T, 4, G)
        lane_counts = corner_in[..., self.lane_mask].sum(axis=2)  # (P, T, n_lanes)
        multiple = ((lane_counts > 0).sum(axis=-1) > 1) & ~(lane_counts == 4).any(axis=-1)
        corner_drivable = corner_in[..., self.drivable_mask].any(axis=-1)  # (P, T, 4)
        non_drivable = ~corner_drivable.all(axis=-1)
        center_in = inside[:, :, 4]
        oncoming = ~center_in[..., self.route_lane_mask].any(axis=-1)
        center_isec = center_in[..., self.intersection_mask].any(axis=-1)
        rear_isec = inside[:, :, 5][..., self.intersection_mask].any(axis=-1)
        return AreaFlags(multiple, non_drivable, oncoming, center_isec, rear_isec)

    def progress(self, xy: np.ndarray) -> np.ndarray:
        """Arc length (...,) of the nearest centerline point to each point xy (..., 2)."""
        flat = xy.reshape(-1, 2)
        return shapely.line_locate_point(self.centerline, shapely.points(flat)).reshape(xy.shape[:-1])

    def centerline_distance(self, xy: np.ndarray) -> np.ndarray:
        """Euclidean distance (...,) from points xy (..., 2) to the centerline polyline."""
        flat = xy.reshape(-1, 2)
        return shapely.distance(self.centerline, shapely.points(flat)).reshape(xy.shape[:-1])
