"""Scenario recipes per split: which network, traffic, expert behaviour and weather a scene gets, and
the simulation of its episode (everyday, navhard two-stage, navsafe NHTSA pre-crash types)."""

from __future__ import annotations

import copy
import math
from dataclasses import dataclass, field, replace

import numpy as np

from superad_scenes.config import SceneConfig
from superad_scenes.geometry import FastPath
from superad_scenes.network import ALL_RED_S, ROAD_EGO_S, YELLOW_S, NetworkSpec, build_network
from superad_scenes.roadmap import RoadMap
from superad_scenes.traffic import (
    EGO_FRONT,
    EGO_HARD_BRAKE,
    EGO_HEIGHT,
    EGO_LENGTH,
    EGO_WIDTH,
    OVERTAKE_GAP,
    STOP_LINE_BACK,
    MapIndex,
    Pedestrian,
    Simulation,
    Vehicle,
    _segments_cross,
    build_index,
    extend_lanes,
    make_route,
)

T_START = -3.0
"""Global time at which every simulation starts (warm-up before the first history frame)."""

EVERYDAY_TYPES = (
    "lane_follow", "curve", "overtake", "construction", "merge", "diverge", "parked_cars",
    "crosswalk", "junction_straight", "junction_left", "junction_right", "stop_at_red",
    "overtake_stopped",
)  # fmt: skip
HARD_TYPES = ("unprotected_left", "dense_traffic", "merge", "construction", "junction_right", "diverge")
SAFE_TYPES = (
    "lead_stopped", "lead_braking", "cut_in", "pedestrian_crossing", "straight_crossing_paths",
    "left_turn_across_path", "opposite_direction_drift",
)  # fmt: skip


@dataclass
class Episode:
    """A simulated world: map, actors with their logs, and what the sample is about."""

    map: RoadMap
    """The world's map."""
    index: MapIndex
    """Per-map lookups (crosswalk spans, conflicts)."""
    vehicles: list[Vehicle]
    """Simulated vehicles, the ego first; each has a per-step log."""
    pedestrians: list[Pedestrian]
    """Pedestrians (analytic motion)."""
    scenario: str
    """Scenario type tag."""
    weather: str
    """Weather kind (config.WEATHERS)."""
    severity: float
    """Degradation severity in [0, 1]."""
    info: dict = field(default_factory=dict)
    """Extra tags (layout, lanes, density, ...)."""


def _weather(split: str, cfg: SceneConfig, rng: np.random.Generator) -> tuple[str, float]:
    d = cfg.degradation
    kinds = ("fog", "rain", "night", "glare")
    if split == "navhard":
        lo, hi = d.hard_severity
        return kinds[int(rng.integers(4))], float(rng.uniform(lo, hi))
    if split == "navsafe":
        if rng.random() < 0.4:
            return "clear", 0.0
        lo, hi = d.safe_severity
        return kinds[int(rng.integers(4))], float(rng.uniform(lo, hi))
    if rng.random() < d.clear_fraction:
        return "clear", 0.0
    lo, hi = d.everyday_severity
    return kinds[int(rng.integers(4))], float(rng.uniform(lo, hi))


def _road_spec(rng: np.random.Generator, **kw) -> NetworkSpec:
    base = dict(
        layout="road",
        lanes_forward=int(rng.integers(1, 4)),
        lanes_backward=int(rng.choice([0, 1, 1, 2])),
        lane_width=float(rng.uniform(3.2, 3.8)),
        speed_limit=float(rng.choice([11.1, 13.9, 16.7])),
        curvature=(
            float(rng.choice([0.0, 0.0, 1.0, -1.0]) * rng.uniform(0.004, 0.012)),
            float(rng.uniform(-0.01, 0.01)),
        ),
        walkway_width=float(rng.uniform(2.0, 4.0)),
        shoulder=float(rng.choice([0.0, 0.0, 2.5])),
        crosswalk=bool(rng.random() < 0.25),
        parked_cars=0,
    )
    base.update(kw)
    if base["shoulder"] > 0 and "parked_cars" not in kw:
        base["parked_cars"] = int(rng.integers(0, 8))
    return NetworkSpec(**base)


def _junction_spec(rng: np.random.Generator, **kw) -> NetworkSpec:
    base = dict(
        layout=str(rng.choice(["cross", "cross", "tee"])),
        lanes_forward=int(rng.integers(1, 3)),
        lane_width=float(rng.uniform(3.2, 3.7)),
        speed_limit=float(rng.choice([11.1, 13.9])),
        walkway_width=float(rng.uniform(2.0, 3.5)),
        arm_jitter_deg=6.0,
        green_s=float(rng.uniform(9.0, 15.0)),
        light_offset_s=float(rng.uniform(0.0, 60.0)),
    )
    base.update(kw)
    return NetworkSpec(**base)


def _vehicle_dims(rng: np.random.Generator) -> tuple[float, float, float]:
    if rng.random() < 0.1:
        return float(rng.uniform(7.0, 11.0)), float(rng.uniform(2.3, 2.6)), float(rng.uniform(2.8, 3.4))
    return float(rng.uniform(4.2, 5.2)), float(rng.uniform(1.8, 2.05)), float(rng.uniform(1.45, 1.9))


class _Builder:
    """Places the ego, traffic and pedestrians on a map; every draw comes from one rng."""

    def __init__(self, rmap: RoadMap, rng: np.random.Generator) -> None:
        self.map = rmap
        self.rng = rng
        self.vehicles: list[Vehicle] = []
        self.pedestrians: list[Pedestrian] = []
        self.count = 0

    def _id(self, prefix: str) -> str:
        self.count += 1
        return f"{prefix}_{self.count:03d}"

    def ego(self, lane_id: str, s: float, v: float, turn: str | None = None, **kw) -> Vehicle:
        ids = extend_lanes(self.map, lane_id, self.rng, min_length=320.0, turn=turn)
        route = make_route(self.map, ids)
        lane = self.map.lanes[lane_id]
        ego = Vehicle(
            "ego", EGO_LENGTH, EGO_WIDTH, EGO_HEIGHT, route, s, v, v0=lane.speed_limit * 0.95,
            headway=1.4, min_gap=3.0, a_max=1.4, b_comf=2.2, b_max=EGO_HARD_BRAKE, jerk_max=3.0, is_ego=True,
            turn=turn, **kw,
        )  # fmt: skip
        self.vehicles.insert(0, ego)
        return ego

    def vehicle(
        self, lane_id: str, s: float, v: float | None = None, turn: str | None = None, **kw
    ) -> Vehicle:
        length, width, height = kw.pop("dims", None) or _vehicle_dims(self.rng)
        ids = extend_lanes(self.map, lane_id, self.rng, min_length=260.0, turn=turn)
        route = make_route(self.map, ids)
        lane = self.map.lanes[lane_id]
        v0 = kw.pop(
            "v0", lane.speed_limit * float(self.rng.uniform(0.75, 1.1)) * (0.8 if length > 6 else 1.0)
        )
        v_init = v0 * float(self.rng.uniform(0.6, 1.0)) if v is None else v
        headway, a_max = float(self.rng.uniform(1.0, 1.8)), float(self.rng.uniform(1.0, 2.0))
        veh = Vehicle(
            self._id("veh"), length, width, height, route, s, v_init, v0=v0, headway=headway, a_max=a_max,
            turn=turn, **kw,
        )  # fmt: skip
        self.vehicles.append(veh)
        return veh

    def traffic(
        self, density: float, keep_clear: list[tuple[str, float, float]], radius: float = 130.0
    ) -> None:
        """Vehicles on every lane (not connectors) near the ego, spaced like free-flowing traffic."""
        ego = self.vehicles[0]
        ex, ey, _ = ego.route.path.pose1(ego.s)
        for lane in self.map.lanes.values():
            if lane.is_connector:
                continue
            s = float(self.rng.uniform(0.0, 25.0))
            blocks = self.map.blockages.get(lane.id, [])
            while s < lane.length - 5.0:
                x, y, _ = lane.path.pose1(s)
                ok = (x - ex) ** 2 + (y - ey) ** 2 < radius**2
                ok = ok and not any(b0 - 25.0 < s < b1 + 6.0 for b0, b1 in blocks)
                ok = ok and not any(lid == lane.id and lo < s < hi for lid, lo, hi in keep_clear)
                if ok:
                    veh = self.vehicle(lane.id, s)
                    if self.rng.random() < 0.15 and (lane.left_neighbor or lane.right_neighbor):
                        veh.lane_changes = [float(self.rng.uniform(T_START + 1.0, 5.0))]
                s += (
                    9.0
                    + float(self.rng.uniform(0.0, 1.0)) * 10.0
                    + float(self.rng.exponential(30.0 / density))
                )

    def walkers(self, density: float, crossing_prob: float) -> None:
        """Pedestrians strolling along walkways and some crossing at crosswalks."""
        ego = self.vehicles[0]
        ex, ey, _ = ego.route.path.pose1(ego.s + 30.0)
        for area in self.map.areas:
            if area.kind == "walkway" and area.axis is not None:
                axis = area.axis if self.rng.random() < 0.5 else area.axis[::-1].copy()
                path = FastPath(axis)
                for _ in range(int(self.rng.poisson(3.0 * density))):
                    s0 = float(self.rng.uniform(0.0, path.length))
                    x, y, _ = path.pose1(s0)
                    if (x - ex) ** 2 + (y - ey) ** 2 > 80.0**2:
                        continue
                    self.pedestrians.append(
                        Pedestrian(self._id("ped"), path, s0, float(self.rng.uniform(0.9, 1.6)), T_START)
                    )
            elif area.kind == "crosswalk" and area.axis is not None and self.rng.random() < crossing_prob:
                axis = area.axis if self.rng.random() < 0.5 else area.axis[::-1].copy()
                t0 = float(self.rng.uniform(T_START, 4.0))
                self.pedestrians.append(
                    Pedestrian(self._id("ped"), FastPath(axis), 0.0, float(self.rng.uniform(1.1, 1.5)), t0)
                )


def _ego_lane_road(rmap: RoadMap, rng: np.random.Generator) -> str:
    fwd = [lid for lid in rmap.lanes if lid.startswith("lane_fA")]
    return fwd[int(rng.integers(len(fwd)))]


def _drop_overlaps(sim: Simulation) -> None:
    """Remove agents that overlap another vehicle, the ego or a static object at spawn (like NAVSIM's
    log replay removes objects overlapping the ego); spawning is random, so this is the rejection step."""
    import shapely

    from superad_scenes.geometry import box_corners

    boxes = []
    for veh in sim.vehicles:
        x, y, h = veh.pose(sim.t)
        if veh.is_ego:
            x, y = x + 1.461 * math.cos(h), y + 1.461 * math.sin(h)
        boxes.append((x, y, h, veh.length + 0.6, veh.width + 0.4))
    statics = [(o.pose[0], o.pose[1], o.pose[2], o.length, o.width) for o in sim.map.static_objects]
    everything = boxes + statics
    # Two boxes can only touch when their centres are within the sum of their half-diagonals, so shapely
    # (and building its polygons) is needed only for those pairs; the margin covers rounding, so every
    # pair it skips is one shapely would call disjoint, and the same agents are dropped.
    radius = [0.5 * math.hypot(b[3], b[4]) + 0.01 for b in everything]
    polys: dict[int, shapely.Polygon] = {}

    def poly(i: int) -> shapely.Polygon:
        if i not in polys:
            polys[i] = shapely.Polygon(box_corners(*everything[i]))
        return polys[i]

    def overlap(i: int, j: int) -> bool:
        (xi, yi, *_), (xj, yj, *_) = everything[i], everything[j]
        reach = radius[i] + radius[j]
        if (xi - xj) ** 2 + (yi - yj) ** 2 > reach * reach:
            return False
        return poly(i).intersects(poly(j))

    first_static = len(boxes)
    keep = [True] * len(boxes)
    for i in range(1, len(boxes)):
        for j in range(i):
            if keep[j] and overlap(i, j):
                keep[i] = False
                break
        if keep[i] and any(overlap(i, first_static + k) for k in range(len(statics))):
            keep[i] = False
    sim.vehicles = [v for v, k in zip(sim.vehicles, keep) if k]


def build_episode(
    split: str, rng: np.random.Generator, cfg: SceneConfig, scenario: str | None = None
) -> Episode:
    """Draw and set up (not yet run) one scene of a split; ``scenario`` forces the type."""
    if split == "navsafe":
        scenario = scenario or SAFE_TYPES[int(rng.integers(len(SAFE_TYPES)))]
    elif split == "navhard":
        scenario = scenario or HARD_TYPES[int(rng.integers(len(HARD_TYPES)))]
    else:
        scenario = scenario or EVERYDAY_TYPES[int(rng.integers(len(EVERYDAY_TYPES)))]
    weather, severity = _weather(split, cfg, rng)
    if cfg.degradation_override is not None:
        # Drawn first all the same, so the world rng (and with it the world) is the same as without it.
        weather, severity = cfg.degradation_override.weather()
    density = float(rng.uniform(0.4, 1.0)) if split != "navhard" else float(rng.uniform(1.0, 1.6))
    setup = _SETUPS.get(scenario)
    if setup is None:
        raise ValueError(f"unknown scenario type {scenario!r}")
    rmap, builder, info = setup(rng, density)
    # Set after the setup draws: the limit is read only while stepping, so the world rng is untouched.
    next(v for v in builder.vehicles if v.is_ego).brake_limit = cfg.expert_brake_limit
    info["density"] = round(density, 3)
    ep = Episode(
        rmap, build_index(rmap), builder.vehicles, builder.pedestrians, scenario, weather, severity, info
    )
    return ep


# -- everyday scenarios --------------------------------------------------------------------------


def _road_scene(
    rng,
    density,
    spec: NetworkSpec,
    overtake=False,
    clear_ahead: float = 0.0,
    slow_leader: float | None = None,
):
    """The ego on a forward lane of a road; ``slow_leader`` (a speed factor of the ego's desired speed,
    0 = stopped) puts a slow vehicle ahead in its lane, timed so that the ego reaches it and changes
    lanes to pass (M_gt 0 for a reason) around t = 0, with the lane it passes in kept clear."""
    rmap = build_network(spec, rng)
    b = _Builder(rmap, rng)
    lane_id = _ego_lane_road(rmap, rng)
    if spec.construction and rmap.blockages and rng.random() < 0.8:
        # Mostly in the closed lane, so the expert has to leave it (M_gt 0 for a reason).
        lane_id = sorted(rmap.blockages)[0]
    if slow_leader is not None:
        # Pass on the left where there is a left lane (the expert tries the left first).
        passable = [lid for lid in rmap.lanes if lid.startswith("lane_fA") and rmap.lanes[lid].left_neighbor]
        lane_id = passable[int(rng.integers(len(passable)))] if passable else lane_id
    v = rmap.lanes[lane_id].speed_limit * float(rng.uniform(0.6, 0.95))
    s = ROAD_EGO_S - v * (0.0 - T_START)
    ego = b.ego(lane_id, s, v, allow_overtake=overtake or slow_leader is not None)
    clear = [(lane_id, s - 14.0 - v, s + 14.0 + v * 1.5 + clear_ahead)]
    if slow_leader is not None:
        v_slow = ego.v0 * slow_leader
        # The pass starts when the gap falls below OVERTAKE_GAP; aim for a start in [-0.5, 1.5] s at the
        # mean of the ego's current and desired speeds (it speeds up towards v0 until it sees the leader).
        t_pass = float(rng.uniform(-0.5, 1.5))
        closing = 0.5 * (v + ego.v0) - v_slow
        dims = (4.6, 1.9, 1.6) if slow_leader == 0.0 else _vehicle_dims(rng)
        ahead = EGO_FRONT + dims[0] / 2 + OVERTAKE_GAP + closing * (t_pass - T_START)
        b.vehicle(lane_id, s + ahead, v=v_slow, v0=v_slow, dims=dims)
        clear[0] = (lane_id, s - 14.0 - v, s + ahead + 60.0)
        lane = rmap.lanes[lane_id]
        for side in (lane.left_neighbor, lane.right_neighbor):
            if side is not None:
                clear.append((side, s - 40.0, s + ahead + 40.0))
    b.traffic(density, clear)
    b.walkers(density, 0.6)
    return rmap, b, clear


def _setup_road(kind: str):
    def setup(rng, density):
        if kind == "curve":
            spec = _road_spec(rng, curvature=(float(rng.choice([-1, 1]) * rng.uniform(0.008, 0.014)), 0.0))
        elif kind == "construction":
            spec = _road_spec(rng, lanes_forward=int(rng.integers(2, 4)), construction=True)
        elif kind in ("merge", "diverge"):
            spec = _road_spec(
                rng,
                lanes_forward=int(rng.integers(2, 4)) if kind == "merge" else int(rng.integers(1, 3)),
                transition=kind,
            )
        elif kind == "parked_cars":
            spec = _road_spec(rng, shoulder=2.5, parked_cars=int(rng.integers(3, 9)))
        elif kind == "crosswalk":
            spec = _road_spec(rng, crosswalk=True)
        elif kind in ("overtake", "overtake_stopped"):
            spec = _road_spec(rng, lanes_forward=int(rng.integers(2, 4)))
        else:
            spec = _road_spec(rng)
        slow = {"overtake": float(rng.uniform(0.25, 0.5)), "overtake_stopped": 0.0}.get(kind)
        rmap, b, clear = _road_scene(rng, density, spec, overtake=kind == "lane_follow", slow_leader=slow)
        return rmap, b, {"layout": "road", "lanes": spec.lanes_forward, "two_way": spec.lanes_backward > 0}

    return setup


def _junction_scene(
    rng, density, turn: str, spec: NetworkSpec | None = None, dist: float | None = None, **ego_kw
):
    spec = spec or _junction_spec(rng)
    rmap = build_network(spec, rng)
    b = _Builder(rmap, rng)
    n = spec.lanes_forward
    lane_id = (
        "lane_a0_in0"
        if turn == "left"
        else f"lane_a0_in{n - 1}"
        if turn == "right"
        else f"lane_a0_in{int(rng.integers(n))}"
    )
    lane = rmap.lanes[lane_id]
    succ_turns = {rmap.lanes[s].turn for s in lane.successors}
    if turn not in succ_turns:
        turn = sorted(succ_turns)[0]
    v = lane.speed_limit * float(rng.uniform(0.5, 0.9))
    dist = float(rng.uniform(8.0, 45.0)) if dist is None else dist
    s = lane.length - STOP_LINE_BACK - dist - v * (0.0 - T_START) * 0.8
    b.ego(lane_id, s, v, turn=turn, **ego_kw)
    clear = [(lane_id, s - 14.0 - v, s + 14.0 + v * 1.5)]
    return rmap, b, clear, turn


def _setup_junction(kind: str):
    def setup(rng, density):
        turn = {"junction_left": "left", "junction_right": "right", "unprotected_left": "left"}.get(
            kind, "straight"
        )
        rmap, b, clear, turn = _junction_scene(rng, density, turn)
        b.traffic(density * (1.4 if kind == "unprotected_left" else 1.0), clear)
        b.walkers(density, 0.5)
        return rmap, b, {"layout": rmap.layout, "turn": turn}

    return setup


def _setup_stop_at_red(rng, density):
    spec = _junction_spec(rng)
    # Ego (arm 0, phase 0) turns red shortly before t = 0: the cycle position at t = 0 is green + yellow + x.
    cycle = 2 * (spec.green_s + YELLOW_S + ALL_RED_S)
    offset = (spec.green_s + YELLOW_S + float(rng.uniform(-2.5, 1.0))) % cycle
    spec = replace(spec, light_offset_s=offset)
    rmap, b, clear, turn = _junction_scene(
        rng, density, "straight", spec, dist=float(rng.uniform(15.0, 35.0))
    )
    b.traffic(density, clear)
    b.walkers(density, 0.5)
    return rmap, b, {"layout": rmap.layout, "turn": turn}


def _setup_dense(rng, density):
    spec = _road_spec(rng, lanes_forward=int(rng.integers(2, 4)))
    rmap, b, clear = _road_scene(rng, density, spec, overtake=True)
    # A dense pack: extra slower traffic in every forward lane.
    for lid in rmap.lanes:
        if lid.startswith("lane_fA"):
            for k in range(3):
                s = ROAD_EGO_S + 20.0 + 25.0 * k + float(rng.uniform(0, 8))
                if not any(lid == c and lo < s < hi for c, lo, hi in clear):
                    b.vehicle(lid, s, v0=rmap.lanes[lid].speed_limit * 0.5)
    return rmap, b, {"layout": "road", "lanes": spec.lanes_forward}


# -- navsafe (NHTSA pre-crash typology) ------------------------------------------------------------


def _setup_lead(kind: str):
    def setup(rng, density):
        spec = _road_spec(rng, lanes_forward=int(rng.integers(1, 3)), construction=False, crosswalk=False)
        rmap, b, clear = _road_scene(rng, density * 0.6, spec, clear_ahead=150.0)
        ego = b.vehicles[0]
        lane = ego.route.lane_ids[0]
        if kind == "lead_stopped":
            gap = float(rng.uniform(45.0, 70.0)) + ego.v * 4.0
            b.vehicle(lane, ego.s + gap, v=0.0, v0=0.0, dims=(4.6, 1.9, 1.6))
        else:
            t_brake = float(rng.uniform(0.0, 1.5))
            decel = float(rng.uniform(4.0, 6.5))
            lead = b.vehicle(lane, ego.s + 22.0 + ego.v * 1.6, v=ego.v, v0=ego.v0 * 1.0, dims=(4.6, 1.9, 1.6))
            lead.script_accel = lambda t, v, t_b=t_brake, d=decel: -d if t >= t_b else None
            lead.b_max = decel
        return rmap, b, {"layout": "road"}

    return setup


def _setup_cut_in(rng, density):
    spec = _road_spec(rng, lanes_forward=int(rng.integers(2, 4)), construction=False, transition="none")
    rmap = build_network(spec, rng)
    b = _Builder(rmap, rng)
    lanes = [lid for lid in rmap.lanes if lid.startswith("lane_fA")]
    k = int(rng.integers(len(lanes)))
    lane_id = lanes[k]
    v = rmap.lanes[lane_id].speed_limit * float(rng.uniform(0.7, 0.95))
    s = ROAD_EGO_S - v * (0.0 - T_START)
    ego = b.ego(lane_id, s, v)
    side = rmap.lanes[lane_id].left_neighbor or rmap.lanes[lane_id].right_neighbor
    t_cut = float(rng.uniform(-0.5, 1.0))
    ahead = float(rng.uniform(6.0, 12.0))
    v_cut = v * float(rng.uniform(0.8, 0.95))
    # Start so the cutter is `ahead` metres in front of the ego's bumper when it starts to cut in.
    s_cut = s + v * (t_cut - T_START) + 4.0 + ahead - v_cut * (t_cut - T_START)
    cutter = b.vehicle(side, s_cut, v=v_cut, v0=v_cut, dims=(4.7, 1.9, 1.6))
    cutter.cut_in = (t_cut, lane_id)
    clear = [(lane_id, s - 20.0, s + 200.0), (side, s - 20.0, s + 200.0)]
    b.traffic(density * 0.6, clear)
    b.walkers(density, 0.3)
    return (
        rmap,
        b,
        {"layout": "road", "lanes": spec.lanes_forward, "cut_in_time": round(t_cut, 3), "ego_v": ego.v},
    )


def _setup_ped_crossing(rng, density):
    spec = _road_spec(rng, crosswalk=False, construction=False, transition="none", shoulder=0.0)
    rmap, b, clear = _road_scene(rng, density * 0.5, spec)
    ego = b.vehicles[0]
    t_hit = float(rng.uniform(2.0, 3.5))
    # Where the ego would be at t_hit at constant speed; the pedestrian reaches the ego lane then.
    s_meet = ego.s + ego.v * (t_hit - T_START) + 6.0
    x, y, h = ego.route.path.pose1(s_meet)
    nrm = np.array([-math.sin(h), math.cos(h)])
    side = 1.0 if rng.random() < 0.5 else -1.0
    start = np.array([x, y]) + side * nrm * 12.0
    end = np.array([x, y]) - side * nrm * 12.0
    speed = float(rng.uniform(1.2, 1.8))
    t0 = t_hit - 11.0 / speed
    b.pedestrians.append(Pedestrian("ped_cross", FastPath(np.stack([start, end])), 0.0, speed, t0))
    return rmap, b, {"layout": "road"}


def _conflict_s(a: np.ndarray, b: np.ndarray) -> tuple[float, float] | None:
    from superad_scenes.geometry import arc_lengths

    hit, t, u = _segments_cross(a[:-1, None], a[1:, None], b[None, :-1], b[None, 1:])
    if not hit.any():
        return None
    i, j = np.argwhere(hit)[0]
    sa, sb = arc_lengths(a), arc_lengths(b)
    return float(sa[i] + t[i, j] * (sa[i + 1] - sa[i])), float(sb[j] + u[i, j] * (sb[j + 1] - sb[j]))


def _setup_crossing(kind: str):
    def setup(rng, density):
        spec = _junction_spec(rng, layout="cross", green_s=18.0)
        cycle = 2 * (spec.green_s + YELLOW_S + ALL_RED_S)
        spec = replace(spec, light_offset_s=(0.0 - T_START) % cycle)  # ego's phase green from T_START
        ego_turn = "left" if (kind == "left_turn_across_path" and rng.random() < 0.5) else "straight"
        rmap, b, clear, ego_turn = _junction_scene(
            rng, density * 0.5, ego_turn, spec, dist=float(rng.uniform(10.0, 25.0))
        )
        ego = b.vehicles[0]
        conn = next(lid for lid in ego.route.lane_ids if rmap.lanes[lid].is_connector)
        k = ego.route.index[conn]
        if kind == "straight_crossing_paths":
            arm, other_turn = int(rng.choice([1, 3])), "straight"
        elif ego_turn == "left":
            arm, other_turn = 2, "straight"
        else:
            arm, other_turn = 2, "left"
        cands = [
            lid for lid in rmap.lanes if lid.startswith(f"conn_a{arm}") and rmap.lanes[lid].turn == other_turn
        ]
        hit = None
        for other in cands:
            hit = _conflict_s(rmap.lanes[conn].centerline, rmap.lanes[other].centerline)
            if hit is not None:
                break
        if hit is not None:
            s_ego_c, s_oth_c = hit
            # Time the ego reaches the conflict point driving freely; the other arrives then too.
            d_ego = ego.route.starts[k] + s_ego_c - ego.s
            t_meet = T_START + d_ego / max(ego.v, 1.0) + float(rng.uniform(-0.3, 0.5))
            in_lane = rmap.lanes[other].predecessors[0]
            v_o = rmap.lanes[in_lane].speed_limit * float(rng.uniform(0.8, 1.0))
            s_o = rmap.lanes[in_lane].length + s_oth_c - v_o * (t_meet - T_START)
            b.vehicle(
                in_lane, s_o, v=v_o, v0=v_o, turn=other_turn, dims=(4.7, 1.9, 1.6),
                ignore_lights=True, ignore_yield=True,
            )  # fmt: skip
            clear.append((in_lane, s_o - 30.0, s_o + 30.0))
        b.traffic(density * 0.5, clear)
        b.walkers(density, 0.3)
        return rmap, b, {"layout": "cross", "turn": ego_turn}

    return setup


def _setup_drift(rng, density):
    spec = _road_spec(rng, lanes_forward=1, lanes_backward=1, transition="none", construction=False)
    rmap, b, clear = _road_scene(rng, density * 0.4, spec)
    ego = b.vehicles[0]
    t_meet = float(rng.uniform(2.5, 4.0))
    v_o = rmap.lanes["lane_b0"].speed_limit * float(rng.uniform(0.7, 0.95))
    x, y, _ = ego.route.path.pose1(ego.s + ego.v * (t_meet - T_START) + 5.0)
    s_meet, _ = rmap.lanes["lane_b0"].path.project(np.array([[x, y]]))
    s_o = float(s_meet[0]) - v_o * (t_meet - T_START)
    # Remove oncoming traffic that would sit on the drifter.
    b.vehicles[:] = [
        v for v in b.vehicles if v.is_ego or not (v.route.lane_ids[0] == "lane_b0" and abs(v.s - s_o) < 40)
    ]
    drifter = b.vehicle("lane_b0", s_o, v=v_o, v0=v_o, dims=(4.8, 1.95, 1.6))
    peak = spec.lane_width * float(rng.uniform(0.55, 0.9))
    drifter.drift = (t_meet, 2.0, 2.5, peak)
    return rmap, b, {"layout": "road"}


_SETUPS = {
    "lane_follow": _setup_road("lane_follow"),
    "curve": _setup_road("curve"),
    "overtake": _setup_road("overtake"),
    "overtake_stopped": _setup_road("overtake_stopped"),
    "construction": _setup_road("construction"),
    "merge": _setup_road("merge"),
    "diverge": _setup_road("diverge"),
    "parked_cars": _setup_road("parked_cars"),
    "crosswalk": _setup_road("crosswalk"),
    "junction_straight": _setup_junction("junction_straight"),
    "junction_left": _setup_junction("junction_left"),
    "junction_right": _setup_junction("junction_right"),
    "unprotected_left": _setup_junction("unprotected_left"),
    "stop_at_red": _setup_stop_at_red,
    "dense_traffic": _setup_dense,
    "lead_stopped": _setup_lead("lead_stopped"),
    "lead_braking": _setup_lead("lead_braking"),
    "cut_in": _setup_cut_in,
    "pedestrian_crossing": _setup_ped_crossing,
    "straight_crossing_paths": _setup_crossing("straight_crossing_paths"),
    "left_turn_across_path": _setup_crossing("left_turn_across_path"),
    "opposite_direction_drift": _setup_drift,
}


def run_episode(ep: Episode, rng: np.random.Generator, until: float) -> Simulation:
    """Simulate from T_START to ``until`` (global s); agents overlapping at spawn are dropped first."""
    sim = Simulation(ep.map, ep.vehicles, ep.pedestrians, T_START, rng, ep.index)
    _drop_overlaps(sim)
    ep.vehicles = sim.vehicles
    sim.run(until)
    return sim


BRANCH_BRAKE = 1.5
"""Deceleration (m/s^2) a sped-up stage-2 ego must need at most to match its leader's speed in time."""
DRIFT_PER_SPEED = 0.08
"""Stage-2 sideways ease (m) allowed per m/s of ego speed: a car moves sideways only by driving, so a
slow ego eased as far as a fast one would swing its heading (yaw acceleration) beyond any comfort bound;
0.08 s keeps the heading change of a 3 s ease near 0.05 rad at any speed."""


def branch(
    sim: Simulation,
    t_branch: float,
    t_start: float,
    amount: float,
    side: float,
    speed_scale: float,
    until: float,
) -> Simulation:
    """A stage-2 follow-up: restart the world from its state at ``t_branch`` with the ego's speed scaled
    and the ego easing sideways until ``t_start`` (its new t = 0), then recovering to its lane centre.

    ``amount`` in [0, 1] scales the offset up to what keeps the ego inside its lane; ``side`` +1 is
    left, -1 right.
    """
    vehicles = []
    for veh in sim.vehicles:
        entries = [e for e in veh.log if e[0] <= t_branch + 1e-9]
        if not entries:
            continue
        t, route, s, v, a, lat0, lat_t0, lat_dur, _ = entries[-1]
        clone = copy.copy(veh)
        clone.route, clone.s, clone.v, clone.a = route, s, v, a
        clone.lat0, clone.lat_t0, clone.lat_dur = lat0, lat_t0, lat_dur
        clone.log = list(entries[:-1])
        clone.lane_changes = [x for x in veh.lane_changes if x > t_branch]
        # Its own copy of the yellow-light decisions, so a branch never writes into the parent world's
        # vehicles (several branches restart from one stored parent).
        clone.yellow_plan = dict(veh.yellow_plan)
        if clone.is_ego:
            clone.v = v * speed_scale
            # Stay inside the lane: pushing into a neighbour lane puts the ego on top of traffic that
            # does not expect it there.
            lane = sim.map.lanes[route.lane_ids[route.lane_at(s)]]
            limit = min(max(0.0, (lane.width - EGO_WIDTH) / 2 - 0.1), DRIFT_PER_SPEED * clone.v)
            clone.drift = (t_start, t_start - t_branch, 4.0, side * amount * limit)
        vehicles.append(clone)
    out = Simulation(sim.map, vehicles, sim.pedestrians, t_branch, sim.rng, sim.index)
    ego = next((v for v in vehicles if v.is_ego), None)
    if ego is not None and speed_scale > 1.0:
        # A faster follow-up only up to the speed from which the ego can still match its leader (or stop
        # for what is ahead) at a comfortable deceleration: beyond it the follow-up starts with an
        # emergency stop in its own history, which no planner can make comfortable.
        gap, v_lead = out._lead(vehicles.index(ego), out._occupancy(), out._crosswalk_busy())
        room = max(gap - ego.min_gap, 0.0)
        v_safe = v_lead + math.sqrt(2.0 * BRANCH_BRAKE * room) if gap < math.inf else math.inf
        ego.v = max(ego.v / speed_scale, min(ego.v, v_safe))
    out.run(until)
    return out
