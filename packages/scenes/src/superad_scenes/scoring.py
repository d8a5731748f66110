"""Build the superad_eval ScoringScene of a sample from the simulated world (global frame, NAVSIM's metric
cache semantics: see /work/shared/docs/epdms-spec.md section 3)."""

from __future__ import annotations

import numpy as np
import shapely
from shapely.geometry import Polygon

from superad_eval.types import LANE_LAYERS, LaneGraph, MapLayer, MapPolygon, ScoringScene, Trajectory
from superad_scenes.frames import Frames, ego_box_center
from superad_scenes.geometry import poses_to_local
from superad_scenes.roadmap import Area, Roadblock, RoadMap

MAP_RADIUS = 100.0
"""NAVSIM keeps map polygons within 100 m of the ego."""
CENTERLINE_BACK = 30.0
"""Route centerline kept behind the ego (m)."""
CENTERLINE_AHEAD = 160.0
"""Route centerline kept ahead of the ego (m)."""


def near_map_item(item: Roadblock | Area, x: float, y: float, point: shapely.Point) -> bool:
    """``item.polygon.distance(point) <= MAP_RADIUS`` for the point (x, y), without building the polygon
    (``make_valid`` then ``buffer(0)`` of the outline, most of this function's cost) where the outline
    alone decides: when ``Polygon(outline)`` is already valid, both steps keep its point set, which holds
    every outline vertex, so a vertex within ``MAP_RADIUS - 1`` m (the metre covers rounding) makes the
    distance at most that. Otherwise the polygon answers, as before."""
    if "polygon" not in item.__dict__:  # a polygon already built answers at once
        ring = item.outline
        dx, dy = ring[:, 0] - x, ring[:, 1] - y
        if float((dx * dx + dy * dy).min()) <= (MAP_RADIUS - 1.0) ** 2 and Polygon(ring).is_valid:
            return True
    return item.polygon.distance(point) <= MAP_RADIUS


def _map_polygons(rmap: RoadMap, centre: np.ndarray) -> tuple[MapPolygon, ...]:
    x, y = float(centre[0]), float(centre[1])
    point = shapely.Point(x, y)
    out: list[MapPolygon] = []

    def near(item: Roadblock | Area) -> bool:
        return near_map_item(item, x, y, point)

    for rb in rmap.roadblocks.values():
        if not near(rb):
            continue
        # Roadblock connectors inside intersections are not stored (NAVSIM); a lane-count transition on an
        # open road is a roadblock connector outside any intersection, which DAC would otherwise treat
        # as off-road, so it is stored as a roadblock (documented deviation).
        if not rb.is_connector or rb.intersection_id is None:
            out.append(MapPolygon(rb.id, MapLayer.ROADBLOCK, rb.outline))
        for lid in rb.lane_ids:
            lane = rmap.lanes[lid]
            layer = MapLayer.LANE_CONNECTOR if lane.is_connector else MapLayer.LANE
            parent = rb.intersection_id or rb.id
            out.append(MapPolygon(lid, layer, lane.outline, parent, lane.centerline, lane.speed_limit))
    for a in rmap.areas:
        if a.kind in ("intersection", "carpark") and near(a):
            layer = MapLayer.INTERSECTION if a.kind == "intersection" else MapLayer.CARPARK
            out.append(MapPolygon(a.id, layer, a.outline))
    return tuple(out)


def _lane_graph(rmap: RoadMap, polygons: tuple[MapPolygon, ...]) -> LaneGraph:
    """The successor / predecessor graph of the scene's lanes and connectors (edges leaving the scene
    dropped); a lane's roadblock is its RoadMap roadblock (a connector's: its roadblock connector)."""
    lanes = [rmap.lanes[p.id] for p in polygons if p.layer in LANE_LAYERS]
    return LaneGraph.within(
        lane_ids=tuple(lane.id for lane in lanes),
        roadblock_ids=tuple(lane.roadblock_id for lane in lanes),
        is_connector=[lane.is_connector for lane in lanes],
        successors=tuple(tuple(lane.successors) for lane in lanes),
        predecessors=tuple(tuple(lane.predecessors) for lane in lanes),
        speed_limits=[lane.speed_limit for lane in lanes],
    )


def build_scoring_scene(
    *,
    token: str,
    log_name: str,
    timestamp_s: float,
    rmap: RoadMap,
    frames: Frames,
    t0_index: int,
    num_future: int,
    stage: int,
    parent_token: str,
    previous_token: str,
    scenario_type: str,
) -> ScoringScene:
    """The ScoringScene of the frame ``t0_index`` of ``frames`` (history 3 frames before it)."""
    k0 = t0_index
    ego_now = frames.ego[k0]
    past = frames.ego[k0 - 3 : k0 + 1]
    future = frames.ego[k0 + 1 : k0 + 9]
    human = Trajectory(poses_to_local(future[:, :3], ego_now[:3])) if stage == 1 else None
    route = frames.ego_route[k0]
    lane_ids = set()
    for r in frames.ego_route[k0 : k0 + 9]:
        for lid in r:
            rb = rmap.roadblocks[rmap.lanes[lid].roadblock_id]
            lane_ids.update(rb.lane_ids)
    # Route centerline: the ego's t = 0 route around its position.
    from superad_scenes.traffic import make_route

    rt = make_route(rmap, route)
    s_now, _ = rt.path.project(ego_now[None, :2])
    s = np.arange(max(0.0, float(s_now[0]) - CENTERLINE_BACK), float(s_now[0]) + CENTERLINE_AHEAD, 1.0)
    centerline = rt.path.pose(s)[:, :2]
    f = num_future + 1
    sl = slice(k0, k0 + f)
    centre = ego_box_center(ego_now)
    boxes = frames.boxes[sl]
    keep = np.flatnonzero(
        np.min(np.hypot(boxes[..., 0] - centre[0], boxes[..., 1] - centre[1]), axis=0) <= MAP_RADIUS
    )
    tl_ids = tuple(sorted(frames.red))
    red = np.stack([frames.red[c][sl] for c in tl_ids], axis=1) if tl_ids else np.zeros((f, 0), bool)
    polygons = _map_polygons(rmap, centre)
    return ScoringScene(
        token=token,
        log_name=log_name,
        timestamp_s=timestamp_s,
        ego_state=ego_now,
        past_ego_states=past,
        past_times_s=np.array([-1.5, -1.0, -0.5, 0.0]),
        human_trajectory=human,
        map_polygons=polygons,
        route_lane_ids=tuple(sorted(lane_ids)),
        centerline=centerline,
        object_ids=tuple(frames.ids[i] for i in keep),
        object_types=tuple(frames.types[i] for i in keep),
        object_boxes=boxes[:, keep],
        object_velocities=frames.velocities[sl][:, keep],
        object_present=np.ones((f, len(keep)), bool),
        traffic_light_lane_ids=tl_ids,
        traffic_light_red=red,
        previous_token=previous_token,
        stage=stage,
        parent_token=parent_token,
        scenario_type=scenario_type,
        lane_graph=_lane_graph(rmap, polygons),
    )
