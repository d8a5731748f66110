"""The route of a NAVSIM scene on the lane graph: route lanes, starting lane and centerline.

NAVSIM's metric cache (and OpenScene's driving command) take the current frame's `roadblock_ids`,
collect the interior lanes / lane connectors of those roadblocks, pick the starting lane (an on-route
lane containing the rear axle with the least heading error, else the nearest one), run Dijkstra over
route lanes towards the last roadblock of a 30-roadblock window and concatenate the lanes' baseline
paths. The BFS route correction PDM-Closed applies first is not reproduced (the roadblock ids are
used as logged; see the README).
"""

from __future__ import annotations

import heapq
from dataclasses import dataclass

import numpy as np
import shapely

from superad_navsim.geometry import normalize_angle
from superad_navsim.nuplan_map import NuPlanMap

#: Roadblocks ahead of the starting one that the centerline search may reach (NAVSIM: 30).
SEARCH_DEPTH = 30


@dataclass(frozen=True)
class Route:
    """Route lanes and centerline of one scene (map ids, global metres)."""

    roadblock_ids: tuple[str, ...]
    """Logged route roadblocks present in the map, duplicates removed, in route order."""
    lane_ids: tuple[str, ...]
    """Interior lanes and lane connectors of the route roadblocks."""
    lane_path: tuple[str, ...]
    """Lanes / connectors the centerline runs through, from the starting lane."""
    centerline: np.ndarray
    """float64 (C, 2): concatenated baseline paths of `lane_path`."""


def _heading_at(baseline: np.ndarray, point: np.ndarray) -> float:
    line = shapely.LineString(baseline)
    s = line.project(shapely.Point(point))
    a = np.asarray(line.interpolate(max(0.0, s - 0.5)).coords[0])
    b = np.asarray(line.interpolate(min(line.length, s + 0.5)).coords[0])
    return float(np.arctan2(b[1] - a[1], b[0] - a[0]))


def starting_lane(nmap: NuPlanMap, lane_ids: tuple[str, ...], pose: np.ndarray) -> str:
    """On-route lane holding the rear axle with the least heading error, else the nearest one."""
    point = shapely.Point(pose[0], pose[1])
    inside = [i for i in lane_ids if nmap.lanes[i].polygon.covers(point)]
    if inside:
        return min(
            inside,
            key=lambda i: (abs(normalize_angle(_heading_at(nmap.lanes[i].baseline, pose[:2]) - pose[2])), i),
        )
    return min(lane_ids, key=lambda i: (nmap.lanes[i].polygon.distance(point), i))


def build_route(nmap: NuPlanMap, roadblock_ids: tuple[str, ...], pose: np.ndarray, where: str) -> Route:
    """The route of a scene whose current frame logs `roadblock_ids`, ego rear axle at global `pose`."""
    blocks = tuple(dict.fromkeys(r for r in roadblock_ids if r in nmap.roadblocks))
    if not blocks:
        raise ValueError(f"{where}: none of the route roadblocks {list(roadblock_ids)} is in map {nmap.path}")
    lanes = tuple(lane for b in blocks for lane in nmap.roadblocks[b].lane_ids)
    if not lanes:
        raise ValueError(f"{where}: the route roadblocks {list(blocks)} hold no lanes")
    start = starting_lane(nmap, lanes, pose)
    order = {b: k for k, b in enumerate(blocks)}
    first = order[nmap.lanes[start].roadblock_id]
    target = blocks[min(first + SEARCH_DEPTH - 1, len(blocks) - 1)]
    allowed = set(lanes)
    # Dijkstra on baseline lengths; the best end is the target roadblock, else the deepest one reached.
    dist = {start: 0.0}
    prev: dict[str, str] = {}
    heap = [(0.0, start)]
    while heap:
        d, u = heapq.heappop(heap)
        if d > dist[u]:
            continue
        for v in nmap.lanes[u].successors:
            if v not in allowed:
                continue
            nd = d + float(shapely.LineString(nmap.lanes[v].baseline).length)
            if nd < dist.get(v, np.inf):
                dist[v], prev[v] = nd, u
                heapq.heappush(heap, (nd, v))
    reached = [lane for lane in dist if nmap.lanes[lane].roadblock_id == target]
    if reached:
        end = min(reached, key=lambda lane: (dist[lane], lane))
    else:
        end = max(dist, key=lambda lane: (order[nmap.lanes[lane].roadblock_id], -dist[lane], lane))
    path = [end]
    while path[-1] != start:
        path.append(prev[path[-1]])
    path.reverse()
    pieces = []
    for k, lane in enumerate(path):
        pts = nmap.lanes[lane].baseline
        if k > 0 and np.allclose(pts[0], pieces[-1][-1]):
            pts = pts[1:]
        pieces.append(pts)
    return Route(blocks, lanes, tuple(path), np.concatenate(pieces, axis=0))
