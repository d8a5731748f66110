"""Spec-mode PDM-Closed IDM rollouts as they ran one scene at a time before they were batched across scenes
(superad-eval at bce5058, `pdm_closed.idm_rollouts` and `_lead_candidates`): the reference
`pdm_spec_rollouts.idm_rollouts_batch` must equal bit for bit."""

from __future__ import annotations

import numpy as np
import shapely

from superad_eval.config import PDMClosedConfig, ScorerConfig
from superad_eval.observation import ScoringObservation
from superad_eval.polyline import Polyline
from superad_eval.scene_map import SceneMap
from superad_eval.types import LANE_LAYERS, ScoringScene


def old_starting_speed_limit(scene: ScoringScene, scene_map: SceneMap, fallback: float) -> float:
    """Speed limit (m/s) of the on-route lane holding the ego rear axle with the least heading error.

    Falls back to any lane holding the rear axle, then to `fallback` when none has a limit.
    """
    x, y, h = scene.ego_state[:3]
    pt = shapely.points(x, y)
    best: tuple[float, float] | None = None
    route = set(scene.route_lane_ids)
    for p in scene.map_polygons:
        if p.layer not in LANE_LAYERS or np.isnan(p.speed_limit):
            continue
        if not shapely.contains(scene_map.polygon_of(p.id), pt):
            continue
        err = np.pi
        if p.centerline is not None:
            line = Polyline(p.centerline)
            lane_h = line.interpolate(line.project(np.array([x, y])))[2]
            err = abs(float(np.angle(np.exp(1j * (h - lane_h)))))
        key = (0.0 if p.id in route else 1.0) * 10 + err
        if best is None or key < best[0]:
            best = (key, p.speed_limit)
    return best[1] if best is not None else fallback


def old_lead_candidates(
    path: Polyline, obs: ScoringObservation, half_width: float, polys: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Per frame, for every object then every red light: the arc length at which it starts on the path
    corridor (inf when it does not touch the corridor, the path buffered by the ego half width) and its
    speed along the path (red lights 0). Arrays (T, N + R). `polys` (T, N) caches object polygons
    (None = not built yet)."""
    line = shapely.linestrings(path.points)
    corridor = shapely.buffer(line, half_width)
    shapely.prepare(corridor)
    t, n = obs.present.shape
    start = np.full((t, n), np.inf)
    speed = np.zeros((t, n))
    if n and obs.present.any():
        # Cheap reject on box centres (prepared point-in-polygon against a corridor widened by the largest
        # box circumradius); only the remaining boxes are intersected with the corridor exactly.
        coarse = shapely.buffer(line, half_width + float(obs.radius[obs.present].max()) + 1e-6)
        shapely.prepare(coarse)
        idx = np.nonzero(obs.present)
        c = obs.centers[idx]
        keep = shapely.contains_xy(coarse, c[:, 0], c[:, 1])
        idx = (idx[0][keep], idx[1][keep])
        if len(idx[0]):
            # Object polygons are built on first use and shared with the other paths.
            missing = np.array([g is None for g in polys[idx]], dtype=bool)
            if missing.any():
                polys[idx[0][missing], idx[1][missing]] = shapely.polygons(
                    obs.corners[idx[0][missing], idx[1][missing]]
                )
            on = shapely.intersects(corridor, polys[idx])
            on_idx = (idx[0][on], idx[1][on])
            if len(on_idx[0]):
                # Arc length of the box centre, minus the box's reach backwards along the local path
                # direction: where the box starts on the path (exact on straight path pieces).
                s_center = shapely.line_locate_point(line, shapely.points(obs.centers[on_idx]))
                h = path.interpolate(s_center)[:, 2]
                tangent = np.stack([np.cos(h), np.sin(h)], axis=-1)
                rel = obs.corners[on_idx] - obs.centers[on_idx][:, None]
                first = s_center + np.einsum("mkd,md->mk", rel, tangent).min(axis=-1)
                start[on_idx] = first
                vel = obs.velocities[on_idx]
                speed[on_idx] = vel[:, 0] * np.cos(h) + vel[:, 1] * np.sin(h)
    r = len(obs.red_geoms)
    red_start = np.full((t, r), np.inf)
    for k, g in enumerate(obs.red_geoms):
        if shapely.intersects(corridor, g):
            ring = shapely.points(shapely.get_coordinates(g))
            red_start[obs.red_active[:, k], k] = shapely.line_locate_point(line, ring).min()
    return np.concatenate([start, red_start], axis=1), np.concatenate([speed, np.zeros((t, r))], axis=1)


def old_idm_rollouts(
    scene: ScoringScene,
    scene_map: SceneMap,
    obs: ScoringObservation,
    cfg: PDMClosedConfig,
    scorer_cfg: ScorerConfig,
) -> np.ndarray:
    """Global rear-axle poses (paths * fractions, num_poses + 1, 3) of the IDM proposals, ordered
    [centerline, offsets...] x speed fractions."""
    dt = scorer_cfg.simulator.dt
    veh = scorer_cfg.vehicle
    center = Polyline(scene.centerline)
    limit = old_starting_speed_limit(scene, scene_map, cfg.fallback_speed_limit)
    ego = scene.ego_state
    steps = cfg.num_poses
    t_obs = obs.present.shape[0]
    paths = [center.offset(lat) for lat in (0.0, *cfg.lateral_offsets)]
    polys = np.full(obs.present.shape, None, dtype=object)  # (T, N), filled lazily, shared by the paths
    leads = [old_lead_candidates(path, obs, veh.half_width, polys) for path in paths]
    fr = np.array(cfg.speed_limit_fractions)
    n_f = len(fr)
    # (paths, T, M + 1): a sentinel column "nothing ahead" keeps argmin defined without objects.
    lead_s = np.stack([np.concatenate([ls, np.full((t_obs, 1), np.inf)], axis=1) for ls, _ in leads])
    lead_v = np.stack([np.concatenate([lv, np.zeros((t_obs, 1))], axis=1) for _, lv in leads])
    # Only objects that touch some corridor at some time can lead; dropping the rest changes no argmin.
    used = np.isfinite(lead_s).any(axis=(0, 1))
    used[-1] = True
    lead_s, lead_v = lead_s[:, :, used], lead_v[:, :, used]
    path_of = np.repeat(np.arange(len(paths)), n_f)
    target = np.tile(fr * limit, len(paths))
    length = np.array([p.length for p in paths])[path_of]
    s = np.array([p.project(ego[:2]) for p in paths])[path_of]
    v = np.full(len(path_of), max(0.0, float(ego[3])))
    rows = np.arange(len(path_of))
    prog = np.zeros((len(path_of), steps + 1))
    prog[:, 0] = s
    sqrt_ab = 2.0 * np.sqrt(cfg.accel_max * cfg.decel_max)
    for i in range(steps):
        fi = min(i, t_obs - 1)
        cand_s, cand_v = lead_s[path_of, fi], lead_v[path_of, fi]  # (proposals, M + 1)
        gap = np.where(cand_s > s[:, None], cand_s - (s[:, None] + veh.front_length), np.inf)
        j = np.argmin(gap, axis=1)
        g, vl = gap[rows, j], cand_v[rows, j]
        # The path end acts as a standstill obstacle so the ego never runs off the centerline.
        end_gap = length - (s + veh.front_length)
        use_end = end_gap < g
        g = np.where(use_end, end_gap, g)
        vl = np.where(use_end, 0.0, vl)
        free = 1.0 - (v / np.maximum(target, 1e-6)) ** cfg.idm_exponent
        s_star = cfg.min_gap + v * cfg.headway_time + v * (v - vl) / sqrt_ab
        inter = np.where(np.isfinite(g), (s_star / np.maximum(g, cfg.min_gap)) ** 2, 0.0)
        acc = np.clip(cfg.accel_max * (free - inter), -cfg.decel_max, cfg.accel_max)
        v_new = np.maximum(0.0, v + acc * dt)
        s = np.minimum(s + 0.5 * (v + v_new) * dt, length)
        v = v_new
        prog[:, i + 1] = s
    out = np.empty((len(path_of), steps + 1, 3))
    for k, path in enumerate(paths):
        sel = path_of == k
        out[sel] = path.interpolate(prog[sel])
    out[:, 0] = ego[:3]  # the proposal starts at the ego pose, not its projection
    out[..., 2] = np.unwrap(out[..., 2], axis=1)
    return out
