"""Seeded road-network generator: multi-lane roads (straight, arcs, S-curves, merges, diverges) and
3/4-way signalised junctions, with walkways, crosswalks, construction zones and parked cars.

Conventions: driving on the right; a lane's ``left_neighbor`` is the same-direction lane towards the
road centre. All geometry is global (metres).
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache

import numpy as np

from superad_scenes.geometry import Path, arc_lengths, offset_polyline, vertex_normals, wrap_angle
from superad_scenes.roadmap import Area, Lane, Roadblock, RoadMap, StaticObject, TrafficLight

#: Network layouts the generator can build.
LAYOUTS = ("road", "cross", "tee")
#: Lane-count change of a road layout ('none', 'merge': one lane ends, 'diverge': one lane is added).
TRANSITIONS = ("none", "merge", "diverge")


@dataclass(frozen=True)
class NetworkSpec:
    """What to build; drawn by ``draw_spec`` from the scenario, or set by hand in tests."""

    layout: str = "road"
    """One of LAYOUTS."""
    lanes_forward: int = 2
    """Road: lanes in the ego direction before a transition; junction: lanes per direction on each arm."""
    lanes_backward: int = 1
    """Road: oncoming lanes (0 = one-way road)."""
    lane_width: float = 3.5
    """Lane width (metres)."""
    speed_limit: float = 13.9
    """Speed limit (m/s)."""
    curvature: tuple[float, float] = (0.0, 0.0)
    """Road: curvature (1/m) of its two curved stretches (0 = straight; opposite signs = S-curve)."""
    transition: str = "none"
    """Road: one of TRANSITIONS, starting ahead of the ego's spawn point."""
    walkway_width: float = 3.0
    """Walkway width (metres)."""
    shoulder: float = 0.0
    """Road: width of a parking shoulder between the outer lane and the walkway (0 = none)."""
    crosswalk: bool = False
    """Road: a mid-block crosswalk ahead of the ego."""
    construction: bool = False
    """Road: a construction zone (cones, barrier) blocking one forward lane ahead of the ego."""
    parked_cars: int = 0
    """Road: parked cars on the shoulder (needs shoulder > 0)."""
    arm_jitter_deg: float = 0.0
    """Junction: random rotation of each arm about its nominal direction (degrees)."""
    green_s: float = 10.0
    """Junction: green time of each signal phase (s)."""
    light_offset_s: float = 0.0
    """Junction: signal cycle position at global time 0 (s)."""


#: Arc length of the ego spawn region along a road layout's reference line (metres from its start).
ROAD_LENGTH = 420.0
ROAD_EGO_S = 150.0
JUNCTION_ARM = 160.0
_STEP = 2.0
YELLOW_S = 4.0
"""Yellow time of every signal phase (s)."""
ALL_RED_S = 1.0
"""All-red clearance between phases (s)."""
KERB = 0.6
"""Paved margin (m) between the outer lane line and the kerb, part of the roadblock (as in nuPlan)."""


def _ref_line(curvature: tuple[float, float]) -> np.ndarray:
    """Reference polyline: straight, first curve around the ego, straight, second curve, straight."""
    s = np.arange(0.0, ROAD_LENGTH + _STEP / 2, _STEP)
    kappa = np.zeros_like(s)
    # Curves ramp in and out linearly over 30 m (clothoid transitions keep yaw acceleration bounded).
    for k0, (a, b) in zip(curvature, ((90.0, 230.0), (270.0, 380.0))):
        ramp = np.clip(np.minimum(s - a, b - s) / 30.0, 0.0, 1.0)
        kappa += k0 * ramp
    heading = np.concatenate([[0.0], np.cumsum(kappa[:-1] * _STEP)])
    xy = np.zeros((len(s), 2))
    xy[1:, 0] = np.cumsum(np.cos(heading[:-1]) * _STEP)
    xy[1:, 1] = np.cumsum(np.sin(heading[:-1]) * _STEP)
    return xy


def _strip(ref: np.ndarray, left: float, right: float, normals: np.ndarray | None = None) -> np.ndarray:
    """Polygon ring of the band between lateral offsets ``right < left`` of a polyline (``normals``: its
    ``vertex_normals`` where the caller has them)."""
    if normals is None:
        normals = vertex_normals(ref)
    return np.concatenate([offset_polyline(ref, left, normals), offset_polyline(ref, right, normals)[::-1]])


def _smoothstep(u: np.ndarray) -> np.ndarray:
    u = np.clip(u, 0.0, 1.0)
    return u * u * u * (10 - 15 * u + 6 * u * u)


def _link(lanes: dict[str, Lane], a: str, b: str) -> None:
    lanes[a].successors.append(b)
    lanes[b].predecessors.append(a)


def _set_neighbors(lanes: dict[str, Lane], ids: list[str]) -> None:
    """Ids ordered left to right (towards the kerb) become lane-change neighbours."""
    for left, right in zip(ids[:-1], ids[1:]):
        lanes[left].right_neighbor = right
        lanes[right].left_neighbor = left
    for i, lid in enumerate(ids):
        lanes[lid].left_marking = "dashed" if i > 0 else lanes[lid].left_marking
        lanes[lid].right_marking = "dashed" if i < len(ids) - 1 else "solid"


def build_road(spec: NetworkSpec, rng: np.random.Generator) -> RoadMap:
    """A long road along a curved reference line with an optional lane-count transition."""
    w = spec.lane_width
    ref = _ref_line(spec.curvature)
    # Every lane, kerb and walkway is an offset of the reference line: its normals are computed once.
    ref_n = vertex_normals(ref)
    s_ref = arc_lengths(ref)
    lanes: dict[str, Lane] = {}
    roadblocks: dict[str, Roadblock] = {}
    areas: list[Area] = []
    statics: list[StaticObject] = []
    blockages: dict[str, list[tuple[float, float]]] = {}
    two_way = spec.lanes_backward > 0
    n_a = spec.lanes_forward
    n_b = n_a - 1 if spec.transition == "merge" else n_a + 1 if spec.transition == "diverge" else n_a
    n_b = max(n_b, 1)
    # Forward lanes sit right of the reference on two-way roads; a one-way road is centred on it.
    left_edge = 0.0 if two_way else n_a * w / 2

    def fwd_offset(k: int) -> float:
        return left_edge - (k + 0.5) * w

    t0, t1 = ROAD_EGO_S + 60.0, ROAD_EGO_S + 100.0  # transition zone, ahead of the ego spawn
    sections = [(0.0, t0, n_a, "A"), (t1, ROAD_LENGTH, n_b, "B")]
    if spec.transition == "none":
        sections = [(0.0, ROAD_LENGTH, n_a, "A")]

    def mask(a: float, b: float) -> np.ndarray:
        return (s_ref >= a - 1e-9) & (s_ref <= b + 1e-9)

    def span(a: float, b: float) -> np.ndarray:
        return ref[mask(a, b)]

    def lane_line(offset: np.ndarray | float, a: float, b: float) -> np.ndarray:
        # Offset the whole reference then cut, so adjoining pieces share their end vertices exactly.
        return offset_polyline(ref, offset, ref_n)[mask(a, b)]

    fwd_ids: dict[str, list[str]] = {}
    for a, b, n, tag in sections:
        seg = span(a, b)
        ids = []
        for k in range(n):
            lid = f"lane_f{tag}{k}"
            lanes[lid] = Lane(
                lid,
                lane_line(fwd_offset(k), a, b),
                w,
                spec.speed_limit,
                f"rb_f{tag}",
                left_marking="double" if (two_way and k == 0) else "solid",
            )
            ids.append(lid)
        _set_neighbors(lanes, ids)
        if two_way:
            lanes[ids[0]].left_marking = "double"
        fwd_ids[tag] = ids
        top = left_edge if two_way else left_edge + KERB
        roadblocks[f"rb_f{tag}"] = Roadblock(f"rb_f{tag}", ids, _strip(seg, top, left_edge - n * w - KERB))
    if spec.transition != "none":
        seg = span(t0, t1)
        u = _smoothstep((s_ref - t0) / (t1 - t0))
        pairs = [(k, k) for k in range(min(n_a, n_b))]
        if spec.transition == "merge":
            pairs.append((n_a - 1, n_b - 1))
        elif spec.transition == "diverge":
            pairs.append((n_a - 1, n_b - 1))
        ids = []
        for i, j in pairs:
            cid = f"conn_f{i}_{j}"
            off = fwd_offset(i) + (fwd_offset(j) - fwd_offset(i)) * u
            lanes[cid] = Lane(
                cid, lane_line(off, t0, t1), w, spec.speed_limit, "rbc_f", is_connector=True,
                turn="straight" if i == j else ("left" if j < i else "right"),
                left_marking="none", right_marking="none",
            )  # fmt: skip
            _link(lanes, fwd_ids["A"][i], cid)
            _link(lanes, cid, fwd_ids["B"][j])
            ids.append(cid)
        n_max = max(n_a, n_b)
        top = left_edge if two_way else left_edge + KERB
        roadblocks["rbc_f"] = Roadblock("rbc_f", ids, _strip(seg, top, left_edge - n_max * w - KERB), True)
        for lid in ids:
            lanes[lid].left_marking = "double" if two_way and lanes[lid].centerline is not None else "none"
    bwd_ids: list[str] = []
    if two_way:
        for k in range(spec.lanes_backward):
            lid = f"lane_b{k}"
            lanes[lid] = Lane(
                lid, offset_polyline(ref, (k + 0.5) * w, ref_n)[::-1].copy(), w, spec.speed_limit, "rb_b",
                direction="backward", left_marking="double" if k == 0 else "dashed",
            )  # fmt: skip
            bwd_ids.append(lid)
        _set_neighbors(lanes, bwd_ids)
        lanes[bwd_ids[0]].left_marking = "double"
        roadblocks["rb_b"] = Roadblock(
            "rb_b", bwd_ids, _strip(ref, spec.lanes_backward * w + KERB, 0.0, ref_n)
        )

    # Kerb offsets per side (left = beyond the oncoming lanes, right = beyond the forward lanes).
    n_right = max(n_a, n_b)
    right_kerb = left_edge - n_right * w - KERB
    left_kerb = (spec.lanes_backward * w if two_way else left_edge) + KERB
    if spec.shoulder > 0:
        areas.append(Area("carpark_r", "carpark", _strip(ref, right_kerb, right_kerb - spec.shoulder, ref_n)))
        right_kerb -= spec.shoulder
    gap = 0.3
    ww = spec.walkway_width
    areas.append(
        Area("walk_r", "walkway", _strip(ref, right_kerb - gap, right_kerb - gap - ww, ref_n),
             offset_polyline(ref, right_kerb - gap - ww / 2, ref_n))
    )  # fmt: skip
    areas.append(
        Area("walk_l", "walkway", _strip(ref, left_kerb + gap + ww, left_kerb + gap, ref_n),
             offset_polyline(ref, left_kerb + gap + ww / 2, ref_n))
    )  # fmt: skip
    ref_path = Path(ref)
    if spec.crosswalk:
        cs = ROAD_EGO_S + rng.uniform(30.0, 55.0)
        seg = span(cs - 2.0, cs + 2.0)
        ring = np.concatenate(
            [offset_polyline(seg, left_kerb + gap)[[0, -1]], offset_polyline(seg, right_kerb - gap)[[-1, 0]]]
        )
        mid = ref_path.pose(cs)
        nrm = np.array([-np.sin(mid[2]), np.cos(mid[2])])
        axis = np.array(
            [mid[:2] + nrm * (left_kerb + gap + ww / 2), mid[:2] + nrm * (right_kerb - gap - ww / 2)]
        )
        areas.append(Area("crosswalk_0", "crosswalk", ring, axis))
    if spec.construction and n_a >= 2:
        k = int(rng.integers(0, n_a)) if rng.random() < 0.3 else n_a - 1
        lid = fwd_ids["A"][k]
        zs = ROAD_EGO_S + rng.uniform(35.0, 50.0)
        ze = min(zs + rng.uniform(20.0, 35.0), t0 - 5.0 if spec.transition != "none" else ROAD_LENGTH - 20)
        lane = lanes[lid]
        s0, _ = lane.path.project(ref_path.pose(zs)[None, :2])
        s1, _ = lane.path.project(ref_path.pose(ze)[None, :2])
        blockages[lid] = [(float(s0[0]) - 1.0, float(s1[0]) + 1.0)]
        for i, s in enumerate(np.arange(float(s0[0]), float(s1[0]), 4.0)):
            for side in (-0.35, 0.35):
                p = lane.path.pose(s, side * w)
                statics.append(StaticObject(f"cone_{i}_{side:+.0f}", "traffic_cone", p, 0.4, 0.4, 0.7))
        p = lane.path.pose(float(s0[0]) - 0.5)
        statics.append(
            StaticObject("barrier_0", "barrier", np.array([p[0], p[1], p[2] + np.pi / 2]), 0.5, w * 0.8, 1.0)
        )
    if spec.parked_cars and spec.shoulder > 0:
        slots = np.sort(rng.choice(np.arange(40.0, ROAD_LENGTH - 40.0, 8.0), spec.parked_cars, replace=False))
        for i, s in enumerate(slots):
            p = ref_path.pose(s, right_kerb + spec.shoulder / 2)
            length = rng.uniform(4.2, 5.0)
            statics.append(StaticObject(f"parked_{i}", "parked_vehicle", p, length, 1.9, 1.5))
    layout = "road"
    return RoadMap(lanes, roadblocks, areas, statics, {}, layout, blockages)


@lru_cache(maxsize=4)
def _bernstein3(n: int) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """The cubic Bernstein weights ``(n, 1)`` at n even steps of t in [0, 1], each computed as _bezier's
    expression groups it (``3 * (1 - t) ** 2 * t`` is ``((3 * (1 - t) ** 2) * t)``), so a curve built
    from them has the bits of the expression written out. Read-only: shared by every call."""
    t = np.linspace(0.0, 1.0, n)[:, None]
    weights = ((1 - t) ** 3, 3 * (1 - t) ** 2 * t, 3 * (1 - t) * t**2, t**3)
    for b in weights:
        b.flags.writeable = False
    return weights


def _bezier(p0, h0, p1, h1, n: int = 16) -> np.ndarray:
    d = np.linalg.norm(p1 - p0)
    turn = abs(float(wrap_angle(h1 - h0)))
    k = d * (0.35 if turn < 0.3 else 0.5)
    c0 = p0 + k * np.array([np.cos(h0), np.sin(h0)])
    c1 = p1 - k * np.array([np.cos(h1), np.sin(h1)])
    b0, b1, b2, b3 = _bernstein3(n)
    return b0 * p0 + b1 * c0 + b2 * c1 + b3 * p1


def build_junction(spec: NetworkSpec, rng: np.random.Generator) -> RoadMap:
    """A 4-way ('cross') or T ('tee') signalised junction centred on the origin."""
    w = spec.lane_width
    n = spec.lanes_forward
    base = [0.0, 90.0, 180.0, 270.0] if spec.layout == "cross" else [0.0, 90.0, 180.0]
    angles = [np.deg2rad(a + rng.uniform(-spec.arm_jitter_deg, spec.arm_jitter_deg)) for a in base]
    half = n * w
    radius = half + 6.0
    lanes: dict[str, Lane] = {}
    roadblocks: dict[str, Roadblock] = {}
    areas: list[Area] = []
    arm_in: dict[int, list[str]] = {}
    arm_out: dict[int, list[str]] = {}
    mouths = []
    gap = 0.3
    for a, th in enumerate(angles):
        u = np.array([np.cos(th), np.sin(th)])
        ref = np.array([u * radius, u * (radius + JUNCTION_ARM)])
        ref = np.linspace(ref[0], ref[1], 9)
        ref_n = vertex_normals(ref)
        outs, ins = [], []
        for k in range(n):
            oid, iid = f"lane_a{a}_out{k}", f"lane_a{a}_in{k}"
            lanes[oid] = Lane(
                oid, offset_polyline(ref, -(k + 0.5) * w, ref_n), w, spec.speed_limit, f"rb_a{a}_out"
            )
            lanes[iid] = Lane(
                iid, offset_polyline(ref, (k + 0.5) * w, ref_n)[::-1].copy(), w, spec.speed_limit,
                f"rb_a{a}_in", direction="backward",
            )  # fmt: skip
            outs.append(oid)
            ins.append(iid)
        _set_neighbors(lanes, outs)
        _set_neighbors(lanes, ins)
        lanes[outs[0]].left_marking = lanes[ins[0]].left_marking = "double"
        arm_out[a], arm_in[a] = outs, ins
        roadblocks[f"rb_a{a}_out"] = Roadblock(f"rb_a{a}_out", outs, _strip(ref, 0.0, -half - KERB, ref_n))
        roadblocks[f"rb_a{a}_in"] = Roadblock(
            f"rb_a{a}_in", ins, _strip(ref, half + KERB, 0.0, ref_n)[::-1].copy()
        )
        ww = spec.walkway_width
        areas.append(
            Area(f"walk_a{a}_r", "walkway", _strip(ref, -half - KERB - gap, -half - KERB - gap - ww, ref_n),
                 offset_polyline(ref, -half - KERB - gap - ww / 2, ref_n))
        )  # fmt: skip
        areas.append(
            Area(f"walk_a{a}_l", "walkway", _strip(ref, half + KERB + gap + ww, half + KERB + gap, ref_n),
                 offset_polyline(ref, half + KERB + gap + ww / 2, ref_n))
        )  # fmt: skip
        # Crosswalk across the arm, just outside the intersection box.
        cw = np.array([u * (radius + 0.5), u * (radius + 4.5)])
        nrm = np.array([-u[1], u[0]])
        c_mid = u * (radius + 2.5)
        axis = np.array(
            [c_mid + nrm * (half + KERB + gap + ww / 2), c_mid - nrm * (half + KERB + gap + ww / 2)]
        )
        areas.append(
            Area(f"crosswalk_a{a}", "crosswalk", _strip(cw, half + KERB + gap, -half - KERB - gap), axis)
        )
        mouths += [
            u * radius + nrm * (half + KERB + gap + spec.walkway_width),
            u * radius - nrm * (half + KERB + gap + spec.walkway_width),
        ]
    # Intersection: the convex hull of the arm mouths (angle-sorted mouth corners).
    mouths = np.array(mouths)
    order = np.argsort(np.arctan2(mouths[:, 1], mouths[:, 0]))
    isec = mouths[order]
    areas.append(Area("isec_0", "intersection", isec))
    # Signal phases: opposite arms share a phase (for the tee, the through road is arms 0 and 2).
    yellow, all_red = YELLOW_S, ALL_RED_S
    cycle = 2 * (spec.green_s + yellow + all_red)
    lights: dict[str, TrafficLight] = {}
    for a, tha in enumerate(angles):
        h_in = tha + np.pi
        for b, thb in enumerate(angles):
            if a == b:
                continue
            turn_angle = float(wrap_angle(thb - h_in))
            if abs(turn_angle) > 2.6:
                continue
            turn = "straight" if abs(turn_angle) < 0.5 else ("left" if turn_angle > 0 else "right")
            if turn == "straight":
                pairs = [(k, k) for k in range(n)]
            elif turn == "left":
                pairs = [(0, 0)]
            else:
                pairs = [(n - 1, n - 1)]
            rbc = f"rbc_a{a}_a{b}"
            ids = []
            for i, j in pairs:
                src, dst = lanes[arm_in[a][i]], lanes[arm_out[b][j]]
                p0, p1 = src.centerline[-1], dst.centerline[0]
                cl = _bezier(p0, h_in, p1, thb)
                cid = f"conn_a{a}{i}_a{b}{j}"
                lanes[cid] = Lane(
                    cid, cl, w, spec.speed_limit, rbc, is_connector=True, turn=turn,
                    left_marking="none", right_marking="none",
                )  # fmt: skip
                _link(lanes, src.id, cid)
                _link(lanes, cid, dst.id)
                ids.append(cid)
                phase = (a % 2) if spec.layout == "cross" else (0 if a in (0, 2) else 1)
                lights[cid] = TrafficLight(
                    cid, (spec.light_offset_s + phase * cycle / 2) % cycle, spec.green_s, yellow, cycle
                )
            outline = np.concatenate([lanes[ids[0]].left_boundary, lanes[ids[-1]].right_boundary[::-1]])
            roadblocks[rbc] = Roadblock(rbc, ids, outline, True, "isec_0")
    return RoadMap(lanes, roadblocks, areas, [], lights, spec.layout, {})


def build_network(spec: NetworkSpec, rng: np.random.Generator) -> RoadMap:
    """The map of a spec; randomness (crosswalk place, cones, parked-car slots, arm jitter) from rng."""
    if spec.layout == "road":
        return build_road(spec, rng)
    if spec.layout in ("cross", "tee"):
        return build_junction(spec, rng)
    raise ValueError(f"NetworkSpec.layout must be one of {LAYOUTS}, got {spec.layout!r}")
