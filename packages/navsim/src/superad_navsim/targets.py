"""Learning targets of a NAVSIM scene in the t = 0 ego frame, drawn from the nuPlan map and the boxes.

The BEV semantic raster follows NAVSIM's TransFuser target (`transfuser_features.py`,
`TransfuserConfig.bev_semantic_classes`), redrawn on our grid (docs/contracts.md: rows follow ego x,
columns ego y, both ascending) instead of TransFuser's forward-only 0.25 m frame:

| value | class | drawn from |
|---|---|---|
| 1 | road | `lanes_polygons` and `intersections` polygons |
| 2 | walkway | `walkways` polygons |
| 3 | centerline | `baseline_paths` of lanes and lane connectors, `centerline_width` wide |
| 4 | static object | boxes of czone_sign, barrier, traffic_cone, generic_object |
| 5 | vehicle | vehicle boxes |
| 6 | pedestrian | pedestrian boxes |

Later classes paint over earlier ones (TransFuser's loop order). Bicycles are neither painted nor
listed as agents, as in TransFuser.
"""

from __future__ import annotations

import numpy as np
import shapely

from superad_contracts import BEV_CLASSES, BEVGrid
from superad_eval.geometry import box_corners
from superad_navsim.geometry import normalize_angle, points_to_local
from superad_navsim.nuplan_map import NuPlanMap

#: Object types painted as BEV class "static_object" (TransFuser's class 4).
STATIC_BOX_TYPES = ("czone_sign", "barrier", "traffic_cone", "generic_object")
#: Object types that become agent rows, with their `agent_labels` value (AGENT_LABELS order).
AGENT_LABEL_OF = {"vehicle": 0, "pedestrian": 1}
#: Gap (m) between drivable polygons closed before their outline becomes road boundaries.
SLIVER = 0.05


def grid_radius(grid: BEVGrid) -> float:
    """Distance (m) from the rear axle to the farthest grid corner: map queries must reach it."""
    return float(np.hypot(max(abs(grid.x_min), abs(grid.x_max)), max(abs(grid.y_min), abs(grid.y_max))))


def _paint(raster: np.ndarray, grid: BEVGrid, geoms: list[shapely.Geometry], value: int) -> None:
    # Exact rule (no rasteriser rounding): a pixel takes the class when its centre lies in the geometry
    # or on its boundary, so the raster can be checked against hand-computed pixel sets.
    if not geoms:
        return
    shape = shapely.union_all(geoms)
    shapely.prepare(shape)
    centres = grid.pixel_centers()
    hit = shapely.intersects_xy(shape, centres[..., 0], centres[..., 1])
    raster[hit] = value


def paint_polygons(raster: np.ndarray, grid: BEVGrid, rings: list[np.ndarray], value: int) -> None:
    """Give `value` to the pixels whose centre lies in (or on) one of the ego-frame rings (each `(K, 2)`)."""
    _paint(raster, grid, [shapely.Polygon(r) for r in rings if len(r) >= 3], value)


def paint_lines(
    raster: np.ndarray, grid: BEVGrid, lines: list[np.ndarray], value: int, width_m: float
) -> None:
    """Give `value` to the pixels whose centre lies within half the width of an ego-frame polyline; the
    width is at least one pixel so coarse grids keep a connected line."""
    radius = 0.5 * max(width_m, grid.resolution)
    _paint(raster, grid, [shapely.LineString(p).buffer(radius) for p in lines if len(p) >= 2], value)


def box_rings(boxes: np.ndarray) -> list[np.ndarray]:
    """Corner rings `(4, 2)` of ego-frame boxes `(N, >=5)` given as (x, y, heading, length, width)."""
    if len(boxes) == 0:
        return []
    b = np.asarray(boxes, dtype=np.float64)
    return list(box_corners(b[:, 0], b[:, 1], b[:, 2], b[:, 3] / 2.0, b[:, 4] / 2.0))


def paint_boxes(raster: np.ndarray, grid: BEVGrid, boxes: np.ndarray, value: int) -> None:
    """Paint ego-frame boxes `(N, >=5)` (x, y, heading, length, width): the pixels whose centre they
    cover, plus the pixel holding each box centre, so an object smaller than a pixel (a cone, a
    pedestrian on a coarse grid) still shows."""
    paint_polygons(raster, grid, box_rings(boxes), value)
    if len(boxes):
        inside = grid.contains(boxes[:, :2])
        rc = np.floor(grid.ego_to_pixel(boxes[inside, :2])).astype(np.int64)
        raster[rc[:, 0], rc[:, 1]] = value


def _rings(geom: shapely.Geometry) -> list[np.ndarray]:
    return [np.asarray(p.exterior.coords)[:, :2] for p in getattr(geom, "geoms", [geom])]


def bev_semantic(
    nmap: NuPlanMap,
    pose: np.ndarray,
    grid: BEVGrid,
    boxes_ego: np.ndarray,
    names: tuple[str, ...],
    centerline_width: float = 0.5,
) -> np.ndarray:
    """int64 `(H, W)` raster of BEV_CLASSES around the global rear-axle `pose` (x, y, heading).

    `boxes_ego`: `(N, 5)` (x, y, heading, length, width) in the ego frame of `pose`; `names` their types.
    """
    raster = np.zeros(grid.shape, np.uint8)
    x, y, radius = float(pose[0]), float(pose[1]), grid_radius(grid)

    def local(rings: list[np.ndarray]) -> list[np.ndarray]:
        return [points_to_local(r, pose) for r in rings]

    road = [r for f in nmap.proximal("lane", x, y, radius) for r in _rings(nmap.lanes[f].polygon)]
    road += [
        r for f in nmap.proximal("intersection", x, y, radius) for r in _rings(nmap.areas["intersection"][f])
    ]
    paint_polygons(raster, grid, local(road), BEV_CLASSES.index("road"))
    walk = [r for f in nmap.proximal("walkway", x, y, radius) for r in _rings(nmap.areas["walkway"][f])]
    paint_polygons(raster, grid, local(walk), BEV_CLASSES.index("walkway"))
    lanes = [f for layer in ("lane", "lane_connector") for f in nmap.proximal(layer, x, y, radius)]
    paint_lines(
        raster,
        grid,
        local([nmap.lanes[f].baseline for f in lanes]),
        BEV_CLASSES.index("centerline"),
        centerline_width,
    )
    kinds = np.asarray(names, dtype=object)
    for cls, types in (
        ("static_object", STATIC_BOX_TYPES),
        ("vehicle", ("vehicle",)),
        ("pedestrian", ("pedestrian",)),
    ):
        keep = np.isin(kinds, types) if len(kinds) else np.zeros(0, bool)
        paint_boxes(raster, grid, boxes_ego[keep], BEV_CLASSES.index(cls))
    return raster.astype(np.int64)


def agent_targets(
    boxes_ego: np.ndarray, names: tuple[str, ...], grid: BEVGrid, max_agents: int
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(boxes float32 `(A, 5)`, mask bool `(A,)`, labels int64 `(A,)`): vehicles and pedestrians whose
    centre lies in the grid, nearest first (TransFuser sorts by the centre's distance to the rear axle)."""
    boxes = np.zeros((max_agents, 5), np.float32)
    mask = np.zeros(max_agents, bool)
    labels = np.zeros(max_agents, np.int64)
    keep = [i for i, n in enumerate(names) if n in AGENT_LABEL_OF and bool(grid.contains(boxes_ego[i, :2]))]
    keep.sort(key=lambda i: (float(np.hypot(boxes_ego[i, 0], boxes_ego[i, 1])), i))
    keep = keep[:max_agents]
    if keep:
        boxes[: len(keep)] = boxes_ego[keep, :5]
        mask[: len(keep)] = True
        labels[: len(keep)] = [AGENT_LABEL_OF[names[i]] for i in keep]
    return boxes, mask, labels


def resample_polyline(points: np.ndarray, count: int) -> np.ndarray:
    """`count` points spaced evenly by arc length along a polyline `(K >= 2, 2)`, both ends kept."""
    pts = np.asarray(points, dtype=np.float64)
    arc = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(pts, axis=0), axis=1))])
    at = np.linspace(0.0, arc[-1], count)
    return np.column_stack([np.interp(at, arc, pts[:, 0]), np.interp(at, arc, pts[:, 1])])


def _clip(lines: list[np.ndarray], window: shapely.Polygon, min_length: float) -> list[np.ndarray]:
    out = []
    for line in lines:
        if len(line) < 2:
            continue
        cut = shapely.intersection(shapely.LineString(line), window)
        # Rejoin the pieces of a ring cut at its start vertex, so one edge stays one element.
        cut = shapely.line_merge(cut) if cut.geom_type == "MultiLineString" else cut
        for part in getattr(cut, "geoms", [cut]):
            if part.geom_type == "LineString" and part.length > min_length:
                out.append(np.asarray(part.coords)[:, :2])
    return out


def lane_divider_ids(nmap: NuPlanMap) -> set[str]:
    """`boundaries` fids shared by two lanes (painted lines between lanes, the two-way centre line
    included); a boundary of one lane only is a road edge."""
    users: dict[str, set[str]] = {}
    for lane in nmap.lanes.values():
        for bid in (lane.left_boundary_id, lane.right_boundary_id):
            if bid:
                users.setdefault(bid, set()).add(lane.id)
    return {bid for bid, lanes in users.items() if len(lanes) >= 2}


def map_elements(
    nmap: NuPlanMap, pose: np.ndarray, half_range: float, num: int, points: int, min_length: float = 1.0
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Vector map in the ego frame of `pose`: polylines float32 `(num, points, 2)`, labels int64 `(num,)`
    (MAP_LABELS: 0 road boundary, 1 lane divider), mask bool `(num,)`.

    Road boundaries are the outline of the drivable surface (roadblocks, roadblock connectors,
    intersections, carparks); lane dividers are `boundaries` shared by two lanes. Both are clipped to the
    ego-centred square of half-size `half_range`, pieces shorter than `min_length` dropped, nearest first.
    """
    x, y = float(pose[0]), float(pose[1])
    reach = half_range * np.sqrt(2.0)
    surface = [
        nmap.geometry(layer, f)
        for layer in ("roadblock", "roadblock_connector", "intersection", "carpark")
        for f in nmap.proximal(layer, x, y, reach)
    ]
    window = shapely.box(-half_range, -half_range, half_range, half_range)
    edges: list[np.ndarray] = []
    if surface:
        # A morphological closing (grow, union, shrink) removes the slivers between adjacent polygons,
        # so shared edges vanish while the outer edges stay where the map puts them.
        grown = [g.buffer(SLIVER, join_style="mitre") for g in surface]
        union = shapely.union_all(grown).buffer(-SLIVER, join_style="mitre")
        for poly in getattr(union, "geoms", [union]):
            edges.append(points_to_local(np.asarray(poly.exterior.coords)[:, :2], pose))
            edges += [points_to_local(np.asarray(r.coords)[:, :2], pose) for r in poly.interiors]
    dividers = sorted(lane_divider_ids(nmap), key=lambda s: (len(s), s))
    near = shapely.Point(x, y)
    divider_lines = [
        points_to_local(nmap.boundaries[b], pose)
        for b in dividers
        if shapely.LineString(nmap.boundaries[b]).distance(near) <= reach
    ]
    elems = [(e, 0) for e in _clip(edges, window, min_length)]
    elems += [(e, 1) for e in _clip(divider_lines, window, min_length)]
    elems.sort(key=lambda el: float(np.min(np.hypot(el[0][:, 0], el[0][:, 1]))))
    lines = np.zeros((num, points, 2), np.float32)
    labels = np.zeros(num, np.int64)
    mask = np.zeros(num, bool)
    for k, (line, label) in enumerate(elems[:num]):
        lines[k] = resample_polyline(line, points)
        labels[k] = label
        mask[k] = True
    return lines, labels, mask


def _baseline_offset(baseline: np.ndarray, pose: np.ndarray) -> tuple[float, float]:
    """(lateral distance, heading error) of a global pose to a baseline path."""
    line = shapely.LineString(baseline)
    point = shapely.Point(pose[0], pose[1])
    s = line.project(point)
    a = np.asarray(line.interpolate(max(0.0, s - 0.5)).coords[0])
    b = np.asarray(line.interpolate(min(line.length, s + 0.5)).coords[0])
    heading = float(np.arctan2(b[1] - a[1], b[0] - a[0]))
    return float(line.distance(point)), abs(float(normalize_angle(pose[2] - heading)))


def lane_follow(nmap: NuPlanMap, poses: np.ndarray, tolerance: float, heading_tolerance: float) -> np.ndarray:
    """M_gt: bool `(T,)`, whether each global rear-axle pose `(T, 3)` follows a lane centerline.

    A pose follows when some lane or lane connector whose polygon holds it has a baseline path within
    `tolerance` metres laterally and within `heading_tolerance` radians of the pose's heading (so a
    lane change, a swerve or driving against a lane's direction is not lane following).
    """
    out = np.zeros(len(poses), bool)
    for k, pose in enumerate(np.asarray(poses, dtype=np.float64)):
        px, py = float(pose[0]), float(pose[1])
        point = shapely.Point(px, py)
        for layer in ("lane", "lane_connector"):
            for fid in nmap.proximal(layer, px, py, 0.0):
                lane = nmap.lanes[fid]
                if not lane.polygon.covers(point):
                    continue
                dist, dheading = _baseline_offset(lane.baseline, pose)
                if dist <= tolerance and dheading <= heading_tolerance:
                    out[k] = True
    return out
