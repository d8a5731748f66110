"""The NAVSIM-mode IDM step loop as it ran one scene at a time before it was batched across scenes
(superad-eval at c2af3c6): the reference `pdm_navsim_rollouts.navsim_idm_rollouts_batch` must equal.

The per-scene preparation (paths, corridors, leader candidates) is `old_prepare`, as it ran one scene at a
time before it too was batched (superad-eval at bce5058); the loop below is the one that was vectorised,
with per-path `VertexPath.interpolate` (`np.interp`) and dense leader distances to every object ahead.
"""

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
from superad_eval.pdm_navsim_rollouts import _SceneRollout
from superad_eval.scene_map import SceneMap
from superad_eval.types import ScoringScene


def old_prepare(
    scene: ScoringScene,
    scene_map: SceneMap,
    forecast: NavsimForecast,
    cfg: PDMClosedConfig,
    vehicle: VehicleParameters,
    dt: float,
) -> _SceneRollout:
    """The per-scene preparation as it was before it was batched across scenes (superad-eval at bce5058):
    paths, corridors and which candidates can lead."""
    obs = forecast.observation
    lane = navsim_starting_lane(scene, scene_map, vehicle)
    limit = cfg.fallback_speed_limit if lane is None or np.isnan(lane.speed_limit) else lane.speed_limit
    centre = VertexPath(scene.centerline, vertex_headings(scene.centerline))
    paths = [centre] + [centre.offset(lat) for lat in cfg.lateral_offsets]
    fr = np.array(cfg.speed_limit_fractions)
    n_f, n_p, steps = len(fr), len(paths), cfg.num_poses
    target = np.tile(fr * limit, n_p)
    ego = scene.ego_state
    s0 = np.array([p.line.project(ego[:2]) for p in paths])
    horizon = float(np.max(target)) * steps * dt
    n_obj, n_red = obs.corners.shape[1], len(obs.red_geoms)
    hits = np.zeros((n_p, steps + 1, n_obj + n_red), dtype=bool)
    prog = np.zeros((n_p, steps + 1, n_obj + n_red))
    frames = np.arange(0, steps + 1, FORECAST_HOLD_STEPS)  # held frames: odd steps repeat them
    for k, path in enumerate(paths):
        corridor = shapely.buffer(
            shapely.linestrings(path.substring(s0[k], s0[k] + horizon)),
            vehicle.half_width,
            cap_style="square",
        )
        shapely.prepare(corridor)
        if n_obj:
            c = obs.centers[frames]  # (F, N, 2)
            near = path.line.distance(c) <= vehicle.half_width * np.sqrt(2) + obs.radius[frames]
            fi, ni = np.nonzero(near)
            on = np.zeros(near.shape, dtype=bool)
            if len(fi):
                on[fi, ni] = shapely.intersects(corridor, shapely.polygons(obs.corners[frames[fi], ni]))
            hits[k, :, :n_obj] = np.repeat(on, FORECAST_HOLD_STEPS, axis=0)[: steps + 1]
            prog[k, :, :n_obj] = np.repeat(path.line.project(c), FORECAST_HOLD_STEPS, axis=0)[: steps + 1]
        for r, geom in enumerate(obs.red_geoms):
            if forecast.red_in_leader_search[r] and shapely.intersects(corridor, geom):
                hits[k, :, n_obj + r] = True
                cen = shapely.get_coordinates(shapely.centroid(geom))[0]
                prog[k, :, n_obj + r] = path.line.project(cen)
    used = np.flatnonzero(hits.any(axis=(0, 1)))
    used_obj = used[used < n_obj]
    return _SceneRollout(
        paths=paths,
        path_of=np.repeat(np.arange(n_p), n_f),
        target=target,
        s0=s0,
        hits=hits[:, :, used],
        prog=prog[:, :, used],
        corners=obs.corners[:, used_obj],
        centres=obs.centers[:, used_obj],
        radius=obs.radius[0, used_obj],
        lead_speed=forecast.agent_speed[used_obj],
        lead_heading=forecast.agent_heading[used_obj],
        red_geoms=[obs.red_geoms[r] for r in used[used >= n_obj] - n_obj],
    )


def old_navsim_idm_rollouts(
    scene: ScoringScene,
    scene_map: SceneMap,
    forecast: NavsimForecast,
    cfg: PDMClosedConfig,
    vehicle: VehicleParameters,
    dt: float,
) -> np.ndarray:
    """Global rear-axle poses (paths * fractions, num_poses + 1, 3), one scene, the old loop."""
    part = old_prepare(scene, scene_map, forecast, cfg, vehicle, dt)
    paths, path_of, target = part.paths, part.path_of, part.target
    steps = cfg.num_poses
    ego = scene.ego_state
    s0, length = part.s0, np.array([p.length for p in paths])
    hits, prog = part.hits, part.prog
    n_used_obj = part.corners.shape[1]
    lead_speed, lead_heading = part.lead_speed, part.lead_heading
    n = len(path_of)
    s = np.zeros((n, steps + 1))
    v = np.zeros((n, steps + 1))
    poses = np.zeros((n, steps + 1, 3))
    s[:, 0] = s0[path_of]
    v[:, 0] = ego[3]
    for k, path in enumerate(paths):
        poses[path_of == k, 0] = path.interpolate(s0[k])
    lead = np.zeros((n, 3))
    sqrt_ab = 2.0 * np.sqrt(cfg.accel_max * cfg.decel_max)
    for t in range(1, steps + 1):
        if t % LEADER_UPDATE_STEPS == 0:
            lead = np.zeros((n, 3))
            s_prev = s[:, t - 1]
            ahead = hits[path_of, t] & (prog[path_of, t] > s_prev[:, None])
            free = ~ahead.any(axis=1)
            lead[free, 0] = length[path_of[free]]
            lead[free, 2] = vehicle.half_length
            busy = np.flatnonzero(~free)
            if len(busy):
                ego_box = ego_corners(poses[busy, t - 1], vehicle)
                dist = np.full((len(busy), hits.shape[2]), np.inf)
                cols = np.flatnonzero(ahead[busy, :n_used_obj].any(axis=0))
                if len(cols):
                    dist[:, cols] = rectangle_distance(ego_box[:, None], part.corners[t, cols][None])
                if part.red_geoms:
                    ego_polys = shapely.polygons(ego_box)
                    for j, geom in enumerate(part.red_geoms):
                        dist[:, n_used_obj + j] = shapely.distance(ego_polys, geom)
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
