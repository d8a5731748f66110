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

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import shapely

from superad_eval.config import ScorerConfig
from superad_eval.geometry import box_bounds, ego_centers, ego_corners, rectangles_intersect, relative_angle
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


def ego_geometry(states: np.ndarray, cfg: ScorerConfig) -> EgoGeometry:
    """Ego boxes of simulated states (P, T, 11)."""
    corners = ego_corners(states, cfg.vehicle)
    lo, hi = box_bounds(corners)
    return EgoGeometry(
        corners=corners,
        centers=ego_centers(states, cfg.vehicle),
        rear_axles=states[..., :2].copy(),
        speed=np.hypot(states[..., VX], states[..., VY]),
        heading=states[..., HEADING].copy(),
        lo=lo,
        hi=hi,
    )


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
) -> np.ndarray:
    """bool (P, S, N): ego boxes (P, S, 4, 2) overlap the object boxes of frames `frames` (S,) of their
    own scene (`objects` of scene `scene_of[p]`, N its padded object count).

    Two cheap rejections precede the exact separating-axis test: object circles against the box
    spanned by all proposals of that scene at that step, then against each proposal's circumcircle.
    `bounds` are the boxes' `box_bounds` ((P, S, 2) each) when the caller has them.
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
    # Every near (scene, step, object) against every proposal of that scene.
    pid, sc, si, ni = _per_proposal(offsets, sc, si, ni)
    keep = _circles_meet(ego_corners[pid, si], oc[sc, si, ni], orad[sc, si, ni])
    if len(keep):
        pid, sc, si, ni = pid[keep], sc[keep], si[keep], ni[keep]
        hit = rectangles_intersect(ego_corners[pid, si], objects.corners[sc, frames[si], ni])
        out[pid[hit], si[hit], ni[hit]] = True
    return out


def _scene_bounds(
    box_lo: np.ndarray, box_hi: np.ndarray, offsets: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Bounds (Sc, ..., 2) spanning the boxes of all proposals of each scene (rows offsets[i]:offsets[i + 1])
    from per-proposal bounds (P, ..., 2); an empty box (+inf, -inf) for a scene without rows."""
    n_sc = len(offsets) - 1
    lo = np.full((n_sc,) + box_lo.shape[1:], np.inf)
    hi = np.full((n_sc,) + box_hi.shape[1:], -np.inf)
    has = np.diff(offsets) > 0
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


def _per_proposal(offsets: np.ndarray, sc: np.ndarray, *rest: np.ndarray) -> tuple[np.ndarray, ...]:
    """Entries (scene sc, *rest) repeated once per proposal of their scene: (proposal ids, sc, *rest)."""
    cnt = np.diff(offsets)[sc]
    rep = np.repeat(np.arange(len(sc)), cnt)
    pid = offsets[sc][rep] + np.arange(len(rep)) - np.repeat(np.cumsum(cnt) - cnt, cnt)
    return (pid, sc[rep], *(r[rep] for r in rest))


def _circles_meet(corners: np.ndarray, oc: np.ndarray, orad: np.ndarray) -> np.ndarray:
    """Indices of the rectangles (M, 4, 2) whose circumcircle meets their object's circle (centres oc
    (M, 2), radii orad (M,))."""
    return _diagonals_meet(corners[:, 0], corners[:, 2], oc, orad)


def _diagonals_meet(a0: np.ndarray, a2: np.ndarray, oc: np.ndarray, orad: np.ndarray) -> np.ndarray:
    """`_circles_meet` of rectangles given by opposite corners a0, a2 (M, 2) (FL and RR)."""
    ec = 0.5 * (a0 + a2)  # rectangle centre
    diag = a0 - a2
    er = 0.5 * np.sqrt(diag[:, 0] ** 2 + diag[:, 1] ** 2)
    rel = ec - oc
    d2 = rel[:, 0] ** 2 + rel[:, 1] ** 2
    reach = er + orad
    return np.flatnonzero(d2 <= reach * reach)


def projected_overlaps_batch(
    geo: EgoGeometry, scene_of: np.ndarray, objects: ObjectBatch, offsets: np.ndarray, n_eval: int, dt: float
) -> np.ndarray:
    """bool (P, S, K, N), S = n_eval: the ego box of step t, moved at its speed along its heading for
    offsets[k] * dt s, overlaps object n of frame t + offsets[k] (TTC's constant-velocity projections).

    The answer of `overlaps_batch` on the (P, K * S) projected boxes, with less work: a projected box's
    bounds are its box's bounds plus the shift (adding one number to four keeps their order, so the
    min and max are the same floats), and each object is first tested per frame against the box
    spanning every projection that meets that frame. That test rejects only what each projection's
    own test rejects too (rounding is monotone), so the survivors alone take the per-projection tests.
    """
    p, k_len = geo.speed.shape[0], len(offsets)
    n_sc, _, n = objects.present.shape
    hits = np.zeros((p, max(n_eval, 0), k_len, n), dtype=bool)
    if n == 0 or p == 0 or n_eval <= 0:
        return hits
    ts = np.arange(n_eval)
    u = np.stack([np.cos(geo.heading[:, ts]), np.sin(geo.heading[:, ts])], axis=-1)  # (P, S, 2)
    shift = (geo.speed[:, None, ts] * (offsets[:, None] * dt))[..., None] * u[:, None]  # (P, K, S, 2)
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
        return hits
    sc, fi, ni, ki, ti, oc_c, orad_c = (v[near] for v in (sc, fi, ni, ki, ti, oc_c, orad_c))
    pid, sc, fi, ni, ki, ti, oc_c, orad_c = _per_proposal(rows, sc, fi, ni, ki, ti, oc_c, orad_c)
    # The circle test needs only the diagonal FL-RR of each projected box; the full boxes (M, 4, 2) are
    # built for its survivors (the same sums corner by corner).
    sh = shift[pid, ki, ti]  # (M, 2)
    keep = _diagonals_meet(geo.corners[pid, ti, 0] + sh, geo.corners[pid, ti, 2] + sh, oc_c, orad_c)
    if len(keep):
        pid, sc, fi, ni, ki, ti = pid[keep], sc[keep], fi[keep], ni[keep], ki[keep], ti[keep]
        corners = geo.corners[pid, ti] + sh[keep][:, None]  # the projected boxes
        hit = rectangles_intersect(corners, objects.corners[sc, fi, ni])
        hits[pid[hit], ti[hit], ki[hit], ni[hit]] = True
    return hits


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
    hits = overlaps_batch(geo.corners, rows.scene_of, rows.objects, np.arange(t), (geo.lo, geo.hi))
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
    hits_arr = projected_overlaps_batch(geo, rows.scene_of, rows.objects, offsets, n_eval, dt)  # (P, S, K, N)
    ahead = np.deg2rad(cfg.ahead_angle_deg)
    behind = np.deg2rad(cfg.behind_angle_deg)
    for pi in np.flatnonzero(hits_arr.any(axis=(1, 2, 3))):
        obs = rows.observations[rows.scene_of[pi]]
        ignored: set[int] = set()
        for ti, ki, ni in zip(*np.nonzero(hits_arr[pi])):
            if ni in ignored or geo.speed[pi, ti] < cfg.stopped_speed_threshold:
                continue
            ang = relative_angle(
                geo.heading[pi, ti], geo.rear_axles[pi, ti], obs.centers[ti + offsets[ki], ni], cfg.mode
            )
            risky_area = (
                flags.multiple_lanes[pi, ti]
                or flags.non_drivable[pi, ti]
                or flags.rear_axle_in_intersection[pi, ti]
            )
            if ang < ahead or (risky_area and not ang > behind):
                ttc[pi] = 0.0
                break
            ignored.add(ni)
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

    Only (proposal, step) pairs whose bounding box meets the connector's go to shapely (disjoint boxes
    cannot intersect), so ego polygons are built for those alone.
    """
    p, t = geo.speed.shape
    hits = np.zeros((p, t), dtype=bool)
    lo, hi = geo.lo, geo.hi  # (P, T, 2)
    for si, obs in enumerate(rows.observations):
        if len(obs.red_geoms) == 0:
            continue
        mine = np.flatnonzero(rows.scene_of == si)
        for r, geom in enumerate(obs.red_geoms):
            steps = np.flatnonzero(obs.red_active[:, r])
            if not len(steps):
                continue
            x0, y0, x1, y1 = shapely.bounds(geom)
            lo_r, hi_r = lo[mine][:, steps], hi[mine][:, steps]
            near = (lo_r[..., 0] <= x1) & (hi_r[..., 0] >= x0) & (lo_r[..., 1] <= y1) & (hi_r[..., 1] >= y0)
            pi, ti = np.nonzero(near)
            if len(pi):
                boxes = shapely.polygons(geo.corners[mine[pi], steps[ti]])
                hits[mine[pi], steps[ti]] |= shapely.intersects(boxes, geom)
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
