"""Per-proposal sub-metrics of NAVSIM's PDMScorer: NC, DAC, DDC, TLC, TTC, LK and raw progress (spec §5).

Inputs are simulated states (P, T, 11) of P proposals, the scene's `SceneMap` and a
`ScoringObservation`; outputs are (P,) arrays. The `*_batch` forms take the proposals of many scenes
at once (row p belongs to scene `scene_of[p]`, rows grouped by scene), so a batch of scenes costs one
set of numpy calls instead of one per scene; the one-scene functions are a batch of one. Overlap
candidates are found in numpy (separating axes on rectangles); only the rare actual contacts go
through per-event logic, which has to be sequential because non-at-fault contacts make a track
ignored for the rest of the horizon.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass
from functools import cached_property

import numpy as np
import shapely

from superad_eval.config import ScorerConfig
from superad_eval.geometry import (
    RectFrames,
    box_bounds,
    box_corners_cs,
    box_frames,
    clear_gap,
    gap_margin,
    rect_frames,
    rectangles_intersect,
    relative_angle,
)
from superad_eval.observation import ObjectBatch, ScoringObservation
from superad_eval.scene_map import (
    AreaFlags,
    SceneMap,
    centerline_beyond_batch,
    centerline_progress_batch,
)
from superad_eval.simulation import HEADING, VX, VY


@dataclass(frozen=True)
class EgoGeometry:
    """The ego box along each proposal: corners (P, T, 4, 2) FL RL RR FR, centres and rear axles (P, T, 2)."""

    corners: np.ndarray
    """float64 (P, T, 4, 2)."""
    centers: np.ndarray
    """float64 (P, T, 2)."""
    rear_axles: np.ndarray
    """float64 (P, T, 2)."""
    speed: np.ndarray
    """float64 (P, T): hypot(vx, vy) of the rear axle."""
    heading: np.ndarray
    """float64 (P, T)."""
    lo: np.ndarray
    """float64 (P, T, 2): lower-left corner of each box's axis-aligned bounds (`box_bounds` of corners)."""
    hi: np.ndarray
    """float64 (P, T, 2): upper-right corner of those bounds."""

    def polygons(self) -> np.ndarray:
        """(P, T) shapely polygons of the ego box."""
        return shapely.polygons(self.corners)

    @cached_property
    def frames(self) -> RectFrames:
        """`rect_frames` of the boxes (P, T), shared by NC and TTC (not a field: `ProposalBatch.scene`
        slices the fields, and a slice recomputes it)."""
        return rect_frames(self.corners)


def ego_geometry(states: np.ndarray, cfg: ScorerConfig) -> EgoGeometry:
    """Ego boxes of simulated states (P, T, 11).

    `ego_centers` and `ego_corners` written out so that cos and sin of the heading are evaluated once
    (on the same strided view those functions take, so the same floats); the boxes' `frames` are
    seeded from the same centres, heading vectors and half extents the corners are built from."""
    vehicle = cfg.vehicle
    h = states[..., HEADING]
    c, s = np.cos(h), np.sin(h)
    d = vehicle.rear_axle_to_center
    cx, cy = states[..., 0] + d * c, states[..., 1] + d * s
    shape = states.shape[:-1]
    hl, hw = np.full(shape, vehicle.half_length), np.full(shape, vehicle.half_width)
    corners = box_corners_cs(cx, cy, c, s, hl, hw)
    lo, hi = box_bounds(corners)
    geo = EgoGeometry(
        corners=corners,
        centers=np.stack([cx, cy], axis=-1),
        rear_axles=states[..., :2].copy(),
        speed=np.hypot(states[..., VX], states[..., VY]),
        heading=h.copy(),
        lo=lo,
        hi=hi,
    )
    # A cached_property is a plain instance attribute once set (object.__setattr__: the class is frozen).
    object.__setattr__(geo, "frames", box_frames(cx, cy, c, s, hl, hw, corners))
    return geo


def _offsets(scene_of: np.ndarray, n_scenes: int) -> np.ndarray:
    """int (S + 1,): scene i owns the rows offsets[i]:offsets[i + 1] (rows are grouped by scene)."""
    if len(scene_of) > 1 and np.any(np.diff(scene_of) < 0):
        raise ValueError("proposal batch: rows must be grouped by scene (scene_of non-decreasing)")
    return np.searchsorted(scene_of, np.arange(n_scenes + 1))


def overlaps_batch(
    ego_corners: np.ndarray,
    scene_of: np.ndarray,
    objects: ObjectBatch,
    frames: np.ndarray,
    bounds: tuple[np.ndarray, np.ndarray] | None = None,
    ego_frames: RectFrames | None = None,
) -> np.ndarray:
    """bool (P, S, N): ego boxes (P, S, 4, 2) overlap the object boxes of frames `frames` (S,) of their
    own scene (`objects` of scene `scene_of[p]`, N its padded object count): `rectangles_intersect`.

    Object circles are first tested against the box spanned by all proposals of that scene at that
    step; each survivor then meets every proposal of its scene in `_pair_hits`, which settles clear
    cases by `clear_gap` and leaves the rest to the exact test. `bounds` are the boxes' `box_bounds`
    ((P, S, 2) each) and `ego_frames` their `rect_frames` when the caller has them.
    """
    p, s_len = ego_corners.shape[:2]
    n_sc, _, n = objects.present.shape
    out = np.zeros((p, s_len, n), dtype=bool)
    if n == 0 or p == 0 or s_len == 0:
        return out
    offsets = _offsets(scene_of, n_sc)
    box_lo, box_hi = box_bounds(ego_corners) if bounds is None else bounds  # (P, S, 2)
    lo, hi = _scene_bounds(box_lo, box_hi, offsets)  # (Sc, S, 2)
    # A run of consecutive frames is a view; any other selection a gather (the same values).
    f0 = int(frames[0])
    pick = slice(f0, f0 + s_len) if np.array_equal(frames, np.arange(f0, f0 + s_len)) else frames
    oc = objects.centers[:, pick]  # (Sc, S, N, 2)
    orad = objects.radius[:, pick] + 1e-6
    sc, si, ni = np.nonzero(_near_box(objects.present[:, pick], oc, orad, lo[:, :, None], hi[:, :, None]))
    if len(sc) == 0:
        return out
    ef = rect_frames(ego_corners) if ego_frames is None else ego_frames
    ego = _EgoBoxes(ef, offsets, s_len)
    r, j = _pair_hits(
        ego,
        sc,
        si,
        None,
        objects.corners[sc, frames[si], ni],
        lambda r, j: ego_corners[offsets[sc[r]] + j, si[r]],
    )
    out[offsets[sc[r]] + j, si[r], ni[r]] = True
    return out


class _EgoBoxes:
    """Ego `RectFrames` (P, >= S) scene-major for `_pair_hits`: values (6, Sc, S, P_max) (cx cy ux uy hl
    hw of steps 0 .. S - 1, scene i's proposals along the last axis), `ok` (Sc, S, P_max), False on
    the padding of scenes with fewer than P_max proposals, and each scene's proposal count."""

    def __init__(self, f: RectFrames, offsets: np.ndarray, s_len: int) -> None:
        self.offsets = offsets
        self.counts = np.diff(offsets)
        self.p_max = int(self.counts.max())
        stack = np.stack([f.cx, f.cy, f.ux, f.uy, f.hl, f.hw])[:, :, :s_len]  # (6, P, S)
        self.values = _scene_major(stack, offsets, self.p_max, np.nan)
        self.ok = _scene_major(f.ok[None, :, :s_len], offsets, self.p_max, False)[0]
        self.scale = f.scale


def _scene_major(v: np.ndarray, offsets: np.ndarray, p_max: int, fill: object) -> np.ndarray:
    """v (C, P, *rest) as (C, Sc, *rest, P_max), scene i's rows offsets[i]:offsets[i + 1] along the last
    axis (padded with `fill`), contiguous so that a gather [:, sc, ...] copies whole rows."""
    c, p = v.shape[:2]
    rest = v.shape[2:]
    n_sc = len(offsets) - 1
    counts = np.diff(offsets)
    if np.all(counts == p_max):
        out = v.reshape((c, n_sc, p_max) + rest)
    else:
        out = np.full((c, n_sc, p_max) + rest, fill, dtype=v.dtype)
        j = np.arange(p) - np.repeat(offsets[:-1], counts)
        out[:, np.repeat(np.arange(n_sc), counts), j] = v
    return np.ascontiguousarray(np.moveaxis(out, 2, -1))


def _pair_hits(
    ego: _EgoBoxes,
    sc: np.ndarray,
    si: np.ndarray,
    shift: tuple[np.ndarray, np.ndarray, float] | None,
    obj_corners: np.ndarray,
    exact_ego: Callable[[np.ndarray, np.ndarray], np.ndarray],
) -> tuple[np.ndarray, np.ndarray]:
    """Which of M candidates (scene sc, step si, object box obj_corners (M, 4, 2)) overlap which
    proposal j of their scene: (rows r, proposals j) of the pairs `rectangles_intersect` finds.

    `clear_gap` decides every pair of well-formed rectangles outside its undecided band (see there
    why it agrees with the exact test); the others (near-touching, degenerate or not finite) get the
    exact test on `exact_ego(r, j)` (K, 4, 2) against their object box. `shift` (sx, sy (M, P_max),
    max |shift|) translates each ego box (TTC's projections)."""
    e = ego.values[:, sc, si]  # (6, M, P_max)
    ok = ego.ok[sc, si]
    o = rect_frames(obj_corners)
    ex, ey = e[0], e[1]
    scale = ego.scale
    if shift is not None:
        ex, ey = ex + shift[0], ey + shift[1]
        scale = scale + shift[2]
    m = gap_margin(max(scale, o.scale))
    ok &= o.ok[:, None]
    dx, dy = o.cx[:, None] - ex, o.cy[:, None] - ey
    # First the object's circumcircle against the ego box's own two axes: its projected half width
    # hl S + hw C on either is at most the circumradius, so a gap here is a lower bound of
    # `clear_gap`'s, and most pairs are settled by these few operations.
    orad = np.hypot(o.hl, o.hw)[:, None]
    slab = np.abs(dx * e[2] + dy * e[3]) - e[4]
    np.maximum(slab, np.abs(dy * e[2] - dx * e[3]) - e[5], out=slab)
    slab -= orad
    rest = ~(ok & (slab > m))  # NaN included
    rest &= np.arange(ego.p_max) < ego.counts[sc][:, None]  # not the padding
    r, j = np.nonzero(rest)
    gap = clear_gap(
        dx[r, j],
        dy[r, j],
        (e[2, r, j], e[3, r, j], e[4, r, j], e[5, r, j]),
        (o.ux[r], o.uy[r], o.hl[r], o.hw[r]),
    )
    ok = ok[r, j]
    hit = ok & (gap < -m)
    unsure = ~(ok & (np.abs(gap) > m))  # NaN included
    ur, uj = r[unsure], j[unsure]
    r, j = r[hit], j[hit]
    if len(ur):
        exact = rectangles_intersect(exact_ego(ur, uj), obj_corners[ur])
        r, j = np.concatenate([r, ur[exact]]), np.concatenate([j, uj[exact]])
    return r, j


def _scene_bounds(
    box_lo: np.ndarray, box_hi: np.ndarray, offsets: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Bounds (Sc, ..., 2) spanning the boxes of all proposals of each scene (rows offsets[i]:offsets[i + 1])
    from per-proposal bounds (P, ..., 2); an empty box (+inf, -inf) for a scene without rows."""
    n_sc = len(offsets) - 1
    counts = np.diff(offsets)
    if n_sc and np.all(counts == counts[0]) and counts[0] > 0:
        # Equal scenes: a reduction over a reshaped axis (much faster than reduceat; a min or max is
        # the same float in any order, and only comparisons read these bounds).
        shape = (n_sc, int(counts[0])) + box_lo.shape[1:]
        return box_lo.reshape(shape).min(axis=1), box_hi.reshape(shape).max(axis=1)
    lo = np.full((n_sc,) + box_lo.shape[1:], np.inf)
    hi = np.full((n_sc,) + box_hi.shape[1:], -np.inf)
    has = counts > 0
    lo[has] = np.minimum.reduceat(box_lo, offsets[:-1][has], axis=0)
    hi[has] = np.maximum.reduceat(box_hi, offsets[:-1][has], axis=0)
    return lo, hi


def _near_box(
    present: np.ndarray, oc: np.ndarray, orad: np.ndarray, lo: np.ndarray, hi: np.ndarray
) -> np.ndarray:
    """bool: the circle of a present object (centre oc (..., 2), radius orad) meets the box [lo, hi]
    (..., 2), all broadcast. x and y are written out (a reduction over a length-2 axis costs more
    than the comparisons)."""
    ox, oy = oc[..., 0], oc[..., 1]
    near = np.array(present, dtype=bool)
    near &= ox >= lo[..., 0] - orad
    near &= oy >= lo[..., 1] - orad
    near &= ox <= hi[..., 0] + orad
    near &= oy <= hi[..., 1] + orad
    return near


def projected_overlaps_batch(
    geo: EgoGeometry, scene_of: np.ndarray, objects: ObjectBatch, offsets: np.ndarray, n_eval: int, dt: float
) -> np.ndarray:
    """bool (P, S, K, N), S = n_eval: the ego box of step t, moved at its speed along its heading for
    offsets[k] * dt s, overlaps object n of frame t + offsets[k] (TTC's constant-velocity projections).

    The answer of `overlaps_batch` on the (P, K * S) projected boxes, with less work: a projected box's
    bounds are its box's bounds plus the shift (adding one number to four keeps their order, so the
    min and max are the same floats), and each object is first tested per frame against the box
    spanning every projection that meets that frame, then against the box spanning that projection
    for all proposals of the scene. These tests reject only what each projection's own test rejects
    too (rounding is monotone), so the survivors alone meet each proposal's projected box in
    `_pair_hits`.
    """
    p, n = geo.speed.shape[0], objects.present.shape[2]
    hits = np.zeros((p, max(n_eval, 0), len(offsets), n), dtype=bool)
    hits[_projected_hits(geo, scene_of, objects, offsets, n_eval, dt)] = True
    return hits


def _projected_hits(
    geo: EgoGeometry, scene_of: np.ndarray, objects: ObjectBatch, offsets: np.ndarray, n_eval: int, dt: float
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """`projected_overlaps_batch` as the indices (proposal, step, offset, object) of its True entries,
    in no particular order."""
    p, k_len = geo.speed.shape[0], len(offsets)
    n_sc, _, n = objects.present.shape
    none = (np.zeros(0, dtype=np.int64),) * 4
    if n == 0 or p == 0 or n_eval <= 0:
        return none
    ts = np.arange(n_eval)
    u = np.stack([np.cos(geo.heading[:, ts]), np.sin(geo.heading[:, ts])], axis=-1)  # (P, S, 2)
    # (P, K, S, 2) written C-ordered: numpy would lay the broadcast product out with P innermost,
    # which makes every later sum and gather over it stride across memory.
    shift = np.multiply(
        (geo.speed[:, None, ts] * (offsets[:, None] * dt))[..., None],
        u[:, None],
        out=np.empty((p, k_len, n_eval, 2)),
    )
    rows = _offsets(scene_of, n_sc)
    lo, hi = _scene_bounds(geo.lo[:, None, :n_eval] + shift, geo.hi[:, None, :n_eval] + shift, rows)
    # Per frame f, the box spanning the projections (k, t = f - offsets[k]) compared with it.
    n_f = n_eval + int(offsets.max())
    f_lo = np.full((n_sc, n_f, 2), np.inf)
    f_hi = np.full((n_sc, n_f, 2), -np.inf)
    for k, off in enumerate(offsets):
        f_lo[:, off : off + n_eval] = np.minimum(f_lo[:, off : off + n_eval], lo[:, k])
        f_hi[:, off : off + n_eval] = np.maximum(f_hi[:, off : off + n_eval], hi[:, k])
    oc = objects.centers[:, :n_f]  # (Sc, F, N, 2)
    orad = objects.radius[:, :n_f] + 1e-6
    sc, fi, ni = np.nonzero(_near_box(objects.present[:, :n_f], oc, orad, f_lo[:, :, None], f_hi[:, :, None]))
    # Each survivor against each projection meeting its frame, with that projection's own test.
    ki = np.tile(np.arange(k_len), len(sc))
    sc, fi, ni = (np.repeat(v, k_len) for v in (sc, fi, ni))
    ti = fi - offsets[ki]
    ok = np.flatnonzero((ti >= 0) & (ti < n_eval))
    sc, fi, ni, ki, ti = sc[ok], fi[ok], ni[ok], ki[ok], ti[ok]
    oc_c, orad_c = oc[sc, fi, ni], orad[sc, fi, ni]
    near = np.flatnonzero(_near_box(np.ones(len(sc), bool), oc_c, orad_c, lo[sc, ki, ti], hi[sc, ki, ti]))
    if len(near) == 0:
        return none
    sc, fi, ni, ki, ti = (v[near] for v in (sc, fi, ni, ki, ti))
    # Each survivor against every proposal of its scene, the ego box moved by that proposal's shift.
    ego = _EgoBoxes(geo.frames, rows, n_eval)
    sh = _scene_major(np.moveaxis(shift, -1, 0), rows, ego.p_max, 0.0)[:, sc, ki, ti]  # (2, M, P_max)
    shift_scale = float(np.abs(shift).max())

    def projected(r: np.ndarray, j: np.ndarray) -> np.ndarray:  # the exact test's boxes, as before
        pid = rows[sc[r]] + j
        return geo.corners[pid, ti[r]] + shift[pid, ki[r], ti[r]][:, None]

    r, j = _pair_hits(ego, sc, ti, (sh[0], sh[1], shift_scale), objects.corners[sc, fi, ni], projected)
    return rows[sc[r]] + j, ti[r], ki[r], ni[r]


@dataclass(frozen=True)
class SceneRows:
    """Which scene each row of a proposal batch belongs to, and those scenes' observations."""

    scene_of: np.ndarray
    """int (P,): scene index of each row (rows grouped by scene)."""
    observations: tuple[ScoringObservation, ...]
    """(S,) the scenes' observations (equal frame counts)."""
    objects: ObjectBatch
    """Their objects padded to one count, for `overlaps_batch`."""

    @classmethod
    def of(cls, scene_of: np.ndarray, observations: Sequence[ScoringObservation]) -> SceneRows:
        """Rows `scene_of` of scenes observed as `observations`."""
        return cls(np.asarray(scene_of), tuple(observations), ObjectBatch.of(observations))

    @classmethod
    def one(cls, p: int, obs: ScoringObservation) -> SceneRows:
        """P rows of a single scene."""
        return cls.of(np.zeros(p, dtype=np.int64), [obs])


def _overlaps(ego_corners: np.ndarray, obs: ScoringObservation, frames: np.ndarray) -> np.ndarray:
    """bool (P, S, N): `overlaps_batch` of one scene's proposals against its observation `obs`."""
    return overlaps_batch(
        ego_corners, np.zeros(len(ego_corners), dtype=np.int64), ObjectBatch.of([obs]), frames
    )


def no_at_fault_collision_batch(
    geo: EgoGeometry, flags: AreaFlags, rows: SceneRows, cfg: ScorerConfig
) -> np.ndarray:
    """NC (P,) in {0, 0.5, 1} of proposals of several scenes (row p against its scene's observation),
    with nuPlan's collision typing and per-proposal ignore lists (§5.1)."""
    p, t = geo.speed.shape
    nc = np.ones(p)
    hits = overlaps_batch(
        geo.corners, rows.scene_of, rows.objects, np.arange(t), (geo.lo, geo.hi), geo.frames
    )
    stop_v = cfg.collision_stopped_speed
    behind = np.deg2rad(cfg.behind_angle_deg)
    for pi in np.flatnonzero(hits.any(axis=(1, 2))):
        obs = rows.observations[rows.scene_of[pi]]
        ignored: set[int] = set()
        ts, ns = np.nonzero(hits[pi])
        for ti, ni in zip(ts, ns):  # row-major order: ascending time
            if ni in ignored:
                continue
            if geo.speed[pi, ti] <= stop_v:  # STOPPED_EGO
                ignored.add(ni)
                continue
            if not obs.is_agent[ni] or obs.first_speed[ni] <= stop_v:  # STOPPED_TRACK: at fault
                at_fault = True
            else:
                ang = relative_angle(
                    geo.heading[pi, ti], geo.rear_axles[pi, ti], obs.centers[ti, ni], cfg.mode
                )
                if ang > behind:  # ACTIVE_REAR
                    at_fault = False
                else:
                    bumper = shapely.linestrings(geo.corners[pi, ti, [0, 3]])
                    if shapely.intersects(bumper, shapely.polygons(obs.corners[ti, ni])):  # ACTIVE_FRONT
                        at_fault = True
                    else:  # ACTIVE_LATERAL
                        at_fault = bool(flags.multiple_lanes[pi, ti] or flags.non_drivable[pi, ti])
            if at_fault:
                nc[pi] = min(nc[pi], 0.0 if obs.is_agent[ni] else 0.5)
            else:
                ignored.add(ni)
    return nc


def _one_scene(p: int) -> np.ndarray:
    return np.zeros(p, dtype=np.int64)


def no_at_fault_collision(
    geo: EgoGeometry, flags: AreaFlags, obs: ScoringObservation, cfg: ScorerConfig
) -> np.ndarray:
    """NC (P,) of one scene's proposals (`no_at_fault_collision_batch`)."""
    return no_at_fault_collision_batch(geo, flags, SceneRows.one(len(geo.speed), obs), cfg)


def time_to_collision_batch(
    geo: EgoGeometry, flags: AreaFlags, rows: SceneRows, cfg: ScorerConfig
) -> np.ndarray:
    """TTC (P,) in {0, 1} of proposals of several scenes: constant-velocity projections 0, 0.3, 0.6,
    0.9 s ahead must stay clear (§5.6).

    Evaluated for steps t whose furthest projection still has an observation frame (t <= 31 for the
    41-frame EPDMS observation; all 41 steps for v1's 51-frame one).
    """
    p, t_ego = geo.speed.shape
    offsets = np.array(cfg.ttc_offsets)
    t_obs = rows.objects.present.shape[1]
    n_eval = min(t_ego, t_obs - int(offsets.max()))
    dt = cfg.simulator.dt
    ttc = np.ones(p)
    if n_eval <= 0 or rows.objects.present.shape[2] == 0:
        return ttc
    pid, ti, ki, ni = _projected_hits(geo, rows.scene_of, rows.objects, offsets, n_eval, dt)
    if not len(pid):
        return ttc
    # The hits in the row-major order of the (P, S, K, N) overlaps, which NAVSIM's loop follows. Hits
    # at steps where the ego is (nearly) stopped are passed over, and of the others only the first per
    # (proposal, object) is ever judged: judging it either ends the proposal (TTC 0) or puts the
    # object on that proposal's ignore list.
    n = rows.objects.present.shape[2]
    order = np.argsort(((pid * n_eval + ti) * len(offsets) + ki) * n + ni)
    pid, ti, ki, ni = pid[order], ti[order], ki[order], ni[order]
    moving = np.flatnonzero(~(geo.speed[pid, ti] < cfg.stopped_speed_threshold))
    pid, ti, ki, ni = pid[moving], ti[moving], ki[moving], ni[moving]
    first = np.sort(np.unique(pid * n + ni, return_index=True)[1])
    pid, ti, ki, ni = pid[first], ti[first], ki[first], ni[first]
    risky = (
        flags.multiple_lanes[pid, ti] | flags.non_drivable[pid, ti] | flags.rear_axle_in_intersection[pid, ti]
    )
    heading, origin = geo.heading[pid, ti], geo.rear_axles[pid, ti]
    target = rows.objects.centers[rows.scene_of[pid], ti + offsets[ki], ni]
    ahead = np.deg2rad(cfg.ahead_angle_deg)
    behind = np.deg2rad(cfg.behind_angle_deg)
    done = -1
    for m, (pm, risky_m) in enumerate(zip(pid.tolist(), risky.tolist())):
        if pm == done:  # this proposal already collided
            continue
        ang = relative_angle(heading[m], origin[m], target[m], cfg.mode)
        if ang < ahead or (risky_m and not ang > behind):
            ttc[pm] = 0.0
            done = pm
    return ttc


def time_to_collision(
    geo: EgoGeometry, flags: AreaFlags, obs: ScoringObservation, cfg: ScorerConfig
) -> np.ndarray:
    """TTC (P,) of one scene's proposals (`time_to_collision_batch`)."""
    return time_to_collision_batch(geo, flags, SceneRows.one(len(geo.speed), obs), cfg)


def drivable_area_compliance(flags: AreaFlags) -> np.ndarray:
    """DAC (P,): 0 if any corner leaves the drivable area at any step, t = 0 included (§5.2)."""
    return np.where(flags.non_drivable.any(axis=1), 0.0, 1.0)


def driving_direction_compliance(
    geo: EgoGeometry, flags: AreaFlags, cfg: ScorerConfig, exclude_intersections: bool = True
) -> np.ndarray:
    """DDC (P,) in {0, 0.5, 1}: the most distance driven against traffic within a 1 s window (§5.3)."""
    d = np.zeros(geo.speed.shape)
    d[:, 1:] = np.linalg.norm(np.diff(geo.centers, axis=1), axis=-1)
    mask = flags.oncoming.copy()
    if exclude_intersections:
        mask &= ~flags.center_in_intersection
    d = np.where(mask, d, 0.0)
    w = cfg.ddc_window_steps
    c = np.concatenate([np.zeros((d.shape[0], 1)), np.cumsum(d, axis=1)], axis=1)
    idx = np.arange(d.shape[1])
    window = c[:, idx + 1] - c[:, np.maximum(idx - w, 0)]  # sum of d[t - w .. t]
    m = window.max(axis=1)
    return np.where(
        m < cfg.driving_direction_compliance_threshold,
        1.0,
        np.where(m < cfg.driving_direction_violation_threshold, 0.5, 0.0),
    )


def traffic_light_compliance_batch(geo: EgoGeometry, rows: SceneRows) -> np.ndarray:
    """TLC (P,) of proposals of several scenes: 0 if the ego box touches a red on-route lane connector
    of its scene at a step where it is red (§5.4).

    Only (proposal, step, connector) triples whose bounding boxes meet go to shapely (disjoint boxes
    cannot intersect), every scene's in one `intersects` call, so ego polygons are built for those
    alone.
    """
    p, t = geo.speed.shape
    reds = [(si, r) for si, obs in enumerate(rows.observations) for r in range(len(obs.red_geoms))]
    if not reds or p == 0:
        return np.ones(p)
    red_scene = np.array([si for si, _ in reds])
    geoms = np.array([rows.observations[si].red_geoms[r] for si, r in reds], dtype=object)
    # (connector, step) pairs where it is red, against every row of its scene.
    ri, ti = np.nonzero(np.stack([rows.observations[si].red_active[:, r] for si, r in reds]))
    by_scene = np.argsort(rows.scene_of, kind="stable")
    start = np.searchsorted(rows.scene_of[by_scene], red_scene[ri], side="left")
    count = np.searchsorted(rows.scene_of[by_scene], red_scene[ri], side="right") - start
    rep = np.repeat(np.arange(len(ri)), count)
    pi = by_scene[np.repeat(start, count) + np.arange(len(rep)) - np.repeat(np.cumsum(count) - count, count)]
    ri, ti = ri[rep], ti[rep]
    x0, y0, x1, y1 = shapely.bounds(geoms).T[:, ri]
    lo, hi = geo.lo[pi, ti], geo.hi[pi, ti]  # (M, 2)
    near = np.flatnonzero((lo[:, 0] <= x1) & (hi[:, 0] >= x0) & (lo[:, 1] <= y1) & (hi[:, 1] >= y0))
    hits = np.zeros((p, t), dtype=bool)
    if len(near):
        pi, ti, ri = pi[near], ti[near], ri[near]
        touch = shapely.intersects(shapely.polygons(geo.corners[pi, ti]), geoms[ri])
        hits[pi[touch], ti[touch]] = True
    return np.where(hits.any(axis=1), 0.0, 1.0)


def traffic_light_compliance(geo: EgoGeometry, obs: ScoringObservation) -> np.ndarray:
    """TLC (P,) of one scene's proposals (`traffic_light_compliance_batch`)."""
    return traffic_light_compliance_batch(geo, SceneRows.one(len(geo.speed), obs))


def lane_keeping_batch(
    geo: EgoGeometry,
    flags: AreaFlags,
    scene_maps: Sequence[SceneMap],
    scene_of: np.ndarray,
    cfg: ScorerConfig,
) -> np.ndarray:
    """LK (P,) of proposals of several scenes: 0 if the centre stays > 0.5 m off its scene's centerline
    for 20 consecutive non-intersection steps.

    Intersection steps are skipped without resetting the counter (NAVSIM's quirk): the run at step t
    counts the off-lane steps outside intersections since the last on-lane step outside them.
    """
    over = centerline_beyond_batch(scene_maps, scene_of, geo.centers, cfg.lane_keeping_deviation_limit)
    counted = ~flags.center_in_intersection
    run_total = np.cumsum(over & counted, axis=1)
    at_reset = np.maximum.accumulate(np.where(~over & counted, run_total, 0), axis=1)
    best = (run_total - at_reset).max(axis=1, initial=0)
    return np.where(best >= cfg.lk_steps, 0.0, 1.0)


def lane_keeping(geo: EgoGeometry, flags: AreaFlags, scene_map: SceneMap, cfg: ScorerConfig) -> np.ndarray:
    """LK (P,) of one scene's proposals (`lane_keeping_batch`)."""
    return lane_keeping_batch(geo, flags, [scene_map], _one_scene(len(geo.speed)), cfg)


def raw_progress_batch(geo: EgoGeometry, scene_maps: Sequence[SceneMap], scene_of: np.ndarray) -> np.ndarray:
    """Progress (P,) in m along each proposal's scene centerline from the first to the last box centre,
    floored at 0."""
    ends = centerline_progress_batch(scene_maps, scene_of, geo.centers[:, [0, -1]])
    return np.maximum(0.0, ends[:, 1] - ends[:, 0])


def raw_progress(geo: EgoGeometry, scene_map: SceneMap) -> np.ndarray:
    """Progress (P,) of one scene's proposals (`raw_progress_batch`)."""
    return raw_progress_batch(geo, [scene_map], _one_scene(len(geo.speed)))


def normalised_progress(
    raw: np.ndarray, multiplier: np.ndarray, threshold: float, v1: bool = False
) -> np.ndarray:
    """EP (..., P) against the best masked progress of the proposals (§5.5), along the last axis (one
    scorer call per row).

    v2.1+: EP = clip(raw / max(raw * M), 0, 1) if that max exceeds `threshold`, else 1.
    v1: EP = raw * M / max(raw * M) above the threshold, else 1 where M > 0 and 0 elsewhere.
    """
    raw = np.asarray(raw, dtype=np.float64)
    masked = raw * multiplier
    if masked.shape[-1] == 0:
        return np.ones_like(raw)
    best = masked.max(axis=-1, keepdims=True)
    big = best > threshold
    with np.errstate(divide="ignore", invalid="ignore"):  # rows at or below the threshold are replaced
        if v1:
            return np.where(big, masked / best, np.where(multiplier > 0, 1.0, 0.0))
        return np.where(big, np.clip(raw / best, 0.0, 1.0), 1.0)
