"""Learning targets in the t = 0 ego frame: the BEV semantic raster, agent boxes and vector map."""

from __future__ import annotations

import cv2
import numpy as np
import shapely

from superad_contracts import BEVGrid
from superad_scenes.geometry import poses_to_local, resample
from superad_scenes.ragged import local_many, split_like
from superad_scenes.roadmap import RoadMap

ROAD, WALKWAY, CENTERLINE, STATIC, VEHICLE, PEDESTRIAN = 1, 2, 3, 4, 5, 6


def _cv_points(grid: BEVGrid, rings: list[np.ndarray]) -> list[np.ndarray]:
    """Each ego-frame ring ``(n, 2)`` as cv2 fixed-point (shift 4) int32 drawing coordinates.

    The rings go through the conversion as one array: it is elementwise, so every point gets the bits it
    would get alone, for one set of numpy calls instead of one per ring."""
    if not rings:
        return []
    return split_like(np.round(grid.ego_to_cv(np.concatenate(rings)) * 16).astype(np.int32), rings)


def _fill(raster: np.ndarray, grid: BEVGrid, rings: list[np.ndarray], value: int) -> None:
    # One fillPoly call per ring: given several contours, fillPoly fills by parity, so where two rings
    # overlap (a crosswalk over its roadblock, two boxes) the overlap would come out as a hole.
    for pts in _cv_points(grid, [ring for ring in rings if len(ring) >= 3]):
        cv2.fillPoly(raster, [pts], int(value), lineType=cv2.LINE_8, shift=4)


def _box_rings(boxes: np.ndarray) -> list[np.ndarray]:
    from superad_scenes.geometry import box_corners

    if len(boxes) == 0:
        return []
    c = box_corners(boxes[:, 0], boxes[:, 1], boxes[:, 2], boxes[:, 3], boxes[:, 4])
    return list(c)


def _road_rings(rmap: RoadMap, pose: np.ndarray) -> list[np.ndarray]:
    """Ego-frame outlines of the road surface: roadblocks, intersections, carparks, crosswalks."""
    road = [rb.outline for rb in rmap.roadblocks.values()]
    road += [a.outline for a in rmap.areas if a.kind in ("intersection", "carpark", "crosswalk")]
    return local_many(road, pose)


def road_surface(rmap: RoadMap, pose: np.ndarray, grid: BEVGrid) -> np.ndarray:
    """bool ``(H, W)``: the road class's surface before anything paints over it (centerlines, objects)."""
    r = np.zeros(grid.shape, np.uint8)
    _fill(r, grid, _road_rings(rmap, pose), 1)
    return r.astype(bool)


def bev_semantic(
    rmap: RoadMap,
    pose: np.ndarray,
    grid: BEVGrid,
    boxes_ego: np.ndarray,
    types: list[str],
    centerline_width: float = 0.5,
    road_out: np.ndarray | None = None,
) -> np.ndarray:
    """int64 ``(H, W)`` raster of the 7 classes (later classes paint over earlier) around global ``pose``.

    ``boxes_ego``: ``(N, 5)`` object boxes (x, y, heading, length, width) in the ego frame at t = 0;
    ``centerline_width``: metres the lane centerlines are painted with (at least one pixel);
    ``road_out``: optional bool ``(H, W)`` array that receives ``road_surface(rmap, pose, grid)`` from the
    same pass (the road class is painted first, onto an empty raster, so the raster then is that surface).
    """
    r = np.zeros(grid.shape, np.uint8)
    _fill(r, grid, _road_rings(rmap, pose), ROAD)
    if road_out is not None:
        if road_out.shape != grid.shape or road_out.dtype != bool:
            raise ValueError(
                f"bev_semantic: road_out must be bool {grid.shape}, got {road_out.dtype} {road_out.shape}"
            )
        road_out[...] = r.astype(bool)
    walkways = [a.outline for a in rmap.areas if a.kind == "walkway"]
    _fill(r, grid, local_many(walkways, pose), WALKWAY)
    thick = max(1, int(round(centerline_width / grid.resolution)))
    centerlines = local_many([lane.centerline for lane in rmap.lanes.values()], pose)
    cv2.polylines(r, _cv_points(grid, centerlines), False, CENTERLINE, thick, cv2.LINE_8, shift=4)
    for cls, kinds in (
        (STATIC, ("traffic_cone", "barrier")),
        (VEHICLE, ("vehicle",)),
        (PEDESTRIAN, ("pedestrian",)),
    ):
        # The boxes of these kinds in their order (the rows np.isin picked, without its set machinery).
        m = [i for i, t in enumerate(types) if t in kinds]
        _fill(r, grid, _box_rings(boxes_ego[m]), cls)
    return r.astype(np.int64)


def agent_targets(
    boxes_ego: np.ndarray, types: list[str], grid: BEVGrid, max_agents: int
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(boxes (A, 5) float32, mask (A,), labels (A,)) of vehicles and pedestrians inside the grid, nearest
    first (distance of the box centre to the rear axle)."""
    boxes = np.zeros((max_agents, 5), np.float32)
    mask = np.zeros(max_agents, bool)
    labels = np.zeros(max_agents, np.int64)
    # The type test, the grid test and the distances of all boxes at once (comparisons and an
    # elementwise hypot: the values of one box at a time), then the same sort.
    inside = grid.contains(boxes_ego[:, :2]).tolist() if len(types) else []
    dist = np.hypot(boxes_ego[:, 0], boxes_ego[:, 1]).tolist() if len(types) else []
    keep = [i for i, t in enumerate(types) if t in ("vehicle", "pedestrian") and inside[i]]
    keep.sort(key=lambda i: (dist[i], i))
    keep = keep[:max_agents]
    if keep:
        boxes[: len(keep)] = boxes_ego[keep]
        mask[: len(keep)] = True
        labels[: len(keep)] = [0 if types[i] == "vehicle" else 1 for i in keep]
    return boxes, mask, labels


def _ragged(make, rings: list[np.ndarray]) -> np.ndarray:
    """``make`` (shapely.linestrings or shapely.linearrings) of each ``(n, 2)`` ring: one call on the
    rings concatenated, with the ring index of each row as shapely's ``indices``."""
    index = np.repeat(np.arange(len(rings)), [len(r) for r in rings])
    return make(np.concatenate(rings), indices=index)


def _clip_lines(lines: list[np.ndarray], box) -> list[np.ndarray]:
    """The pieces longer than 1 m of each polyline ``(n, 2)`` inside ``box``, in order."""
    lines = [line for line in lines if len(line) >= 2]
    if not lines:
        return []
    out = []
    for geom in shapely.intersection(_ragged(shapely.linestrings, lines), box):
        parts = getattr(geom, "geoms", [geom])
        for p in parts:
            if p.geom_type == "LineString" and p.length > 1.0:
                out.append(np.asarray(p.coords))
    return out


def map_elements(
    rmap: RoadMap, pose: np.ndarray, half_range: float, num: int, points: int
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Vectorised map (E, P, 2) float32 in the ego frame, labels (0 boundary, 1 divider) and mask.

    Road boundaries are the outline of the drivable surface (roadblocks, intersections, shoulders);
    lane dividers are the painted lines between lanes (dashed lane lines and the two-way centre line).
    Elements are clipped to the ego-centred square of half-size ``half_range`` and sorted nearest first.
    """
    # Each shapely call below runs on every geometry at once: the same GEOS operation per geometry as
    # one call each, without the per-object Python overhead.
    outlines = [rb.outline for rb in rmap.roadblocks.values()]
    outlines += [a.outline for a in rmap.areas if a.kind in ("intersection", "carpark")]
    box = shapely.box(-half_range, -half_range, half_range, half_range)
    boundaries = []
    if outlines:
        polys = shapely.polygons(_ragged(shapely.linearrings, local_many(outlines, pose)))
        # quad_segs=16 is Polygon.buffer's default (shapely.buffer's own is 8).
        near = shapely.buffer(polys[shapely.intersects(polys, box)], 0.05, quad_segs=16)
        if len(near):
            surface = shapely.union_all(near)
            rings = []
            for g in getattr(surface, "geoms", [surface]):
                rings.append(np.asarray(g.exterior.coords))
                rings += [np.asarray(i.coords) for i in g.interiors]
            boundaries = _clip_lines(rings, box)
    dividers = []
    for lane in rmap.lanes.values():
        if lane.is_connector:
            continue
        if lane.left_marking == "dashed" or (lane.left_marking == "double" and lane.direction == "forward"):
            dividers.append(lane.left_boundary)
    dividers = _clip_lines(local_many(dividers, pose), box)
    elems = [(e, 0) for e in boundaries] + [(e, 1) for e in dividers]
    elems.sort(key=lambda el: float(np.min(np.hypot(el[0][:, 0], el[0][:, 1]))))
    elems = elems[:num]
    pl = np.zeros((num, points, 2), np.float32)
    labels = np.zeros(num, np.int64)
    mask = np.zeros(num, bool)
    for k, (e, lab) in enumerate(elems):
        pl[k] = resample(e, points)
        labels[k] = lab
        mask[k] = True
    return pl, labels, mask


def trajectory_local(ego_future: np.ndarray, pose: np.ndarray) -> np.ndarray:
    """Future rear-axle poses ``(8, 3)`` in the ego frame of ``pose``, float32."""
    return poses_to_local(ego_future[:, :3], pose).astype(np.float32)
