"""A NAVSIM scene as a `superad_eval.ScoringScene` (NAVSIM's metric cache, restated in our types).

Map polygons get layer-prefixed ids (`lane:11`, `lane_connector:21`, `roadblock:10`,
`intersection:1`, `carpark:1`) because nuPlan fids are only unique within one table.
"""

from __future__ import annotations

import numpy as np

from superad_eval.types import (
    AGENT_TYPES,
    LANE_LAYERS,
    OBJECT_TYPES,
    LaneGraph,
    MapLayer,
    MapPolygon,
    ScoringScene,
    Trajectory,
)
from superad_navsim.geometry import normalize_angle, rotate_vectors, se2_to_local
from superad_navsim.nuplan_map import NuPlanMap
from superad_navsim.route import build_route
from superad_navsim.scenes import NavsimScene

#: NAVSIM's metric cache keeps map polygons within this radius of the ego (m).
MAP_RADIUS = 100.0


def lane_map_id(nmap: NuPlanMap, fid: str) -> str:
    """Our map id of a lane or lane connector fid."""
    return ("lane_connector:" if nmap.lanes[fid].is_connector else "lane:") + fid


def map_polygons(
    nmap: NuPlanMap, x: float, y: float, radius: float = MAP_RADIUS, extra_lanes: tuple[str, ...] = ()
) -> tuple[MapPolygon, ...]:
    """Roadblocks, lanes, lane connectors, intersections and carparks within `radius` of (x, y), plus
    the lanes / connectors `extra_lanes` wherever they are (traffic-light connectors: NAVSIM takes
    their polygons from the map API, so a red light beyond the radius still counts)."""
    out: list[MapPolygon] = []

    def ring(poly) -> np.ndarray:
        return np.asarray(poly.exterior.coords, dtype=np.float64)

    for fid in nmap.proximal("roadblock", x, y, radius):
        out.append(MapPolygon(f"roadblock:{fid}", MapLayer.ROADBLOCK, ring(nmap.roadblocks[fid].polygon)))
    near = [f for layer in ("lane", "lane_connector") for f in nmap.proximal(layer, x, y, radius)]
    for fid in near + [f for f in extra_lanes if f not in set(near)]:
        lane = nmap.lanes[fid]
        if lane.is_connector:
            block = nmap.roadblocks.get(lane.roadblock_id)
            parent = (
                f"intersection:{block.intersection_id}"
                if block is not None and block.intersection_id
                else f"roadblock_connector:{lane.roadblock_id}"
            )
            kind = MapLayer.LANE_CONNECTOR
        else:
            parent, kind = "roadblock:" + lane.roadblock_id, MapLayer.LANE
        out.append(
            MapPolygon(
                lane_map_id(nmap, fid), kind, ring(lane.polygon), parent, lane.baseline, lane.speed_limit
            )
        )
    for layer, kind in (("intersection", MapLayer.INTERSECTION), ("carpark", MapLayer.CARPARK)):
        for fid in nmap.proximal(layer, x, y, radius):
            geom = nmap.areas[layer][fid]
            for k, part in enumerate(getattr(geom, "geoms", [geom])):
                suffix = f"#{k}" if k else ""
                out.append(MapPolygon(f"{layer}:{fid}{suffix}", kind, ring(part)))
    return tuple(out)


def lane_graph(nmap: NuPlanMap, polygons: tuple[MapPolygon, ...]) -> LaneGraph:
    """The nuPlan lane graph restricted to the scene's lanes and lane connectors, in our layer-prefixed
    ids: a lane's roadblock is `roadblock:<fid>`, a connector's `roadblock_connector:<fid>` (edges to
    lanes outside the scene dropped)."""
    fids = [p.id.split(":", 1)[1] for p in polygons if p.layer in LANE_LAYERS]
    lanes = [nmap.lanes[f] for f in fids]
    return LaneGraph.within(
        lane_ids=tuple(lane_map_id(nmap, f) for f in fids),
        roadblock_ids=tuple(
            ("roadblock_connector:" if lane.is_connector else "roadblock:") + lane.roadblock_id
            for lane in lanes
        ),
        is_connector=[lane.is_connector for lane in lanes],
        successors=tuple(
            tuple(lane_map_id(nmap, s) for s in lane.successors if s in nmap.lanes) for lane in lanes
        ),
        predecessors=tuple(
            tuple(lane_map_id(nmap, s) for s in lane.predecessors if s in nmap.lanes) for lane in lanes
        ),
        speed_limits=[lane.speed_limit for lane in lanes],
    )


def scene_objects(scene: NavsimScene, first: int, count: int) -> dict[str, object]:
    """Global boxes / velocities / presence of every tracked object over `count` frames from `first`."""
    frames = scene.frames[first : first + count]
    ids: list[str] = []
    types: dict[str, str] = {}
    for f in frames:
        for track, name in zip(f.annotations.track_tokens, f.annotations.names):
            if name not in OBJECT_TYPES:
                raise ValueError(
                    f"scene {scene.token}: frame {f.token} has object type {name!r}, "
                    f"not one of {sorted(OBJECT_TYPES)}"
                )
            if track not in types:
                ids.append(track)
                types[track] = name
    index = {t: i for i, t in enumerate(ids)}
    n = len(ids)
    boxes = np.zeros((count, n, 5))
    vel = np.zeros((count, n, 2))
    present = np.zeros((count, n), dtype=bool)
    for k, f in enumerate(frames):
        a = f.annotations
        if len(set(a.track_tokens)) != len(a.track_tokens):
            raise ValueError(f"scene {scene.token}: frame {f.token} repeats a track token")
        if not len(a.track_tokens):
            continue
        cols = np.array([index[t] for t in a.track_tokens])
        ex, ey, eh = f.ego_pose
        xy = rotate_vectors(a.boxes[:, :2], eh) + np.array([ex, ey])
        boxes[k, cols, 0:2] = xy
        boxes[k, cols, 2] = normalize_angle(a.boxes[:, 6] + eh)
        boxes[k, cols, 3] = a.boxes[:, 3]
        boxes[k, cols, 4] = a.boxes[:, 4]
        moving = np.array([name in AGENT_TYPES for name in a.names])
        vel[k, cols[moving]] = rotate_vectors(a.velocity_3d[moving, :2], eh)
        present[k, cols] = True
    return {
        "object_ids": tuple(ids),
        "object_types": tuple(types[t] for t in ids),
        "object_boxes": boxes,
        "object_velocities": vel,
        "object_present": present,
    }


def to_scoring_scene(scene: NavsimScene, nmap: NuPlanMap, scenario_type: str = "") -> ScoringScene:
    """The ScoringScene of a NAVSIM scene on its city map (global UTM frame)."""
    h = scene.num_history
    now = scene.current
    ego = np.concatenate([now.ego_pose, now.ego_dynamic_state])
    past = np.stack([np.concatenate([f.ego_pose, f.ego_dynamic_state]) for f in scene.frames[:h]])
    times = np.array([(f.timestamp_us - now.timestamp_us) * 1e-6 for f in scene.frames[:h]])
    human = None
    if scene.num_future >= 8:
        future = np.stack([f.ego_pose for f in scene.frames[h : h + 8]])
        human = Trajectory(se2_to_local(future, now.ego_pose))
    route = build_route(nmap, now.roadblock_ids, now.ego_pose, f"scene {scene.token}")
    count = scene.num_future + 1
    objects = scene_objects(scene, h - 1, count)
    lights = sorted(
        {lc for f in scene.frames[h - 1 :] for lc, _ in f.traffic_lights}, key=lambda s: (len(s), s)
    )
    lights = [lc for lc in lights if lc in nmap.lanes]
    red = np.zeros((count, len(lights)), dtype=bool)
    for k, f in enumerate(scene.frames[h - 1 :]):
        state = dict(f.traffic_lights)
        red[k] = [state.get(lc, False) for lc in lights]
    polygons = map_polygons(nmap, float(now.ego_pose[0]), float(now.ego_pose[1]), extra_lanes=tuple(lights))
    return ScoringScene(
        token=scene.token,
        log_name=scene.log_name,
        timestamp_s=now.timestamp_us * 1e-6,
        ego_state=ego,
        past_ego_states=past,
        past_times_s=times,
        human_trajectory=human,
        map_polygons=polygons,
        route_lane_ids=tuple(lane_map_id(nmap, i) for i in route.lane_ids),
        centerline=route.centerline,
        traffic_light_lane_ids=tuple(lane_map_id(nmap, lc) for lc in lights),
        traffic_light_red=red,
        previous_token=scene.previous_token,
        stage=scene.stage,
        parent_token=scene.parent_token,
        scenario_type=scenario_type,
        lane_graph=lane_graph(nmap, polygons),
        **objects,  # type: ignore[arg-type]
    )
