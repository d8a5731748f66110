"""NAVSIM v2's reactive traffic: the scene's t = 0 vehicles as IDM agents on their lanes, driven by a
simulated ego (NAVSIM `NavsimIDMTrafficAgents` over nuPlan's `IDMAgentManager`, restated; the facts used
are listed in the package README, "Reactive traffic").

`simulate_idm_traffic(scene, ego_states, ...)` returns the vehicles' boxes for the scoring frames 1..T:
each step (0.1 s) every agent looks along the rest of its path, takes the nearest object whose occupancy
crosses that corridor (the ego box, another agent's footprint stretched by speed * headway, in spec mode
a red light's stop line) as its leader, or the path end when there is none, and advances by one
forward-Euler IDM step. Agents are updated one after another within a step, in object order, each
seeing the footprints the earlier ones already moved to (as nuPlan's loop over its agent dict).

Modes: `navsim` follows NAVSIM's code as it runs. Its metric cache carries no traffic-light status, so
its agents never extend their route beyond the lane they start on (the lane end acts as a stopped
leader) and ignore red lights. `spec` follows nuPlan's IDM agents as designed: successors are appended
(straightest first, skipping red connectors), red connectors on the route put a stop line at their
entry, heading errors are wrapped, and a path keeps its last vertex.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
import shapely

from superad_eval.config import EvalMode, ReactiveTrafficConfig, VehicleParameters
from superad_eval.geometry import box_corners, ego_centers, ego_corners, wrap_angle
from superad_eval.lane_paths import Lane, LanePath, lane_curvature, scene_lanes, starting_lane
from superad_eval.simulation import HEADING, VX, VY
from superad_eval.types import FRAME_INTERVAL_S, MapLayer, ScoringScene

#: nuPlan's IDMAgent keeps at most this many route segments.
MAX_ROUTE_SEGMENTS = 5
#: Depth of the stop-line strip put across the entry of a red lane connector (spec mode), m.
STOP_LINE_DEPTH = 0.5
#: Relative padding of a not-yet-built footprint's outer box (rounding in GEOS' buffer and union).
OUTER_MARGIN = 1e-9


def idm_step(
    velocity: float,
    gap: float,
    lead_velocity: float,
    target_velocity: float,
    cfg: ReactiveTrafficConfig,
) -> tuple[float, float]:
    """One forward-Euler IDM step of `cfg.dt` (nuPlan `solve_forward_euler_idm_policy` then `propagate`):
    (distance advanced, new velocity). `gap` is the leader's distance minus its rear length, clamped
    below at `min_gap`; the IDM acceleration is clipped to [-decel_max, accel_max] and the new speed to
    >= 0. The distance uses the speed before the step."""
    s_star = (
        cfg.min_gap
        + velocity * cfg.headway_time
        + velocity * (velocity - lead_velocity) / (2.0 * math.sqrt(cfg.accel_max * cfg.decel_max))
    )
    s_alpha = max(gap, cfg.min_gap)
    accel = cfg.accel_max * (
        1.0 - (velocity / target_velocity) ** cfg.acceleration_exponent - (s_star / s_alpha) ** 2
    )
    accel = min(max(accel, -cfg.decel_max), cfg.accel_max)
    return cfg.dt * velocity, max(velocity + cfg.dt * accel, 0.0)


def _box_coords(x: float, y: float, h: float, length: float, width: float) -> np.ndarray:
    """`box_corners`' corners (4, 2) (FL, RL, RR, FR) of one box, computed from floats: the same float
    operations in the same order per corner, so bit-identical to it and without its array overhead."""
    c, s = float(np.cos(h)), float(np.sin(h))
    hl, hw = length / 2.0, width / 2.0
    return np.array(
        [
            [x + c * hl - s * hw, y + s * hl + c * hw],
            [x + c * -hl - s * hw, y + s * -hl + c * hw],
            [x + c * -hl - s * -hw, y + s * -hl + c * -hw],
            [x + c * hl - s * -hw, y + s * hl + c * -hw],
        ]
    )


def _meeting_boxes(bounds: np.ndarray, reach: tuple[float, float, float, float]) -> np.ndarray:
    """Indices of the (K, 4) (x0, y0, x1, y1) boxes that meet the box ``reach`` (touching counts)."""
    lo_x, lo_y, hi_x, hi_y = reach
    return np.flatnonzero(
        (bounds[:, 0] <= hi_x) & (bounds[:, 2] >= lo_x) & (bounds[:, 1] <= hi_y) & (bounds[:, 3] >= lo_y)
    )


def _box_polygon(x: float, y: float, h: float, length: float, width: float) -> shapely.Polygon:
    """The box polygon with `_box_coords`' corners."""
    return shapely.polygons(_box_coords(x, y, h, length, width))


def _corridor(points: np.ndarray, half_width: float) -> shapely.Geometry:
    return shapely.buffer(shapely.linestrings(points), half_width, cap_style="flat")


@dataclass
class _Agent:
    """One IDM agent (mutable: progress and speed change every step)."""

    column: int
    """Index of the vehicle in the scene's objects."""
    length: float
    width: float
    route: list[Lane]
    path: LanePath
    progress: float
    """Arc length of the box centre along `path` (may run past its end; poses use the clamped value)."""
    velocity: float
    target_velocity: float
    _footprint: shapely.Geometry | None = field(repr=False)
    """Its entry in the occupancy map: the snapped box at first, then the projected footprint; None while
    the projected footprint is only described by `_pending` (built when someone needs it)."""
    _pending: tuple[np.ndarray, np.ndarray] | None = field(default=None, repr=False)
    """The corridor points (M, 2) and box corners (4, 2) of the footprint not built yet."""
    outer_bounds: np.ndarray = field(default=None, repr=False)  # type: ignore[assignment]
    """float64 (4,) (xmin, ymin, xmax, ymax): the footprint's bounds once it is built, before that a box
    holding every vertex it can have (a superset, so a bounds test failing on it fails on the real one)."""
    _pose: tuple[float, float, float] | None = field(default=None, repr=False)
    _box: shapely.Polygon | None = field(default=None, repr=False)

    def __post_init__(self) -> None:
        if self._footprint is not None:
            self.outer_bounds = shapely.bounds(self._footprint)

    @property
    def built(self) -> bool:
        """Whether the footprint exists (then `outer_bounds` are its exact bounds)."""
        return self._footprint is not None

    @property
    def footprint(self) -> shapely.Geometry:
        """The footprint polygon, built on first use after a move."""
        if self._footprint is None:
            pts, corners = self._pending  # type: ignore[misc]
            self._footprint = shapely.union(_corridor(pts, self.width / 2.0), shapely.polygons(corners))
            self._pending = None
            self.outer_bounds = shapely.bounds(self._footprint)
        return self._footprint

    def pose(self) -> tuple[float, float, float]:
        """Box-centre pose (x, y, heading) at the clamped progress (cached: every other agent asks for it
        each step)."""
        if self._pose is None:
            self._pose = self.path.pose_at(self.path.clamp(self.progress))
        return self._pose

    def moved(self) -> None:
        """Forget the cached pose and box after `progress` or `path` changed."""
        self._pose = None
        self._box = None

    def box(self) -> shapely.Polygon:
        """The box polygon at `pose()` (cached with it)."""
        if self._box is None:
            self._box = _box_polygon(*self.pose(), self.length, self.width)
        return self._box

    def project_footprint(self, headway_time: float) -> None:
        """Make nuPlan's `projected_footprint` the footprint: the path from half a length behind to half a
        length plus speed * headway ahead, buffered by half the width (flat caps), united with the box.
        Only its corridor points and box corners are computed here; the polygon waits for `footprint`.
        The buffer's vertices lie within half the width of the points (round joins, flat caps), the
        union adds only edge crossings: the outer box pads both by `OUTER_MARGIN` for rounding."""
        a = self.path.clamp(self.progress - self.length / 2.0)
        b = self.path.clamp(self.progress + self.length / 2.0 + self.velocity * headway_time)
        pts = self.path.between(a, b)
        corners = _box_coords(*self.pose(), self.length, self.width)
        lo = np.minimum(pts.min(axis=0) - self.width / 2.0, corners.min(axis=0))
        hi = np.maximum(pts.max(axis=0) + self.width / 2.0, corners.max(axis=0))
        pad = OUTER_MARGIN * (1.0 + float(np.abs(np.concatenate([lo, hi])).max()))
        self.outer_bounds = np.concatenate([lo - pad, hi + pad])
        self._pending = (pts, corners)
        self._footprint = None


@dataclass(frozen=True)
class IDMTraffic:
    """The simulated vehicles over T + 1 frames (frame 0 = t = 0, then one per step), global frame."""

    columns: np.ndarray
    """int (V,): scene object index of every t = 0 vehicle (the columns below follow this order)."""
    boxes: np.ndarray
    """float64 (T + 1, V, 5): (x, y, heading, length, width) per frame; frame 0 is the logged t = 0 box."""
    velocities: np.ndarray
    """float64 (T + 1, V, 2): global (vx, vy), m/s."""
    present: np.ndarray
    """bool (T + 1, V): frame 0 all True; later, an active IDM agent or a kept parked vehicle."""
    is_idm: np.ndarray
    """bool (V,): the vehicle became an IDM agent."""


class _Manager:
    """nuPlan's IDMAgentManager over one scene: agents, the occupancy map and the stepping."""

    def __init__(
        self,
        scene: ScoringScene,
        cfg: ReactiveTrafficConfig,
        vehicle: VehicleParameters,
        mode: EvalMode,
    ) -> None:
        self.scene, self.cfg, self.vehicle, self.mode = scene, cfg, vehicle, mode
        self.spec = mode == EvalMode.SPEC
        self.lanes = scene_lanes(scene)
        self.intersections = [p for p in scene.map_polygons if p.layer == MapLayer.INTERSECTION]
        graph = scene.lane_graph
        if self.spec and graph is None:
            raise ValueError(
                f"ScoringScene {scene.token!r}: reactive traffic in spec mode follows lane successors, "
                "but the scene has no lane_graph"
            )
        self.successors = {} if graph is None else dict(zip(graph.lane_ids, graph.successors))
        self.light_cols = {lid: k for k, lid in enumerate(scene.traffic_light_lane_ids)}
        self.vehicle_cols = np.flatnonzero(
            np.array([t == "vehicle" for t in scene.object_types], dtype=bool) & scene.object_present[0]
        )
        self.agents: dict[int, _Agent] = {}
        self.parked: dict[int, shapely.Polygon] = {}
        self._build()
        self.initial_agents = frozenset(self.agents)

    # -- construction (nuPlan `build_idm_agents_on_map_rails`, NAVSIM's snap threshold) ------------------

    def _build(self) -> None:
        scene, cfg = self.scene, self.cfg
        boxes0, vel0 = scene.object_boxes[0], scene.object_velocities[0]
        taken = [shapely.polygons(ego_corners(scene.ego_state[None, :3], self.vehicle)[0])]
        for col in self.vehicle_cols:
            box = boxes0[col]
            start = starting_lane(box[:2], float(box[2]), self.lanes, self.intersections, self.spec)
            speed = float(np.hypot(*vel0[col]))
            deviation = None
            if start is not None:
                lane, s = start
                _, on_path = lane.nearest_pose(box[:2])
                deviation = float(np.hypot(*(on_path[:2] - box[:2])))
            if start is None or deviation > cfg.snap_threshold:
                self._maybe_parked(col, speed, deviation)
                continue
            snapped = _box_polygon(*on_path.tolist(), float(box[3]), float(box[4]))
            if any(shapely.intersects(snapped, g) for g in taken):
                continue  # NAVSIM drops it: neither agent nor parked (it is on a lane, near its centerline)
            taken.append(snapped)
            limit = lane.speed_limit
            self.agents[col] = _Agent(
                column=int(col),
                length=float(box[3]),
                width=float(box[4]),
                route=[lane],
                path=lane.path(drop_last=not self.spec),
                progress=s,
                velocity=speed,
                target_velocity=limit if np.isfinite(limit) and limit > 0 else cfg.target_velocity,
                _footprint=snapped,
            )

    def _maybe_parked(self, col: int, speed: float, deviation: float | None) -> None:
        """NAVSIM `add_open_loop_parked_vehicles`: a vehicle that is no agent stays at its t = 0 box if it
        stands still outside every lane and intersection, or sits farther than the snap threshold from
        its lane's centerline."""
        if not self.cfg.add_parked_vehicles:
            return
        box = self.scene.object_boxes[0, col]
        x, y = float(box[0]), float(box[1])
        in_lanes = any(
            shapely.contains_xy(ln.polygon, x, y) for ln in self.lanes.values() if not ln.is_connector
        ) or any(shapely.contains_xy(shapely.polygons(p.exterior), x, y) for p in self.intersections)
        stationary_off_road = speed < self.cfg.parked_speed and not in_lanes
        off_centerline = deviation is not None and deviation > self.cfg.snap_threshold
        if stationary_off_road or off_centerline:
            self.parked[int(col)] = _box_polygon(*box.tolist())

    # -- one step (nuPlan `propagate_agents`) --------------------------------------------------------

    def _red(self, step: int) -> set[str]:
        """Lane connectors red at `step` (2 Hz frames held zero-order, the last frame reused)."""
        red = self.scene.traffic_light_red
        frame = min(int(np.floor(step * self.cfg.dt / FRAME_INTERVAL_S + 1e-9)), red.shape[0] - 1)
        return {lid for lid, k in self.light_cols.items() if red[frame, k]}

    def _plan_route(self, agent: _Agent, red: set[str]) -> None:
        """nuPlan's `plan_route` (spec mode): while less than minimum_path_length + target speed *
        headway of path is left, append the straightest successor that is not red (a connector with a
        light needs it not red), restarting the path at the agent's position."""
        cfg = self.cfg
        while agent.path.end - agent.progress < (
            cfg.minimum_path_length + agent.target_velocity * cfg.headway_time
        ):
            nxt = [
                self.lanes[i]
                for i in self.successors.get(agent.route[-1].id, ())
                if i in self.lanes and i not in red
            ]
            if not nxt:
                return
            new = nxt[int(np.argmin([lane_curvature(ln) for ln in nxt]))]
            agent.route = (agent.route + [new])[-MAX_ROUTE_SEGMENTS:]
            pts, hds = agent.path.to_go(agent.path.clamp(agent.progress))
            agent.path = LanePath(
                np.concatenate([pts, new.baseline.points]), np.concatenate([hds, new.headings]), False
            )
            agent.progress = 0.0
            agent.moved()

    def _stop_lines(self, agent: _Agent, red: set[str]) -> list[shapely.Geometry]:
        """A strip STOP_LINE_DEPTH deep across the entry of every red connector on the agent's route (the
        map has no stop-line polygons; nuPlan uses the connector's stop lines)."""
        out = []
        for lane in agent.route:
            if lane.id in red and lane.is_connector:
                p0 = lane.baseline.interpolate(np.array(0.0))
                strip = box_corners(
                    p0[0] + 0.5 * STOP_LINE_DEPTH * np.cos(p0[2]),
                    p0[1] + 0.5 * STOP_LINE_DEPTH * np.sin(p0[2]),
                    p0[2],
                    0.5 * STOP_LINE_DEPTH,
                    50.0,
                )
                out.append(shapely.intersection(lane.polygon, shapely.polygons(strip)))
        return out

    def step(self, step: int, ego_state: np.ndarray) -> None:
        """Advance every agent by one step against the ego's state (11,) at the previous step."""
        cfg = self.cfg
        ego_box = shapely.polygons(ego_corners(ego_state[None, :3], self.vehicle)[0])
        ego_center = ego_centers(ego_state[None, :3], self.vehicle)[0]
        if self.agents:
            xy = np.array([a.pose()[:2] for a in self.agents.values()])
            far = np.hypot(xy[:, 0] - ego_center[0], xy[:, 1] - ego_center[1]) > cfg.radius
            for col in [c for c, f in zip(list(self.agents), far) if f]:
                del self.agents[col]
        red = self._red(step) if self.spec else set()
        ego_speed = float(np.hypot(ego_state[VX], ego_state[VY]))
        ego_heading = float(ego_state[HEADING])
        agents = list(self.agents.values())
        n = len(agents)
        # The occupancy map as arrays, row 0 the ego and row 1 + j agent j, updated in place as agents
        # move (each agent sees the footprints of the ones before it already moved): geometries (None
        # while not built), bounds (outer boxes while not built), speeds and headings (the leader's speed
        # is taken along its own heading).
        geoms = np.empty(n + 1, dtype=object)
        geoms[0] = ego_box
        bounds = np.empty((n + 1, 4))
        bounds[0] = shapely.bounds(ego_box)
        built = np.ones(n + 1, dtype=bool)
        for j, a in enumerate(agents, 1):
            built[j] = a.built
            geoms[j] = a.footprint if a.built else None
            bounds[j] = a.outer_bounds
        speeds = [ego_speed] + [a.velocity for a in agents]
        headings = [ego_heading] + [a.pose()[2] for a in agents]
        for i, agent in enumerate(agents):
            stops: list[shapely.Geometry] = []
            if self.spec:
                self._plan_route(agent, red)
                stops = self._stop_lines(agent, red)
            pose = agent.pose()
            heading = pose[2]
            line = shapely.linestrings(agent.path.to_go(agent.path.clamp(agent.progress), pose)[0])
            # Leader candidates in the order ego, the other agents, the stop lines (ties go to the first).
            others = np.delete(np.arange(n + 1), i + 1)
            stop_geoms = np.array(stops, dtype=object)
            stop_bounds = shapely.bounds(stop_geoms).reshape(-1, 4)
            # Only geometries whose bounding box meets the line's grown by half the width can touch the
            # corridor: the buffer is built only when one does. A footprint not built yet is tested with
            # its outer box first and built only when that passes, then tested with its own bounds.
            half = agent.width / 2.0
            x0, y0, x1, y1 = shapely.bounds(line)

            reach = (x0 - half, y0 - half, x1 + half, y1 + half)
            near = _meeting_boxes(np.concatenate([bounds[others], stop_bounds]), reach)
            rows = others[near[near < n]]
            lazy = rows[~built[rows]]
            if len(lazy):
                for j in lazy.tolist():
                    geoms[j] = agents[j - 1].footprint
                    bounds[j] = agents[j - 1].outer_bounds
                    built[j] = True
                near = _meeting_boxes(np.concatenate([bounds[others], stop_bounds]), reach)
            cand = np.concatenate([geoms[others], stop_geoms])
            hit = near
            if len(near):
                corridor = shapely.buffer(line, half, cap_style="flat")
                hit = near[shapely.intersects(cand[near], corridor)]
            if len(hit):
                dist = shapely.distance(agent.footprint, cand[hit])
                k = int(hit[int(np.argmin(dist))])
                gap = float(dist.min())
                if k < n:
                    lead_v, lead_h = speeds[others[k]], headings[others[k]]
                else:
                    lead_v, lead_h = 0.0, heading
                lead_speed = lead_v * np.cos(wrap_angle(lead_h - heading))
            else:
                # Free road: the path end is a stopped leader; the gap counts from the box front.
                gap = agent.path.end - agent.progress - agent.length / 2.0
                lead_speed = 0.0
            limit = agent.route[-1].speed_limit  # nuPlan: the last route segment's limit, when it has one
            if np.isfinite(limit) and limit > 0:
                agent.target_velocity = float(limit)
            advance, agent.velocity = idm_step(agent.velocity, gap, lead_speed, agent.target_velocity, cfg)
            agent.progress += advance
            agent.moved()
            agent.project_footprint(cfg.headway_time)
            geoms[i + 1] = None
            bounds[i + 1] = agent.outer_bounds
            built[i + 1] = False
            speeds[i + 1] = agent.velocity
            headings[i + 1] = agent.pose()[2]

    def frame(self) -> tuple[list[int], np.ndarray, np.ndarray]:
        """The columns of the agents and of the kept parked vehicles, their boxes (m, 5) and global
        velocities (m, 2)."""
        agents = list(self.agents.values())
        poses = np.array([a.pose() for a in agents]).reshape(-1, 3)
        dims = np.array([(a.length, a.width) for a in agents]).reshape(-1, 2)
        speed = np.array([a.velocity for a in agents])
        cols = list(self.agents)
        boxes = [np.concatenate([poses, dims], axis=1)]
        vels = [speed[:, None] * np.stack([np.cos(poses[:, 2]), np.sin(poses[:, 2])], axis=-1)]
        live: np.ndarray | None = None
        for col, poly in self.parked.items():
            if col in self.agents:
                continue
            if live is None:
                live = np.array([a.box() for a in agents], dtype=object)
            if len(live) and shapely.intersects(live, poly).any():
                continue  # NAVSIM keeps a parked vehicle only while no agent box overlaps it
            cols.append(col)
            boxes.append(self.scene.object_boxes[0, col][None])
            vels.append(self.scene.object_velocities[0, col][None])
        return cols, np.concatenate(boxes), np.concatenate(vels)


def simulate_idm_traffic(
    scene: ScoringScene,
    ego_states: np.ndarray,
    cfg: ReactiveTrafficConfig,
    vehicle: VehicleParameters,
    mode: EvalMode | str = EvalMode.NAVSIM,
) -> IDMTraffic:
    """The t = 0 vehicles of `scene` driven as IDM agents for len(ego_states) - 1 steps of `cfg.dt`.

    `ego_states` (T + 1, 11) are the simulated ego states (global rear-axle pose, ego-frame velocity) at
    t = 0, dt, ...; step k moves the agents against the ego state of step k - 1 (NAVSIM pairs them so).
    """
    states = np.asarray(ego_states, dtype=np.float64)
    if states.ndim != 2 or states.shape[1] < 5:
        raise ValueError(f"simulate_idm_traffic: ego_states must be (T + 1, 11), got {states.shape}")
    manager = _Manager(scene, cfg, vehicle, EvalMode(mode))
    cols = manager.vehicle_cols
    n_frames = len(states)
    boxes = np.zeros((n_frames, len(cols), 5))
    vels = np.zeros((n_frames, len(cols), 2))
    present = np.zeros((n_frames, len(cols)), dtype=bool)
    boxes[0] = scene.object_boxes[0, cols]
    vels[0] = scene.object_velocities[0, cols]
    present[0] = True
    where = {int(c): j for j, c in enumerate(cols)}
    for k in range(1, n_frames):
        manager.step(k, states[k - 1])
        moved, b, v = manager.frame()
        j = [where[c] for c in moved]
        boxes[k, j], vels[k, j], present[k, j] = b, v, True
    is_idm = np.array([int(c) in manager.initial_agents for c in cols], dtype=bool)
    return IDMTraffic(cols, boxes, vels, present, is_idm)
