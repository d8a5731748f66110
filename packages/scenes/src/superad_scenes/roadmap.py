"""The map contract of the world, modelled on nuPlan's: lanes, connectors, roadblocks, lights, areas.

Everything is in the global metric frame (x east, y north, headings counter-clockwise from +x).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from functools import cached_property

import numpy as np
import shapely
from shapely.geometry import Polygon

from superad_scenes.geometry import FastPath, offset_polyline, vertex_normals

#: Traffic light states (values of ``TrafficLight.status``), nuPlan's order.
GREEN, YELLOW, RED = 0, 1, 2
LIGHT_NAMES = ("green", "yellow", "red")


@dataclass(eq=False)
class Lane:
    """A lane or a lane connector: a directed centerline with its boundaries and graph links."""

    id: str
    """Unique map id."""
    centerline: np.ndarray
    """Baseline path ``(n, 2)`` in the direction of travel (global metres)."""
    width: float
    """Lane width (metres)."""
    speed_limit: float
    """Speed limit (m/s)."""
    roadblock_id: str
    """The roadblock (or roadblock connector) holding this lane."""
    is_connector: bool = False
    """True for lane connectors (inside intersections and lane-count transitions)."""
    direction: str = "forward"
    """'forward' or 'backward' relative to its road's reference line (connectors: 'forward')."""
    turn: str = "straight"
    """Manoeuvre of a connector: 'left', 'straight' or 'right' (lanes: 'straight')."""
    predecessors: list[str] = field(default_factory=list)
    """Ids of lanes/connectors whose end joins this one's start."""
    successors: list[str] = field(default_factory=list)
    """Ids of lanes/connectors whose start joins this one's end."""
    left_neighbor: str | None = None
    """Adjacent same-direction lane on the left, if a lane change there is allowed."""
    right_neighbor: str | None = None
    """Adjacent same-direction lane on the right, if a lane change there is allowed."""
    left_marking: str = "dashed"
    """Marking on the left boundary: 'dashed', 'solid', 'double' (centre of a two-way road) or 'none'."""
    right_marking: str = "solid"
    """Marking on the right boundary: 'dashed', 'solid' or 'none'."""

    @cached_property
    def path(self) -> FastPath:
        """Arc-length parameterised centerline."""
        return FastPath(self.centerline)

    @cached_property
    def _normals(self) -> np.ndarray:
        """``vertex_normals`` of the centerline ``(n, 2)``, shared by both boundaries."""
        return vertex_normals(self.centerline)

    @cached_property
    def left_boundary(self) -> np.ndarray:
        """Left boundary polyline ``(n, 2)``."""
        return offset_polyline(self.centerline, self.width / 2, self._normals)

    @cached_property
    def right_boundary(self) -> np.ndarray:
        """Right boundary polyline ``(n, 2)``."""
        return offset_polyline(self.centerline, -self.width / 2, self._normals)

    @cached_property
    def outline(self) -> np.ndarray:
        """Closed polygon ring ``(2n, 2)``: left boundary then the right boundary reversed."""
        return np.concatenate([self.left_boundary, self.right_boundary[::-1]])

    @cached_property
    def polygon(self) -> Polygon:
        """Lane area as a (valid) shapely polygon."""
        return shapely.make_valid(Polygon(self.outline)).buffer(0)

    @property
    def length(self) -> float:
        """Centerline length (metres)."""
        return self.path.length


@dataclass(eq=False)
class Roadblock:
    """A group of parallel same-direction lanes (or connectors: a roadblock connector)."""

    id: str
    """Unique map id."""
    lane_ids: list[str]
    """Member lanes, left to right."""
    outline: np.ndarray
    """Closed polygon ring ``(m, 2)`` of the whole roadblock."""
    is_connector: bool = False
    """True for roadblock connectors."""
    intersection_id: str | None = None
    """The intersection a roadblock connector lies in, if any."""

    @cached_property
    def polygon(self) -> Polygon:
        """Area as a shapely polygon."""
        return shapely.make_valid(Polygon(self.outline)).buffer(0)


@dataclass(eq=False)
class Area:
    """A typed map area: intersection, walkway, crosswalk or carpark (shoulder)."""

    id: str
    """Unique map id."""
    kind: str
    """'intersection', 'walkway', 'crosswalk' or 'carpark'."""
    outline: np.ndarray
    """Closed polygon ring ``(m, 2)``."""
    axis: np.ndarray | None = None
    """Walkways: the walking line along the strip; crosswalks: the crossing line kerb to kerb ``(k, 2)``."""

    @cached_property
    def polygon(self) -> Polygon:
        """Area as a shapely polygon."""
        return shapely.make_valid(Polygon(self.outline)).buffer(0)


@dataclass(eq=False)
class StaticObject:
    """A static obstacle: traffic cone, barrier, or parked car (NAVSIM treats parked cars as vehicles)."""

    id: str
    """Unique track token."""
    kind: str
    """'traffic_cone', 'barrier' or 'parked_vehicle'."""
    pose: np.ndarray
    """Box centre and heading ``(3,)`` (global)."""
    length: float
    """Box length (metres)."""
    width: float
    """Box width (metres)."""
    height: float
    """Box height (metres)."""


@dataclass(eq=False)
class TrafficLight:
    """A light on one lane connector with a fixed cycle: green, yellow, then red."""

    connector_id: str
    """The lane connector it governs."""
    offset: float
    """Time (s) into the cycle at global time 0."""
    green: float
    """Green duration (s)."""
    yellow: float
    """Yellow duration (s)."""
    cycle: float
    """Total cycle length (s); red fills the rest."""

    def status(self, t: np.ndarray | float) -> np.ndarray:
        """Light state(s) at global time(s) ``t``: GREEN, YELLOW or RED."""
        phase = (np.asarray(t, dtype=np.float64) + self.offset) % self.cycle
        return np.where(phase < self.green, GREEN, np.where(phase < self.green + self.yellow, YELLOW, RED))

    def status1(self, t: float) -> int:
        """``status`` at one time, in plain floats: the simulation asks once per vehicle and step, where
        numpy's per-call overhead dominates. Python's float ``%`` and numpy's remainder are both fmod with
        the sign fixed towards the divisor, so the phase (and the state) is the same bit for bit."""
        phase = (float(t) + self.offset) % self.cycle
        if phase < self.green:
            return GREEN
        return YELLOW if phase < self.green + self.yellow else RED


@dataclass(eq=False)
class RoadMap:
    """The whole map of one scene's world."""

    lanes: dict[str, Lane]
    """Lanes and lane connectors by id."""
    roadblocks: dict[str, Roadblock]
    """Roadblocks and roadblock connectors by id."""
    areas: list[Area]
    """Intersections, walkways, crosswalks, carparks."""
    static_objects: list[StaticObject]
    """Cones, barriers, parked cars."""
    lights: dict[str, TrafficLight]
    """Traffic lights by lane connector id."""
    layout: str
    """Generator layout name (e.g. 'road', 'cross', 'tee')."""
    blockages: dict[str, list[tuple[float, float]]] = field(default_factory=dict)
    """Per lane id, arc-length intervals blocked by construction (traffic treats them as obstacles)."""
    route_cache: dict = field(default_factory=dict, repr=False)
    """Lane chain -> Route, shared by the vehicles driving it (filled by traffic.make_route)."""

    def areas_of(self, kind: str) -> list[Area]:
        """Areas of one kind."""
        return [a for a in self.areas if a.kind == kind]

    @cached_property
    def drivable(self):
        """Union of roadblock, roadblock-connector and intersection polygons (shapely)."""
        polys = [rb.polygon for rb in self.roadblocks.values()] + [
            a.polygon for a in self.areas_of("intersection")
        ]
        return shapely.unary_union(polys)

    def lane_at(self, xy: np.ndarray, heading: float | None = None) -> str | None:
        """Id of the lane whose polygon contains ``xy`` (best heading match when several)."""
        point = shapely.Point(float(xy[0]), float(xy[1]))
        best, best_err = None, np.inf
        for lane in self.lanes.values():
            if lane.polygon.contains(point):
                if heading is None:
                    return lane.id
                s, _ = lane.path.project(np.asarray(xy)[None])
                err = abs(float(np.angle(np.exp(1j * (lane.path.pose(s[0])[2] - heading)))))
                if err < best_err:
                    best, best_err = lane.id, err
        return best
