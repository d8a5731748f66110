"""Per-proposal sub-metrics of NAVSIM's PDMScorer: NC, DAC, DDC, TLC, TTC, LK and raw progress (spec §5).

Inputs are simulated states (P, T, 11) of P proposals, the scene's `SceneMap` and a
`ScoringObservation`; outputs are (P,) arrays. Overlap candidates are found in numpy (separating
axes on rectangles); only the rare actual contacts go through per-event logic, which has to be
sequential because non-at-fault contacts make a track ignored for the rest of the horizon.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import shapely

from superad_eval.config import ScorerConfig
from superad_eval.geometry import ego_centers, ego_corners, rectangles_intersect, relative_angle
from superad_eval.observation import ScoringObservation, red_light_hits
from superad_eval.scene_map import AreaFlags, SceneMap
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

    def polygons(self) -> np.ndarray:
        """(P, T) shapely polygons of the ego box."""
        return shapely.polygons(self.corners)


def ego_geometry(states: np.ndarray, cfg: ScorerConfig) -> EgoGeometry:
    """Ego boxes of simulated states (P, T, 11)."""
    return EgoGeometry(
        corners=ego_corners(states, cfg.vehicle),
        centers=ego_centers(states, cfg.vehicle),
        rear_axles=states[..., :2].copy(),
        speed=np.hypot(states[..., VX], states[..., VY]),
        heading=states[..., HEADING].copy(),
    )


def _overlaps(ego_corners: np.ndarray, obs: ScoringObservation, frames: np.ndarray) -> np.ndarray:
    """bool (P, S, N): ego boxes (P, S, 4, 2) overlap object boxes of obs frames `frames` (S,).

    Two cheap rejections precede the exact separating-axis test: object circles against the box
    spanned by all proposals at that step, then against each proposal's circumcircle.
    """
    p, s_len = ego_corners.shape[:2]
    n = obs.corners.shape[1]
    out = np.zeros((p, s_len, n), dtype=bool)
    if n == 0 or p == 0:
        return out
    oc = obs.centers[frames]  # (S, N, 2)
    orad = obs.radius[frames] + 1e-6
    lo = ego_corners.min(axis=(0, 2))[:, None]  # (S, 1, 2)
    hi = ego_corners.max(axis=(0, 2))[:, None]
    near = (
        obs.present[frames]
        & np.all(oc >= lo - orad[..., None], axis=-1)
        & np.all(oc <= hi + orad[..., None], axis=-1)
    )
    si, ni = np.nonzero(near)
    if len(si) == 0:
        return out
    ec = 0.5 * (ego_corners[:, si, 0] + ego_corners[:, si, 2])  # (P, M, 2): rectangle centre
    er = 0.5 * np.sqrt(np.sum((ego_corners[:, si, 0] - ego_corners[:, si, 2]) ** 2, axis=-1))
    d2 = np.sum((ec - oc[si, ni][None]) ** 2, axis=-1)
    reach = er + orad[si, ni][None]
    pi, mi = np.nonzero(d2 <= reach * reach)
    if len(pi):
        hit = rectangles_intersect(ego_corners[pi, si[mi]], obs.corners[frames[si[mi]], ni[mi]])
        out[pi[hit], si[mi][hit], ni[mi][hit]] = True
    return out


def no_at_fault_collision(
    geo: EgoGeometry, flags: AreaFlags, obs: ScoringObservation, cfg: ScorerConfig
) -> np.ndarray:
    """NC (P,) in {0, 0.5, 1}, with nuPlan's collision typing and per-proposal ignore lists (§5.1)."""
    p, t = geo.speed.shape
    nc = np.ones(p)
    hits = _overlaps(geo.corners, obs, np.arange(t))
    stop_v = cfg.collision_stopped_speed
    behind = np.deg2rad(cfg.behind_angle_deg)
    for pi in range(p):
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


def time_to_collision(
    geo: EgoGeometry, flags: AreaFlags, obs: ScoringObservation, cfg: ScorerConfig
) -> np.ndarray:
    """TTC (P,) in {0, 1}: constant-velocity projections 0, 0.3, 0.6, 0.9 s ahead must stay clear (§5.6).

    Evaluated for steps t whose furthest projection still has an observation frame (t <= 31 for the
    41-frame EPDMS observation; all 41 steps for v1's 51-frame one).
    """
    p, t_ego = geo.speed.shape
    offsets = np.array(cfg.ttc_offsets)
    t_obs = obs.present.shape[0]
    n_eval = min(t_ego, t_obs - int(offsets.max()))
    dt = cfg.simulator.dt
    ttc = np.ones(p)
    if n_eval <= 0 or obs.present.shape[1] == 0:
        return ttc
    ts = np.arange(n_eval)
    u = np.stack([np.cos(geo.heading[:, ts]), np.sin(geo.heading[:, ts])], axis=-1)  # (P, S, 2)
    # All projections in one overlap query: (P, K * S) boxes against frames t + k.
    shift = (geo.speed[:, None, ts] * (offsets[:, None] * dt))[..., None] * u[:, None]  # (P, K, S, 2)
    projected = geo.corners[:, None, ts] + shift[:, :, :, None]  # (P, K, S, 4, 2)
    frames = (ts[None, :] + offsets[:, None]).reshape(-1)
    hits_k = _overlaps(projected.reshape(p, -1, 4, 2), obs, frames).reshape(p, len(offsets), n_eval, -1)
    hits_arr = hits_k.transpose(0, 2, 1, 3)  # (P, S, K, N): time-major as NAVSIM iterates
    ahead = np.deg2rad(cfg.ahead_angle_deg)
    behind = np.deg2rad(cfg.behind_angle_deg)
    for pi in range(p):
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


def traffic_light_compliance(geo: EgoGeometry, obs: ScoringObservation) -> np.ndarray:
    """TLC (P,): 0 if the ego box touches a red on-route lane connector at any step (§5.4)."""
    if len(obs.red_geoms) == 0:
        return np.ones(geo.speed.shape[0])
    hits = red_light_hits(obs, geo.polygons())
    return np.where(hits.any(axis=1), 0.0, 1.0)


def lane_keeping(geo: EgoGeometry, flags: AreaFlags, scene_map: SceneMap, cfg: ScorerConfig) -> np.ndarray:
    """LK (P,): 0 if the centre stays > 0.5 m off the centerline for 20 consecutive non-intersection steps.

    Intersection steps are skipped without resetting the counter (NAVSIM's quirk), so they are simply
    removed from the sequence before measuring runs.
    """
    dev = scene_map.centerline_distance(geo.centers)  # (P, T)
    over = dev > cfg.lane_keeping_deviation_limit
    lk = np.ones(over.shape[0])
    need = cfg.lk_steps
    for pi in range(over.shape[0]):
        seq = over[pi][~flags.center_in_intersection[pi]]
        run = best = 0
        for v in seq:
            run = run + 1 if v else 0
            best = max(best, run)
        if best >= need:
            lk[pi] = 0.0
    return lk


def raw_progress(geo: EgoGeometry, scene_map: SceneMap) -> np.ndarray:
    """Progress (P,) in m along the centerline from the first to the last box centre, floored at 0."""
    ends = scene_map.progress(geo.centers[:, [0, -1]])
    return np.maximum(0.0, ends[:, 1] - ends[:, 0])


def normalised_progress(
    raw: np.ndarray, multiplier: np.ndarray, threshold: float, v1: bool = False
) -> np.ndarray:
    """EP (P,) against the best masked progress of the proposals (§5.5).

    v2.1+: EP = clip(raw / max(raw * M), 0, 1) if that max exceeds `threshold`, else 1.
    v1: EP = raw * M / max(raw * M) above the threshold, else 1 where M > 0 and 0 elsewhere.
    """
    masked = raw * multiplier
    best = masked.max() if len(masked) else 0.0
    if best > threshold:
        return masked / best if v1 else np.clip(raw / best, 0.0, 1.0)
    return np.where(multiplier > 0, 1.0, 0.0) if v1 else np.ones_like(raw)
