"""The NAVSIM-mode IDM step loop as it ran one scene at a time before it was batched across scenes
(superad-eval at c2af3c6): the reference `pdm_navsim_rollouts.navsim_idm_rollouts_batch` must equal.

The per-scene preparation (paths, corridors, leader candidates) is unchanged and shared
(`pdm_navsim_rollouts._prepare`); the loop below is the one that was vectorised, with per-path
`VertexPath.interpolate` (`np.interp`) and dense leader distances to every object ahead.
"""

from __future__ import annotations

import numpy as np
import shapely

from superad_eval.config import PDMClosedConfig, VehicleParameters
from superad_eval.geometry import ego_corners
from superad_eval.pdm_navsim import LEADER_UPDATE_STEPS, NavsimForecast, _normalize_angle, rectangle_distance
from superad_eval.pdm_navsim_rollouts import _prepare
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
    """Global rear-axle poses (paths * fractions, num_poses + 1, 3), one scene, the old loop."""
    part = _prepare(scene, scene_map, forecast, cfg, vehicle, dt)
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
