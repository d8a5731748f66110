"""Traffic and expert simulation: IDM vehicles on lane routes (lights, queues, yielding, lane changes),
pedestrians on walkways and crosswalks, and the expert ego (same IDM plus a geometric look-ahead that
brakes for anything entering its corridor, and overtakes or avoids blocked lanes).

Time is global seconds; the simulation steps at ``DT`` and records every step. Vehicle positions are
kept as arc length along a route (a chain of lanes) plus a lateral offset that decays to zero after a
lane change, so the expert's lane-following flag (M_gt) is exact.
"""

from __future__ import annotations

import bisect
import math
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from superad_scenes.geometry import FastPath, project_many, project_segments
from superad_scenes.roadmap import GREEN, RED, YELLOW, RoadMap, TrafficLight

DT = 0.5
"""Simulation step (s); the 2 Hz frames are every second step."""

# Ego vehicle: nuPlan's Chrysler Pacifica (the scorer uses the same box).
EGO_LENGTH = 5.176
EGO_WIDTH = 2.297
EGO_HEIGHT = 1.777
EGO_FRONT = 4.049
EGO_REAR = 1.127
EGO_REAR_TO_CENTER = 1.461

STOP_LINE_BACK = 5.5
"""Distance (m) before a signalised connector's start where vehicles stop (clear of the crosswalk)."""
EGO_BLOCK_TIME = 4.0
"""Seconds ahead (at its speed, plus 10 m) at which the expert starts to leave a lane closed ahead."""
EGO_HARD_BRAKE = 6.5
"""The expert ego's hardest braking (m/s^2), what it may use in an emergency (its Vehicle.b_max)."""
EGO_LANE_CHANGE_LENGTH = 35.0
"""Distance (m) the expert covers at least while it changes lanes (the duration grows at low speed)."""
OVERTAKE_GAP = 35.0
"""Bumper gap (m) under which a vehicle allowed to overtake changes lanes around a slow leader."""
EGO_LIGHT_BRAKE = 3.0
"""Deceleration (m/s^2) the expert accepts to stop for a light it cannot clear before red."""
YELLOW_CLEAR_MARGIN = 2.0
"""Extra distance (m) past the connector's end the expert's rear bumper must reach before red."""
LANE_FOLLOW_TOL = 0.3
"""Lateral offset (m) under which a pose counts as following its lane centerline (M_gt)."""
CURVE_A_LAT = 2.0
"""Lateral acceleration (m/s^2) vehicles accept in curves (``FastPath.speed_cap``)."""


def smoothstep5(u: float) -> float:
    """Quintic 0 -> 1 ramp with zero first and second derivatives at both ends."""
    u = min(max(u, 0.0), 1.0)
    return u * u * u * (10.0 - 15.0 * u + 6.0 * u * u)


def smoothstep5_rate(u: float) -> float:
    """d smoothstep5 / du."""
    if u <= 0.0 or u >= 1.0:
        return 0.0
    return 30.0 * u * u * (1.0 - u) * (1.0 - u)


@dataclass(eq=False)
class Route:
    """A chain of lanes with one concatenated centerline; positions are arc lengths along it."""

    lane_ids: list[str]
    """Lanes and connectors in driving order."""
    starts: list[float]
    """Arc length at which each lane starts."""
    path: FastPath
    """The concatenated centerline."""
    index: dict[str, int] = field(default_factory=dict)
    """Lane id -> position in ``lane_ids``."""
    _free_speed: float | None = field(default=None, init=False, repr=False)
    """Cache of ``free_speed``."""

    @property
    def free_speed(self) -> float:
        """A speed (m/s) no curve of the route caps: ``path.speed_cap(s, v, CURVE_A_LAT)`` is never less.

        ``speed_cap`` is the square root of a minimum of ``a_lat / max(kappa, 1e-6)`` per vertex plus
        non-negative terms; IEEE division, addition and sqrt round monotonically, so the smallest of those
        over the whole path, ``a_lat / max(kappa_max, 1e-6)``, bounds every window's minimum from below.
        """
        if self._free_speed is None:
            kappa_max = self.path.max_curvature()
            # speed_cap's own shortcut: a path this straight caps nothing.
            straight = kappa_max < CURVE_A_LAT / 40.0**2
            self._free_speed = math.inf if straight else math.sqrt(CURVE_A_LAT / max(kappa_max, 1e-6))
        return self._free_speed

    def lane_at(self, s: float) -> int:
        """Index of the lane holding arc length ``s`` (clamped to the first / last)."""
        # bisect_right returns at most len(starts) == len(lane_ids), so only the clamp at 0 can bind.
        k = bisect.bisect_right(self.starts, s) - 1
        return k if k > 0 else 0


def make_route(rmap: RoadMap, lane_ids: list[str]) -> Route:
    """Concatenate lane centerlines into a Route (shared joint vertices are dropped); routes are
    immutable, so one per lane chain is kept on the map and shared."""
    key = tuple(lane_ids)
    cache = rmap.route_cache
    if key in cache:
        return cache[key]
    cache[key] = _make_route(rmap, lane_ids)
    return cache[key]


def _make_route(rmap: RoadMap, lane_ids: list[str]) -> Route:
    pts, starts, total = [], [], 0.0
    for i, lid in enumerate(lane_ids):
        lane = rmap.lanes[lid]
        starts.append(total)
        total += lane.length
        pts.append(lane.centerline if i == 0 else lane.centerline[1:])
    return Route(
        list(lane_ids), starts, FastPath(np.concatenate(pts)), {lid: i for i, lid in enumerate(lane_ids)}
    )


def extend_lanes(
    rmap: RoadMap, start: str, rng: np.random.Generator, min_length: float = 260.0, turn: str | None = None
) -> list[str]:
    """Lane chain from ``start`` following successors (``turn`` preferred at branches, else random)."""
    ids, length = [start], rmap.lanes[start].length
    while length < min_length:
        succ = rmap.lanes[ids[-1]].successors
        if not succ:
            break
        pick = [s for s in succ if rmap.lanes[s].turn == turn] if turn else []
        nxt = pick[0] if pick else succ[int(rng.integers(len(succ)))] if len(succ) > 1 else succ[0]
        ids.append(nxt)
        length += rmap.lanes[nxt].length
    return ids


def lateral_offset(
    lat0: float, lat_t0: float, lat_dur: float, drift: tuple[float, float, float, float] | None, t: float
) -> tuple[float, float]:
    """Offset (m, left) and rate (m/s) at time t of a lane change that started at lat_t0 with offset lat0
    and decays over lat_dur, plus an optional drift bump (t_peak, rise, fall, peak)."""
    u = (t - lat_t0) / lat_dur
    if drift is None and u >= 1.0:
        # The manoeuvre is over (most calls): smoothstep5 is clamped to 1.0 and its rate is 0.0 there, so
        # these are the values the general formulas below give, without their two calls.
        return lat0 * 0.0, -lat0 * 0.0 / lat_dur
    d = lat0 * (1.0 - smoothstep5(u))
    rate = -lat0 * smoothstep5_rate(u) / lat_dur
    if drift is not None:
        t_peak, rise, fall, peak = drift
        if t_peak - rise < t <= t_peak:
            u = (t - t_peak + rise) / rise
            d += peak * smoothstep5(u)
            rate += peak * smoothstep5_rate(u) / rise
        elif t_peak < t < t_peak + fall:
            u = (t - t_peak) / fall
            d += peak * (1.0 - smoothstep5(u))
            rate -= peak * smoothstep5_rate(u) / fall
    return d, rate


@dataclass(eq=False)
class Vehicle:
    """One simulated vehicle (the ego too); ``s`` is its reference point along ``route``."""

    id: str
    """Track token."""
    length: float
    """Box length (m)."""
    width: float
    """Box width (m)."""
    height: float
    """Box height (m)."""
    route: Route
    """Current route."""
    s: float
    """Arc length of the box centre (agents) or the rear axle (ego) along the route."""
    v: float
    """Speed (m/s)."""
    v0: float
    """Desired speed (m/s)."""
    a: float = 0.0
    """Current acceleration (m/s^2)."""
    headway: float = 1.5
    """IDM time headway T (s)."""
    min_gap: float = 2.0
    """IDM jam distance s0 (m)."""
    a_max: float = 1.5
    """IDM maximum acceleration (m/s^2)."""
    b_comf: float = 2.0
    """IDM comfortable deceleration (m/s^2)."""
    b_max: float = 6.0
    """Hard braking limit (m/s^2)."""
    brake_limit: float = math.inf
    """Braking (m/s^2) beyond which the vehicle goes only in an emergency, when the constant deceleration
    that stops it short of its leader (`emergency_need`) exceeds it; up to ``b_max`` then. inf: ``b_max``
    always."""
    jerk_max: float = 0.0
    """Acceleration change limit (m/s^3); 0 = unlimited."""
    is_ego: bool = False
    """The expert ego (rear-axle reference, look-ahead braking, lane-change decisions)."""
    ignore_lights: bool = False
    """Runs red lights (navsafe crossing scenarios)."""
    ignore_yield: bool = False
    """Does not yield on left turns (navsafe left-turn-across-path)."""
    script_accel: Callable[[float, Vehicle], float | None] | None = None
    """Optional override of the acceleration at time t (None = use IDM)."""
    lat0: float = 0.0
    """Lateral offset (m, left) at the start of the current lateral manoeuvre."""
    lat_t0: float = -1e9
    """Start time of that manoeuvre (s)."""
    lat_dur: float = 1.0
    """Its duration (s); the offset decays to zero by lat_t0 + lat_dur."""
    drift: tuple[float, float, float, float] | None = None
    """Optional (t_peak, rise, fall, peak offset): a temporary sideways drift and return."""
    lane_changes: list[float] = field(default_factory=list)
    """Agents: times at which to try a lane change to a free neighbour lane."""
    turn: str | None = None
    """Preferred turn when the route is re-extended after a lane change."""
    allow_overtake: bool = False
    """Ego: may change lanes to pass slow leaders."""
    yellow_plan: dict[tuple[str, int], bool] = field(default_factory=dict)
    """Stop (True) or go decisions taken at the onset of each yellow light, per (connector, cycle)."""
    cut_in: tuple[float, str] | None = None
    """Optional (time, lane id): change into that lane at that time without checking the gap (navsafe)."""
    log: list[tuple[float, Route, float, float, float, float, float, float, float]] = field(
        default_factory=list
    )
    """Per step: (t, route, s, v, a, lat0, lat_t0, lat_dur, front_offset)."""

    @property
    def front(self) -> float:
        """Distance from the reference point to the front bumper."""
        return EGO_FRONT if self.is_ego else self.length / 2

    @property
    def back(self) -> float:
        """Distance from the reference point to the rear bumper."""
        return EGO_REAR if self.is_ego else self.length / 2

    def lateral(self, t: float) -> tuple[float, float]:
        """Lateral offset (m) and its rate (m/s) at time t."""
        return lateral_offset(self.lat0, self.lat_t0, self.lat_dur, self.drift, t)

    def pose(self, t: float) -> tuple[float, float, float]:
        """Reference-point pose (x, y, heading) now."""
        d, rate = self.lateral(t)
        x, y, h = self.route.path.pose1(self.s, d)
        return x, y, h + math.atan2(rate, max(self.v, 1.0))


@dataclass(eq=False)
class Pedestrian:
    """A pedestrian walking along a polyline at constant speed after an optional wait."""

    id: str
    """Track token."""
    path: FastPath
    """Walking line (global)."""
    s0: float
    """Arc length at ``t_start``."""
    speed: float
    """Walking speed (m/s)."""
    t_start: float
    """Time it starts walking (s); it stands still before."""
    length: float = 0.6
    """Box length (m)."""
    width: float = 0.6
    """Box width (m)."""
    height: float = 1.75
    """Box height (m)."""

    def s_at(self, t: float) -> float:
        """Arc length at time t (stops at the end of its line)."""
        return min(self.s0 + self.speed * max(0.0, t - self.t_start), self.path.length)

    def state(self, t: float) -> tuple[float, float, float, float, float]:
        """(x, y, heading, vx, vy) at time t."""
        s = self.s_at(t)
        x, y, h = self.path.pose1(s)
        moving = t >= self.t_start and s < self.path.length
        v = self.speed if moving else 0.0
        return x, y, h, v * math.cos(h), v * math.sin(h)


@dataclass(eq=False)
class MapIndex:
    """Per-map lookups the simulation needs every step, built once per world."""

    crosswalk_spans: dict[str, list[tuple[float, float, int]]]
    """Lane id -> (s_start, s_end, crosswalk index) where the lane crosses a crosswalk."""
    crosswalks: list[np.ndarray]
    """Crosswalk rings ``(m, 2)``."""
    conflicts: dict[str, list[tuple[str, float, float]]]
    """Left-turn connector id -> (conflicting connector id, s on the left turn, s on the other)."""


def _segments_cross(a0, a1, b0, b1):
    """Vectorised segment intersection: (hit mask, t along a, u along b) for broadcast segment arrays."""
    da, db = a1 - a0, b1 - b0
    den = da[..., 0] * db[..., 1] - da[..., 1] * db[..., 0]
    rel = b0 - a0
    with np.errstate(divide="ignore", invalid="ignore"):
        t = (rel[..., 0] * db[..., 1] - rel[..., 1] * db[..., 0]) / den
        u = (rel[..., 0] * da[..., 1] - rel[..., 1] * da[..., 0]) / den
    hit = (np.abs(den) > 1e-9) & (t >= 0) & (t <= 1) & (u >= 0) & (u <= 1)
    return hit, t, u


def build_index(rmap: RoadMap) -> MapIndex:
    """Crosswalk spans per lane and left-turn conflict points (vectorised segment intersections)."""
    crosswalks = [a for a in rmap.areas if a.kind == "crosswalk"]
    spans: dict[str, list[tuple[float, float, int]]] = {}
    lanes = list(rmap.lanes.values())
    # Lane bounding boxes (padded by the width) as (L, 2) arrays, so each crosswalk's overlap test is one
    # vectorised comparison instead of one small numpy call per (crosswalk, lane) pair.
    box_lo = np.array([lane.centerline.min(0) - lane.width for lane in lanes]).reshape(-1, 2)
    box_hi = np.array([lane.centerline.max(0) + lane.width for lane in lanes]).reshape(-1, 2)
    for ci, cw in enumerate(crosswalks):
        ring = cw.outline
        lo, hi = ring.min(0), ring.max(0)
        apart = np.any(box_hi < lo, axis=1) | np.any(box_lo > hi, axis=1)
        near = [lane for lane, skip in zip(lanes, apart.tolist()) if not skip]
        if not near:
            continue
        # The ring projected onto every nearby lane in one batch (each row is that lane's own projection).
        s_all, lat_all = project_many([lane.path for lane in near], ring)
        for lane, s, lat in zip(near, s_all.tolist(), lat_all.tolist()):
            # The ring has a handful of points: its projections are tested as Python floats (the same
            # comparisons, minima and maxima as numpy's reductions of these finite values).
            s_min, s_max, reach = min(s), max(s), lane.width * 3
            if all(abs(v) > reach for v in lat) or s_min >= lane.length - 1e-6 or s_max <= 1e-6:
                continue
            # The lane crosses the strip if the ring has points on both sides of the lane line.
            if min(lat) < 0 < max(lat) and (s_max - s_min) < 12.0:
                spans.setdefault(lane.id, []).append((s_min, s_max, ci))
    conflicts: dict[str, list[tuple[str, float, float]]] = {}
    conns = [ln for ln in rmap.lanes.values() if ln.is_connector and ln.id in rmap.lights]
    lefts = [ln for ln in conns if ln.turn == "left"]
    for lt in lefts:
        src_arm = lt.roadblock_id.split("_")[1]
        others = [o for o in conns if o.roadblock_id.split("_")[1] != src_arm and o.turn != "left"]
        if not others:
            continue
        # All the connectors it may cross in one batch: their centerlines padded to the longest by
        # repeating their last point, so a padded segment has zero length, a zero denominator and no hit
        # (every other value is the pairwise test's own elementwise arithmetic).
        sizes = [len(o.centerline) for o in others]
        b = np.empty((len(others), max(sizes), 2))
        for row, (o, n) in enumerate(zip(others, sizes)):
            b[row, :n] = o.centerline
            b[row, n:] = o.centerline[-1]
        a = lt.centerline
        hit, t, u = _segments_cross(a[:-1, None, None], a[1:, None, None], b[None, :, :-1], b[None, :, 1:])
        for row, (other, crossed) in enumerate(zip(others, hit.any(axis=(0, 2)).tolist())):
            if crossed:
                # The first hit in the pair's (a segment, b segment) order: padded columns hold none.
                i, j = np.argwhere(hit[:, row])[0]
                sa = lt.path.s[i] + t[i, row, j] * (lt.path.s[i + 1] - lt.path.s[i])
                sb = other.path.s[j] + u[i, row, j] * (other.path.s[j + 1] - other.path.s[j])
                conflicts.setdefault(lt.id, []).append((other.id, float(sa), float(sb)))
    return MapIndex(spans, [c.outline for c in crosswalks], conflicts)


def _ring_edges(ring: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Edge arrays ``(edges, 1)`` of a ring for ``_inside_edges``: start (a, b), end y (d), c - a, d - b."""
    a, b = ring[:, 0:1], ring[:, 1:2]
    c, d = np.roll(a, -1, axis=0), np.roll(b, -1, axis=0)
    return a, b, d, c - a, d - b


def _inside_edges(edges, xs: np.ndarray, ys: np.ndarray) -> np.ndarray:
    """Even-odd point-in-polygon of many points against a ring's precomputed ``_ring_edges``."""
    # All edges at once as (edges, points) arrays; the crossing parity is an XOR, which does not depend on
    # the order the edges are combined in, so this equals the edge-by-edge loop exactly.
    a, b, d, ca, db = edges
    cond = (b > ys) != (d > ys)
    with np.errstate(divide="ignore", invalid="ignore"):
        xint = a + (ys - b) * ca / db
    return np.logical_xor.reduce(cond & (xs < xint), axis=0)


def _inside(ring: np.ndarray, xs: np.ndarray, ys: np.ndarray) -> np.ndarray:
    """Even-odd point-in-polygon for many points."""
    return _inside_edges(_ring_edges(ring), xs, ys)


def stopping_distance(v: float, a: float, b: float, jerk: float) -> float:
    """Distance (m) to stop from speed ``v`` and acceleration ``a`` when the deceleration may only ramp to
    ``b`` at ``jerk`` m/s^3 (0 = at once); the ramp's distance is exact, the stop after it at ``b``."""
    if v <= 0.0:
        return 0.0
    ramp = max(a + b, 0.0) / jerk if jerk > 0 else 0.0
    v1 = v + a * ramp - 0.5 * jerk * ramp * ramp
    d1 = v * ramp + 0.5 * a * ramp * ramp - jerk * ramp**3 / 6.0
    if v1 <= 0.0:
        return max(d1, 0.0)  # stops during the ramp: d1 overestimates, which errs on the side of going
    return d1 + v1 * v1 / (2.0 * b)


def emergency_need(v: float, gap: float, v_lead: float, min_gap: float) -> float:
    """Constant deceleration (m/s^2) that brings speed ``v`` down to the leader's ``v_lead`` within the
    bumper ``gap`` less the jam distance (at least 0.5 m), the bound `idm_accel` caps its braking with;
    0 when not closing in or with nothing ahead."""
    if gap == math.inf or v <= v_lead:
        return 0.0
    return (v * v - v_lead * v_lead) / (2.0 * max(gap - min_gap, 0.5))


def braking_floor(veh: Vehicle, gap: float, v_lead: float) -> float:
    """The hardest deceleration (m/s^2, positive) ``veh`` may use this step: ``brake_limit`` unless
    stopping short of its leader (bumper ``gap``, speed ``v_lead``) needs more, then ``b_max``."""
    if veh.brake_limit < veh.b_max and emergency_need(veh.v, gap, v_lead, veh.min_gap) <= veh.brake_limit:
        return veh.brake_limit
    return veh.b_max


def idm_accel(v: float, v0: float, gap: float, dv: float, veh: Vehicle) -> float:
    """Intelligent Driver Model acceleration for free speed v0, bumper gap and approach rate dv."""
    v0 = max(v0, 0.1)
    free = 1.0 - (v / v0) ** 4
    if gap == math.inf:
        return veh.a_max * free
    s_star = veh.min_gap + max(0.0, v * veh.headway + v * dv / (2.0 * math.sqrt(veh.a_max * veh.b_comf)))
    accel_free = veh.a_max * free
    brake = veh.a_max * (s_star / max(gap, 0.1)) ** 2
    if dv > 0.0:
        # IDM brakes harder than needed when closing in from far; cap the interaction term at the constant
        # deceleration that cancels the closing speed within the gap (plus margin), so approaches stay
        # comfortable. Free-road braking (over the desired speed, e.g. before a curve) is kept.
        need = emergency_need(v, gap, v - dv, veh.min_gap)
        brake = min(brake, 1.25 * need + 0.2 + max(accel_free, 0.0))
    return accel_free - brake


#: Look-ahead times (s) of the expert's corridor check.
_EGO_TAUS = (0.0, 1.0, 2.0, 3.0)
#: The look-ahead times after the first (0 s, whose point is the actor's current position).
_EGO_TAUS_AHEAD = _EGO_TAUS[1:]
#: Per look-ahead time, the latest arrival (s) at which an actor counts as entering the corridor, (tau, 1).
_ENTER_BY = np.array(_EGO_TAUS)[:, None] + 2.5

#: Look-ahead times (s) at which pedestrian states are needed each step (crosswalk check: all; ego: 0..3).
_PED_TAUS = (0.0, 1.0, 2.0, 3.0, 4.0, 5.0)


def _corridor_pick(
    path: FastPath,
    ego_s: float,
    ego_v: float,
    s_abs: np.ndarray,
    lat: np.ndarray,
    heads: list[float],
    half_len: list[float],
    half_wid: list[float],
    vels: list[tuple[float, float]],
) -> tuple[float, float]:
    """The ego corridor's (gap, lead speed) from its actors' projections onto the ego's path.

    ``s_abs``, ``lat``: ``(A * len(_EGO_TAUS),)`` arc length and signed offset of each actor's look-ahead
    points (actor-major); ``heads``, ``half_len``, ``half_wid``, ``vels``: per actor (A) its heading, box
    half-extents and global velocity. The box's half-extents across and along the path at its projection
    are exact for its orientation (the heading is the current one, kept over the look-ahead).

    The arrays are a few dozen values, where numpy's per-call overhead outweighs the arithmetic, so only
    the path heading (np.interp) and sin / cos stay numpy calls; everything else is the same IEEE
    operations, in the same order, on Python floats, and each argmin is the first minimum in the order
    numpy scans: actors for the current time, then (look-ahead, actor) for the entering test.
    """
    n_tau = len(_EGO_TAUS)
    s_list = s_abs.tolist()
    lat_list = lat.tolist()
    base = EGO_WIDTH / 2 + 0.35
    ahead_at = ego_s + 0.5
    # A point is in the corridor only if |lat| < base + across, and across = |hl sin| + |hw cos| is at
    # most hl + hw: rounding is monotone, so fl(base + fl(hl + hw)) bounds the computed reach from above.
    # Points at or beyond that bound, or not ahead, pass no test below and are dropped before the
    # heading lookups and sin / cos (elementwise, so computing them for fewer points changes none).
    cand = []
    for j in range(len(heads)):
        bound = base + (half_len[j] + half_wid[j])
        for p in range(j * n_tau, (j + 1) * n_tau):
            if abs(lat_list[p]) < bound and s_list[p] > ahead_at:
                cand.append(p)
    if not cand:
        return math.inf, 0.0
    cs = np.array([s_list[p] for p in cand])
    path_h = np.interp(cs, path.s, path.vertex_heading).tolist()
    rel = np.array([heads[p // n_tau] - h for p, h in zip(cand, path_h)])
    sin_rel, cos_rel = np.sin(rel).tolist(), np.cos(rel).tolist()
    slow = max(ego_v, 2.0)
    ego_future = [ego_s + ego_v * tau for tau in _EGO_TAUS]
    enter_by = [tau + 2.5 for tau in _EGO_TAUS]
    now_j, now_gap = -1, math.inf
    enter = None  # (gap, tau index, actor) of the first minimum over (tau, actor)
    in_now = -1  # the actor whose current point is in the corridor (candidates come actor by actor)
    for c, p in enumerate(cand):
        j, k = divmod(p, n_tau)
        hl, hw = half_len[j], half_wid[j]
        sr, cr = sin_rel[c], cos_rel[c]
        across = abs(hl * sr) + abs(hw * cr)
        along = abs(hl * cr) + abs(hw * sr)
        if not abs(lat_list[p]) < base + across:
            continue
        s = s_list[p]
        rel_s = s - ego_s
        gap = rel_s - EGO_FRONT - along
        if k == 0:
            in_now = j
            if now_j < 0 or gap < now_gap:
                now_j, now_gap = j, gap
        elif (
            in_now != j
            and s + along > ego_future[k]
            and rel_s / slow < enter_by[k]
            and (enter is None or gap < enter[0] or (gap == enter[0] and k < enter[1]))
        ):
            enter = (gap, k, j)
    best_gap, best_v = math.inf, 0.0
    if now_j >= 0:
        j = now_j
        best_gap = now_gap
        k = min(max(bisect.bisect_right(path._s, s_list[j * n_tau]) - 1, 0), len(path._h) - 1)
        h = path._h[k]
        best_v = max(0.0, vels[j][0] * math.cos(h) + vels[j][1] * math.sin(h))
    if enter is not None:
        g, k, j = enter
        if g < best_gap:
            # Follow what enters at its speed along the ego's path (a merging or cutting-in car keeps
            # moving; a crossing pedestrian or car has none along it): treating every entering actor
            # as stopped braked the expert at over 4 m/s^2 behind cars merging ahead of it.
            m = min(max(bisect.bisect_right(path._s, s_list[j * n_tau + k]) - 1, 0), len(path._h) - 1)
            h = path._h[m]
            best_gap, best_v = g, max(0.0, vels[j][0] * math.cos(h) + vels[j][1] * math.sin(h))
    return max(best_gap, 0.0), best_v


class Simulation:
    """Steps every vehicle and pedestrian of one world from ``t`` on; ``run(until)`` records each step."""

    def __init__(
        self,
        rmap: RoadMap,
        vehicles: list[Vehicle],
        pedestrians: list[Pedestrian],
        t: float,
        rng: np.random.Generator,
        index: MapIndex | None = None,
    ) -> None:
        self.map = rmap
        self.vehicles = vehicles
        self.pedestrians = pedestrians
        self.t = t
        self.rng = rng
        self.index = index or build_index(rmap)
        self.statics = [o for o in rmap.static_objects if o.kind == "parked_vehicle"]
        self._ped_at: dict[float, list[tuple[float, float, float, float, float]]] = {}
        self._on_crosswalk_at: dict[float, list[bool]] = {}
        self._ped_now: tuple[float, list] | None = None
        self._route_lanes_cache: dict[Route, list] = {}
        # Per crosswalk: its bounding box grown by 1 m (lo_x, lo_y, hi_x, hi_y; the quick reject) and its
        # edge arrays, fixed per map.
        self._crosswalk_tests = [
            (
                *(float(v) for v in ring.min(0) - 1.0),
                *(float(v) for v in ring.max(0) + 1.0),
                _ring_edges(ring),
            )
            for ring in self.index.crosswalks
        ]

    def _pedestrian_states(self) -> list[list[tuple[float, float, float, float, float]]]:
        """``states[k][j]``: pedestrian j's state at ``t + k`` s, k = 0..5.

        A pedestrian's state is a pure function of time, so states are memoised by absolute time: the
        crosswalk check and the ego look-ahead share them, and since steps are 0.5 s apart and the
        look-ahead times 1 s apart, each step reuses five of the six time points of the step before last.
        """
        if self._ped_now is not None and self._ped_now[0] == self.t:
            return self._ped_now[1]  # asked twice per step (crosswalks, ego look-ahead)
        out = []
        for tau in _PED_TAUS:
            t = self.t + tau
            states = self._ped_at.get(t)
            if states is None:
                states = self._ped_at[t] = [p.state(t) for p in self.pedestrians]
            out.append(states)
        for t in [t for t in self._ped_at if t < self.t]:
            del self._ped_at[t]  # times already passed are never asked for again
        self._ped_now = (self.t, out)
        return out

    # -- occupancy ------------------------------------------------------------------------------
    def _occupancy(self) -> dict[str, list[tuple[float, int]]]:
        occ: dict[str, list[tuple[float, int]]] = {}
        for i, veh in enumerate(self.vehicles):
            route, s = veh.route, veh.s
            starts = route.starts
            k = bisect.bisect_right(starts, s) - 1  # route.lane_at(s), written out
            if k < 0:
                k = 0
            centre = s + (EGO_REAR_TO_CENTER if veh.is_ego else 0.0)
            occ.setdefault(route.lane_ids[k], []).append((centre - starts[k], i))
        return occ

    def _crosswalk_busy(self) -> list[int]:
        """Per crosswalk: 2 if someone is on it, 1 if someone will step onto it within 5 s, else 0."""
        if not self.index.crosswalks or not self.pedestrians:
            return [0] * len(self.index.crosswalks)
        states = self._pedestrian_states()
        on = [self._on_crosswalks(self.t + tau, row) for tau, row in zip(_PED_TAUS, states)]
        return [2 if on[0][c] else 1 if any(o[c] for o in on) else 0 for c in range(len(on[0]))]

    def _on_crosswalks(self, t: float, states: list[tuple[float, float, float, float, float]]) -> list[bool]:
        """Per crosswalk: whether a pedestrian (``states`` at time ``t``) is inside it.

        A pure function of time like the states, so memoised by absolute time (each step asks for one new
        time point). Only pedestrians within 1 m of a crosswalk's bounding box go through the even-odd test:
        one outside it is outside the ring (it crosses the ring an even number of times), and the test of a
        point does not depend on the other points tested with it.
        """
        hit = self._on_crosswalk_at.get(t)
        if hit is None:
            hit = []
            for lo_x, lo_y, hi_x, hi_y, edges in self._crosswalk_tests:
                near = [p for p in states if lo_x <= p[0] <= hi_x and lo_y <= p[1] <= hi_y]
                if near:
                    xs = np.array([p[0] for p in near])
                    ys = np.array([p[1] for p in near])
                    hit.append(bool(_inside_edges(edges, xs, ys).any()))
                else:
                    hit.append(False)
            self._on_crosswalk_at[t] = hit
            for past in [p for p in self._on_crosswalk_at if p < self.t]:
                del self._on_crosswalk_at[past]  # times already passed are never asked for again
        return hit

    def _route_lanes(self, route: Route) -> list[tuple[float, str, list, list, TrafficLight | None, bool]]:
        """Per lane of ``route``: (start, id, blockages, crosswalk spans, light or None, has left-turn
        conflicts), the map lookups ``_lead`` makes for every lane ahead on every step, gathered once per
        route (the map and its index do not change while the world is simulated)."""
        lanes = self._route_lanes_cache.get(route)
        if lanes is None:
            blockages, spans, lights = self.map.blockages, self.index.crosswalk_spans, self.map.lights
            conflicts = self.index.conflicts
            lanes = self._route_lanes_cache[route] = [
                (start, lid, blockages.get(lid, ()), spans.get(lid, ()), lights.get(lid), lid in conflicts)
                for start, lid in zip(route.starts, route.lane_ids)
            ]
        return lanes

    def _lead(self, i: int, occ, busy, horizon: float = 90.0) -> tuple[float, float]:
        """(bumper gap, lead speed) to the nearest obstacle on vehicle i's route."""
        vehicles = self.vehicles
        veh = vehicles[i]
        route = veh.route
        lanes = self._route_lanes_cache.get(route) or self._route_lanes(route)
        s = veh.s
        # route.lane_at(s) and the front / reference-centre offsets, written out (called ~15 times a step).
        k0 = bisect.bisect_right(route.starts, s) - 1
        if k0 < 0:
            k0 = 0
        if veh.is_ego:
            front, ref_centre = s + EGO_FRONT, s + EGO_REAR_TO_CENTER
        else:
            front, ref_centre = s + veh.length / 2, s + 0.0
        best_gap, best_v = math.inf, 0.0
        for k in range(k0, len(lanes)):
            start, lid, blocks, spans, light, yields = lanes[k]
            if start - front > horizon:
                break
            for s_in, j in occ.get(lid, ()):
                if j == i:
                    continue
                other = vehicles[j]
                centre = start + s_in
                gap = centre - other.length / 2 - front
                if centre > ref_centre and gap < best_gap:
                    best_gap, best_v = gap, other.v
            for b0, _b1 in blocks:
                gap = start + b0 - front
                if gap > -1.0 and gap < best_gap:
                    best_gap, best_v = max(gap, 0.0), 0.0
            for c0, c1, ci in spans:
                if busy[ci] and start + c1 > front - 0.5:
                    gap = start + c0 - 1.5 - front
                    # Yield to someone about to cross only while a comfortable stop is still possible.
                    yield_now = busy[ci] == 2 or gap > veh.v**2 / (2 * 2.5)
                    if yield_now and gap > -2.0 and gap < best_gap:
                        best_gap, best_v = max(gap, 0.0), 0.0
            if light is not None and not veh.ignore_lights:
                status = light.status1(self.t)
                stop = start - STOP_LINE_BACK
                gap = stop - front
                if gap > -0.5 and veh.is_ego:
                    if self._ego_stops_for_light(veh, lid, light, gap, status) and gap < best_gap:
                        best_gap, best_v = max(gap, 0.0), 0.0
                elif gap > -0.5 and status != GREEN:
                    stop_here = status == RED
                    if status == YELLOW:
                        stop_here = self._stop_on_yellow(veh, lid, light, gap)
                    if stop_here and gap < best_gap:
                        best_gap, best_v = max(gap, 0.0), 0.0
            if yields and not veh.ignore_yield:
                gap = self._yield_gap(veh, k, occ)
                if gap < best_gap:
                    best_gap, best_v = gap, 0.0
        return best_gap, best_v

    def _stop_on_yellow(self, veh: Vehicle, lid: str, light, gap: float) -> bool:
        """Decided once, when the yellow is first seen: go if the connector is cleared before red (at the
        speed its curve allows), or if stopping would need more than 3 m/s^2; else stop."""
        key = (lid, int((self.t + light.offset) // light.cycle))
        if key not in veh.yellow_plan:
            remaining = light.green + light.yellow - (self.t + light.offset) % light.cycle
            conn = self.map.lanes[lid]
            v_turn = min(veh.v, math.sqrt(2.0 / max(conn.path.max_curvature(), 1e-6)))
            clear = (gap + STOP_LINE_BACK) / max(veh.v, 0.5) + (conn.length + veh.length) / max(v_turn, 0.5)
            veh.yellow_plan[key] = clear > remaining and gap > veh.v**2 / (2 * 3.0)
        return veh.yellow_plan[key]

    def _ego_stops_for_light(self, veh: Vehicle, lid: str, light, gap: float, status: int) -> bool:
        """The expert's light rule, decided again every step (a go must not survive a later stop, e.g. for
        a yield, nor a stage-2 branch's new speed): stop at red; on green or yellow go only if its rear
        bumper leaves the connector before red, slowing to the speed the connector's curve allows, or if
        a jerk-limited stop at ``EGO_LIGHT_BRAKE`` no longer fits before the stop line. The scorer fails
        a plan whose box touches a red connector at any time, so the expert (who knows the fixed cycle)
        does not enter a connector that will turn red under it, and starts slowing on a late green rather
        than meeting the yellow in a dilemma zone."""
        if status == RED:
            return True
        remaining = light.green + light.yellow - (self.t + light.offset) % light.cycle
        conn = self.map.lanes[lid]
        v = max(veh.v, 0.0)
        v_turn = min(v, math.sqrt(2.0 / max(conn.path.max_curvature(), 1e-6)))
        to_entry = gap + STOP_LINE_BACK
        through = conn.length + veh.length + YELLOW_CLEAR_MARGIN
        t_clear = to_entry / max(0.5 * (v + v_turn), 0.5) + through / max(v_turn, 0.5)
        if t_clear <= remaining:
            return False
        return stopping_distance(v, veh.a, EGO_LIGHT_BRAKE, veh.jerk_max) < gap

    def _yield_gap(self, veh: Vehicle, k: int, occ) -> float:
        """Left turn: gap to the conflict point if oncoming traffic will reach it first."""
        route = veh.route
        lid = route.lane_ids[k]
        front = veh.s + veh.front
        best = math.inf
        for other_id, s_here, s_other in self.index.conflicts[lid]:
            wait_at = route.starts[k] + s_here - 4.0
            if front > wait_at + 2.0:
                continue
            # Traffic on the conflicting connector, or approaching it on its incoming lane.
            threat = False
            for s_in, _ in occ.get(other_id, ()):
                if s_in < s_other + 3.0:
                    threat = True
            other_lane = self.map.lanes[other_id]
            for pred in other_lane.predecessors:
                for s_in, j in occ.get(pred, ()):
                    o = self.vehicles[j]
                    dist = self.map.lanes[pred].length - s_in
                    light = self.map.lights.get(other_id)
                    green = light is None or light.status1(self.t) != RED
                    if other_id in o.route.index and green and dist < max(12.0, o.v * 5.0) and o.v > 1.0:
                        threat = True
            if threat:
                best = min(best, max(wait_at - front, 0.0))
        return best

    # -- ego look-ahead ---------------------------------------------------------------------------
    def _ego_corridor(self, veh: Vehicle) -> tuple[float, float]:
        """(gap, lead speed) from anything in or entering the ego's corridor within 3 s."""
        path = veh.route.path
        lo = bisect.bisect_left(path._s, veh.s - 2.0)
        hi = bisect.bisect_right(path._s, veh.s + 70.0)
        lo, hi = max(lo - 1, 0), min(hi + 1, len(path._s))
        if hi - lo < 2:
            return math.inf, 0.0
        # Other actors' positions now and 1, 2, 3 s ahead, along their own intended paths (the expert
        # anticipates what it can see them doing: cut-ins, crossings, drifts).
        taus = _EGO_TAUS
        # Flat float lists (x, y per tau per actor), turned into one array at the end: the same numbers as
        # nested (actor, tau, 2) lists, without numpy inspecting thousands of small tuples.
        xy: list[float] = []
        vels, half_len, half_wid, heads = [], [], [], []
        ex, ey, _ = path.pose1(veh.s)
        reach2 = (80.0 + 3.0 * veh.v) ** 2
        for o in self.vehicles:
            if o is veh:
                continue
            opath = o.route.path
            s = o.s
            ox, oy, h = opath.pose1(s)
            if (ox - ex) ** 2 + (oy - ey) ** 2 > reach2:
                continue
            path1 = opath.pose1
            if o.drift is None and (self.t - o.lat_t0) / o.lat_dur >= 1.0:
                # Lane change finished: lateral_offset would return exactly +-0.0 for every tau >= 0 (its
                # ramp is clamped at 1 and time only grows), which pose1 ignores, so skip computing it.
                v = o.v
                if s != 0.0:
                    # At tau 0 the arc length s + v * 0.0 is s itself (v * 0.0 is a zero, and adding a
                    # zero to a non-zero s returns s), so its point is the (x, y) pose1 just gave.
                    xy += (ox, oy)
                    xy += opath.xy_many([s + v * tau for tau in _EGO_TAUS_AHEAD])
                else:
                    xy += opath.xy_many([s + v * tau for tau in taus])
            else:
                for tau in taus:
                    d, _ = o.lateral(self.t + tau)
                    xy += path1(o.s + o.v * tau, d)[:2]
            vels.append((o.v * math.cos(h), o.v * math.sin(h)))
            half_len.append(o.length / 2)
            half_wid.append(o.width / 2)
            heads.append(h)
        ped = self._pedestrian_states()
        for j in range(len(self.pedestrians)):
            for k in range(len(taus)):
                xy += ped[k][j][:2]
            vels.append(ped[0][j][3:5])
            half_len.append(0.5)
            half_wid.append(0.5)
            heads.append(0.0)
        for o in self.statics:
            if (o.pose[0] - ex) ** 2 + (o.pose[1] - ey) ** 2 > reach2:
                continue
            xy += (float(o.pose[0]), float(o.pose[1])) * len(taus)
            vels.append((0.0, 0.0))
            half_len.append(o.length / 2)
            half_wid.append(o.width / 2)
            heads.append(float(o.pose[2]))
        if not heads:
            return math.inf, 0.0
        # Points in actor-major order (as listed); each point's projection does not depend on the others,
        # so the results are viewed as (tau, actor) instead of copying the points into that order.
        pts = np.array(xy, dtype=np.float64).reshape(-1, 2)
        s_abs, lat = project_segments(path.segments(lo, hi), path.s[lo:hi], pts)
        return _corridor_pick(path, veh.s, veh.v, s_abs, lat, heads, half_len, half_wid, vels)

    # -- lane changes ---------------------------------------------------------------------------
    def _try_lane_change(self, veh: Vehicle, occ, side: str | None, duration: float) -> bool:
        lane = self.map.lanes[veh.route.lane_ids[veh.route.lane_at(veh.s)]]
        if lane.is_connector:
            return False
        options = [side] if side else ["left", "right"]
        for opt in options:
            target = lane.left_neighbor if opt == "left" else lane.right_neighbor
            if target is None:
                continue
            tl = self.map.lanes[target]
            frac_s = (veh.s - veh.route.starts[veh.route.lane_at(veh.s)]) * tl.length / max(lane.length, 1e-6)
            if any(
                b0 - 10.0 < frac_s + 60.0 and b1 > frac_s - 5.0
                for b0, b1 in self.map.blockages.get(target, ())
            ):
                continue
            if tl.length - frac_s < 40.0 and not tl.successors:
                continue
            free = True
            for s_in, j in occ.get(target, ()):
                o = self.vehicles[j]
                rel = s_in - frac_s
                if -(12.0 + max(o.v - veh.v, 0.0) * 3.0) < rel < 12.0 + veh.v * 0.8:
                    free = False
            if not free:
                continue
            if veh.is_ego:
                # A car moves sideways only by driving: a slow expert (creeping past a closed lane) takes
                # longer, so its heading and yaw acceleration stay what a real lane change has.
                duration = max(duration, EGO_LANE_CHANGE_LENGTH / max(veh.v, 0.5))
            self._force_change(veh, target, duration)
            return True
        return False

    def _force_change(self, veh: Vehicle, target: str, duration: float) -> None:
        """Switch to a route along ``target``, starting from the current position's lateral offset."""
        ids = extend_lanes(self.map, target, self.rng, turn=veh.turn)
        route = make_route(self.map, ids)
        x, y, _ = veh.pose(self.t)
        s_new, lat = route.path.project(np.array([[x, y]]))
        veh.route, veh.s = route, float(s_new[0])
        veh.lat0, veh.lat_t0, veh.lat_dur = float(lat[0]), self.t, duration

    def _maybe_change(self, i: int, occ) -> None:
        veh = self.vehicles[i]
        if self.t < veh.lat_t0 + veh.lat_dur + 1.0:
            return
        if (
            not self.map.blockages
            and veh.cut_in is None
            and not veh.lane_changes
            and not (veh.allow_overtake and veh.v > 3.0)
        ):
            return  # none of the reasons below to change lanes applies
        route = veh.route
        k = route.lane_at(veh.s)
        lid = route.lane_ids[k]
        # The expert leaves a closed lane at a distance that scales with its speed (about 4 s ahead),
        # traffic 70 m before it.
        reach = EGO_BLOCK_TIME * veh.v + 10.0 if veh.is_ego else 70.0
        blocked = any(
            route.starts[k] + b0 - (veh.s + veh.front) < reach and route.starts[k] + b1 > veh.s
            for b0, b1 in self.map.blockages.get(lid, ())
        )
        if blocked:
            self._try_lane_change(veh, occ, None, 4.0)
            return
        if veh.cut_in is not None and self.t >= veh.cut_in[0]:
            self._force_change(veh, veh.cut_in[1], 3.0)
            veh.cut_in = None
            return
        if veh.lane_changes and self.t >= veh.lane_changes[0]:
            veh.lane_changes.pop(0)
            self._try_lane_change(veh, occ, None, 4.0)
            return
        if veh.allow_overtake and veh.v > 3.0:
            gap, v_lead = self._lead(i, occ, [0] * len(self.index.crosswalks), horizon=40.0)
            if gap < OVERTAKE_GAP and v_lead < 0.6 * veh.v0:
                # The expert passes on the right where no left lane is free (as drivers on multi-lane
                # roads do); traffic keeps to passing on the left.
                if not self._try_lane_change(veh, occ, "left", 4.5) and veh.is_ego:
                    self._try_lane_change(veh, occ, "right", 4.5)

    # -- stepping -------------------------------------------------------------------------------
    def record(self) -> None:
        for veh in self.vehicles:
            veh.log.append((self.t, veh.route, veh.s, veh.v, veh.a, veh.lat0, veh.lat_t0, veh.lat_dur, 0.0))

    def step(self) -> None:
        occ = self._occupancy()
        busy = self._crosswalk_busy()
        vehicles = self.vehicles
        t = self.t
        blockages = self.map.blockages
        for i, veh in enumerate(vehicles):
            # _maybe_change's two early returns, tested here: on most steps nearly every vehicle has no
            # reason to change lanes, and the call is skipped.
            if not t < veh.lat_t0 + veh.lat_dur + 1.0 and (
                blockages
                or veh.cut_in is not None
                or veh.lane_changes
                or (veh.allow_overtake and veh.v > 3.0)
            ):
                self._maybe_change(i, occ)
        accels = []
        for i, veh in enumerate(vehicles):
            gap, v_lead = self._lead(i, occ, busy)
            if veh.is_ego:
                g2, v2 = self._ego_corridor(veh)
                if g2 < gap:
                    gap, v_lead = g2, v2
            if veh.v0 <= veh.route.free_speed:
                v0 = veh.v0  # what min(v0, speed_cap) returns: the cap is at least free_speed
            else:
                v0 = min(veh.v0, veh.route.path.speed_cap(veh.s, veh.v, CURVE_A_LAT))
            a = idm_accel(veh.v, v0, gap, veh.v - v_lead, veh)
            if veh.script_accel is not None:
                forced = veh.script_accel(self.t, veh)
                if forced is not None:
                    a = forced
            a = min(max(a, -braking_floor(veh, gap, v_lead)), veh.a_max)
            if veh.jerk_max > 0:
                step = veh.jerk_max * DT
                a = min(max(a, veh.a - step), veh.a + step)
            accels.append(a)
        for veh, a in zip(vehicles, accels):
            v_new = veh.v + a * DT
            if v_new < 0.0:
                # Stop within the step instead of reversing.
                veh.s += veh.v**2 / (2.0 * max(-a, 1e-6)) if a < 0 else 0.0
                veh.v, veh.a = 0.0, (0.0 - veh.v) / DT
            else:
                veh.s += veh.v * DT + 0.5 * a * DT * DT
                veh.v, veh.a = v_new, a
        self.t = round(self.t + DT, 6)

    def run(self, until: float) -> None:
        """Advance to time ``until``, recording every step (including the current one)."""
        self.record()
        while self.t < until - 1e-9:
            self.step()
            self.record()


def light_status_name(status: int) -> str:
    """'green', 'yellow' or 'red'."""
    return ("green", "yellow", "red")[status]


__all__ = [
    "DT",
    "EGO_FRONT",
    "EGO_HEIGHT",
    "EGO_LENGTH",
    "EGO_REAR",
    "EGO_REAR_TO_CENTER",
    "EGO_WIDTH",
    "LANE_FOLLOW_TOL",
    "OVERTAKE_GAP",
    "MapIndex",
    "Pedestrian",
    "Route",
    "Simulation",
    "Vehicle",
    "build_index",
    "extend_lanes",
    "make_route",
]
