"""The per-scene NAVSIM-mode IDM rollout as it was before it was batched across scenes (superad-eval at
c2af3c6), kept verbatim as the reference the batched `pdm_navsim.navsim_idm_rollouts_batch` must equal."""

from __future__ import annotations

import numpy as np
import shapely

from superad_eval.config import PDMClosedConfig, VehicleParameters
from superad_eval.geometry import ego_corners
from superad_eval.pdm_navsim import (
    FORECAST_HOLD_STEPS,
    LEADER_UPDATE_STEPS,
    NavsimForecast,
    VertexPath,
    _normalize_angle,
    navsim_starting_lane,
    rectangle_distance,
    vertex_headings,
)
from superad_eval.scene_map import SceneMap
from superad_eval.types import ScoringScene


def old_navsim_idm_rollouts(
    scene: ScoringScene,
    scene_map: SceneMap,
    forecast: NavsimForecast,
    cfg: PDMClosedConfig,
    vehicle: VehicleParameters,
    dt: float,
) -> np.ndarray:
    """Global rear-axle poses (paths * fractions, num_poses + 1, 3) of NAVSIM's IDM proposals, ordered
    [centerline, offsets...] x speed fractions, pose 0 the ego's projection onto each path."""
    obs = forecast.observation
    lane = navsim_starting_lane(scene, scene_map, vehicle)
    limit = cfg.fallback_speed_limit if lane is None or np.isnan(lane.speed_limit) else lane.speed_limit
    centre = VertexPath(scene.centerline, vertex_headings(scene.centerline))
    paths = [centre] + [centre.offset(lat) for lat in cfg.lateral_offsets]
    fr = np.array(cfg.speed_limit_fractions)
    n_f, n_p, steps = len(fr), len(paths), cfg.num_poses
    path_of = np.repeat(np.arange(n_p), n_f)
    target = np.tile(fr * limit, n_p)
    ego = scene.ego_state
    s0 = np.array([p.line.project(ego[:2]) for p in paths])
    length = np.array([p.length for p in paths])
    horizon = float(np.max(target)) * steps * dt
    n_obj, n_red = obs.corners.shape[1], len(obs.red_geoms)
    # Per path and forecast frame: which objects meet the corridor, and their arc length on the path.
    hits = np.zeros((n_p, steps + 1, n_obj + n_red), dtype=bool)
    prog = np.zeros((n_p, steps + 1, n_obj + n_red))
    for k, path in enumerate(paths):
        corridor = shapely.buffer(
            shapely.linestrings(path.substring(s0[k], s0[k] + horizon)),
            vehicle.half_width,
            cap_style="square",
        )
        shapely.prepare(corridor)
        frames = np.arange(0, steps + 1, FORECAST_HOLD_STEPS)  # held frames: odd steps repeat them
        if n_obj:
            c = obs.centers[frames]  # (F, N, 2)
            near = path.line.distance(c) <= vehicle.half_width * np.sqrt(2) + obs.radius[frames]
            fi, ni = np.nonzero(near)
            on = np.zeros(near.shape, dtype=bool)
            if len(fi):
                on[fi, ni] = shapely.intersects(corridor, shapely.polygons(obs.corners[frames[fi], ni]))
            full = np.repeat(on, FORECAST_HOLD_STEPS, axis=0)[: steps + 1]
            hits[k, :, :n_obj] = full
            prog[k, :, :n_obj] = np.repeat(path.line.project(c), FORECAST_HOLD_STEPS, axis=0)[: steps + 1]
        for r, geom in enumerate(obs.red_geoms):
            if forecast.red_in_leader_search[r] and shapely.intersects(corridor, geom):
                hits[k, :, n_obj + r] = True
                cen = shapely.get_coordinates(shapely.centroid(geom))[0]
                prog[k, :, n_obj + r] = path.line.project(cen)
    used = np.flatnonzero(hits.any(axis=(0, 1)))
    hits, prog = hits[:, :, used], prog[:, :, used]
    used_obj = used[used < n_obj]
    n_used_obj = len(used_obj)
    red_used = used[used >= n_obj] - n_obj
    lead_speed = forecast.agent_speed[used_obj]
    lead_heading = forecast.agent_heading[used_obj]

    n = len(path_of)
    s = np.zeros((n, steps + 1))
    v = np.zeros((n, steps + 1))
    poses = np.zeros((n, steps + 1, 3))
    s[:, 0] = s0[path_of]
    v[:, 0] = ego[3]
    for k, path in enumerate(paths):
        poses[path_of == k, 0] = path.interpolate(s0[k])
    lead = np.zeros((n, 3))  # progress, velocity, rear length; zero-initialised as NAVSIM's array
    sqrt_ab = 2.0 * np.sqrt(cfg.accel_max * cfg.decel_max)
    for t in range(1, steps + 1):
        if t % LEADER_UPDATE_STEPS == 0:
            lead = np.zeros((n, 3))
            s_prev = s[:, t - 1]
            ahead = hits[path_of, t] & (prog[path_of, t] > s_prev[:, None])  # (n, M)
            free = ~ahead.any(axis=1)
            lead[free, 0] = length[path_of[free]]
            lead[free, 2] = vehicle.half_length
            busy = np.flatnonzero(~free)
            if len(busy):
                ego_box = ego_corners(poses[busy, t - 1], vehicle)  # (B, 4, 2)
                dist = np.full((len(busy), len(used)), np.inf)
                # Distances only to objects ahead of some busy proposal; the rest cannot be the argmin.
                cols = np.flatnonzero(ahead[busy, :n_used_obj].any(axis=0))
                if len(cols):
                    dist[:, cols] = rectangle_distance(ego_box[:, None], obs.corners[t, used_obj[cols]][None])
                if len(red_used):
                    ego_polys = shapely.polygons(ego_box)
                    for j, r in enumerate(red_used):
                        dist[:, n_used_obj + j] = shapely.distance(ego_polys, obs.red_geoms[r])
                dist = np.where(ahead[busy], dist, np.inf)
                j = np.argmin(dist, axis=1)
                lead[busy, 0] = s_prev[busy] + dist[np.arange(len(busy)), j]
                is_obj = j < n_used_obj
                jo = np.minimum(j, max(n_used_obj - 1, 0))
                if n_used_obj:
                    rel = _normalize_angle(lead_heading[jo] - poses[busy, t - 1, 2])
                    lead[busy, 1] = np.where(is_obj, lead_speed[jo] * np.cos(rel), 0.0)
        v_prev = v[:, t - 1]
        s_star = cfg.min_gap + v_prev * cfg.headway_time + v_prev * (v_prev - lead[:, 1]) / sqrt_ab
        s_alpha = np.maximum(lead[:, 0] - s[:, t - 1] - lead[:, 2], cfg.min_gap)
        acc = cfg.accel_max * (1 - (v_prev / target) ** cfg.idm_exponent - (s_star / s_alpha) ** 2)
        acc = np.clip(acc, -cfg.decel_max, cfg.accel_max)
        s[:, t] = s[:, t - 1] + dt * v_prev
        v[:, t] = v_prev + dt * acc
        for k, path in enumerate(paths):
            sel = path_of == k
            poses[sel, t] = path.interpolate(s[sel, t])
    return poses
