"""NAVSIM-mode PDM-Closed IDM rollouts for many scenes at once (`EvalMode.NAVSIM`; see `pdm_navsim`).

The IDM recurrence is a 50-step loop, so one scene at a time it is Python overhead: per step a handful
of small numpy calls per path. Here every scene of a batch is prepared on its own (its paths, and the
shapely corridor tests that say which objects can lead and at what arc length), and then one loop steps
all their proposals together. Each step computes exactly what the per-scene loop computed, element by
element, so the poses are bit-identical (`tests/eval/test_rollouts_batched.py` checks this against the
per-scene loop on busy scenes):

- path poses come from `_PathBank.interpolate`, numpy's `interp` restated for many polylines at once
  (same segment choice, same slope, same formula);
- leader distances are computed only for the (proposal, object) pairs that can be the nearest: a box
  lies within its circumscribed disk and both box centres lie inside their boxes, so
  |c_e - c_o| - R_e - R_o <= distance <= |c_e - c_o|, and an object whose lower bound exceeds the least
  upper bound of its proposal cannot be the argmin. The remaining pairs go to `rectangle_distance_pairs`
  (elementwise, the same values as the dense `rectangle_distance` call).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import shapely

from superad_eval.config import PDMClosedConfig, VehicleParameters
from superad_eval.corridor import HIT, UNDECIDED, classify_boxes
from superad_eval.geometry import ego_centers, ego_corners
from superad_eval.pdm_navsim import (
    FORECAST_HOLD_STEPS,
    LEADER_UPDATE_STEPS,
    NavsimForecast,
    VertexPath,
    _normalize_angle,
    navsim_starting_lane,
    rectangle_distance_pairs,
    substrings_batch,
    vertex_paths_batch,
)
from superad_eval.polyline import project_and_distance_many
from superad_eval.scene_map import SceneMap
from superad_eval.types import ScoringScene

#: Slack (m) on the distance bounds, far above their rounding error, so pruning never drops the argmin.
_BOUND_SLACK = 1e-6


class _PathBank:
    """Many `VertexPath`s padded to one vertex count, interpolated together exactly as `np.interp` does.

    `np.interp(q, s, f)` picks j = #(s <= q) - 1, returns f[j] when j is the last vertex or s[j] == q,
    else slope * (q - s[j]) + f[j] with slope = (f[j+1] - f[j]) / (s[j+1] - s[j]); the queries here are
    clipped to [1e-5, length] and s[0] = 0, so j is always a valid vertex.
    """

    def __init__(self, paths: Sequence[VertexPath]) -> None:
        k = max(len(p.s) for p in paths)
        n = len(paths)
        self.s = np.full((n, k), np.inf)  # padding never counts as <= q
        self.f = np.zeros((n, k, 3))  # x, y, unwrapped heading
        self.last = np.array([len(p.s) - 1 for p in paths])
        for i, p in enumerate(paths):
            m = len(p.s)
            self.s[i, :m] = p.s
            self.f[i, :m, 0], self.f[i, :m, 1], self.f[i, :m, 2] = p.points[:, 0], p.points[:, 1], p.headings
        with np.errstate(invalid="ignore"):
            # Slopes of every segment (padding gives NaN / inf and is never selected).
            self.slope = (self.f[:, 1:] - self.f[:, :-1]) / (self.s[:, 1:] - self.s[:, :-1])[..., None]
        self.length = np.array([p.length for p in paths])

    def interpolate(self, path: np.ndarray, s: np.ndarray) -> np.ndarray:
        """Poses (n, 3) of path indices `path` (n,) at arc lengths `s` (n,), as `VertexPath.interpolate`."""
        q = np.clip(s, 1e-5, self.length[path])
        sp = self.s[path]
        j = np.count_nonzero(sp <= q[:, None], axis=1) - 1
        rows = np.arange(len(q))
        sj = sp[rows, j]
        at_vertex = (j == self.last[path]) | (sj == q)
        jj = np.minimum(j, self.slope.shape[1] - 1)
        lin = self.slope[path, jj] * (q - sj)[:, None] + self.f[path, j]
        out = np.where(at_vertex[:, None], self.f[path, j], lin)
        out[:, 2] = _normalize_angle(out[:, 2])
        return out


@dataclass
class _SceneRollout:
    """One scene's share of a batched rollout: its paths, targets and leader candidates."""

    paths: list[VertexPath]
    """Centerline first, then its lateral offsets."""
    path_of: np.ndarray
    """int (P,): path index of each proposal."""
    target: np.ndarray
    """float64 (P,): IDM target speeds, m/s."""
    s0: np.ndarray
    """float64 (paths,): the ego's projection onto each path, m."""
    hits: np.ndarray
    """bool (paths, T, M): candidate m meets the path's corridor at step t (objects, then red lights)."""
    prog: np.ndarray
    """float64 (paths, T, M): arc length of candidate m on the path at step t."""
    corners: np.ndarray
    """float64 (T, M_obj, 4, 2): the object candidates' forecast boxes."""
    centres: np.ndarray
    """float64 (T, M_obj, 2): their centres."""
    radius: np.ndarray
    """float64 (M_obj,): their circumradii."""
    lead_speed: np.ndarray
    """float64 (M_obj,): |v| at t = 0 (0 for static objects)."""
    lead_heading: np.ndarray
    """float64 (M_obj,): box heading at t = 0."""
    red_geoms: list[object]
    """The red-light candidates' shapely polygons (columns M_obj .. M - 1)."""


def _prepare_batch(
    scenes: Sequence[ScoringScene],
    scene_maps: Sequence[SceneMap],
    forecasts: Sequence[NavsimForecast],
    cfg: PDMClosedConfig,
    vehicle: VehicleParameters,
    dt: float,
) -> list[_SceneRollout]:
    """The per-scene part of the rollout for every scene: paths, corridors and which candidates can lead.

    Each scene's values are the ones a scene-at-a-time preparation computes (`tests/eval/
    old_navsim_rollouts.py` keeps that one), but the shapely and projection calls run once for the batch:
    one buffer for every path's corridor, one projection of every path's object centres, and the corridor
    tests `classify_boxes` leaves undecided in one elementwise call.
    """
    steps = cfg.num_poses
    frames = np.arange(0, steps + 1, FORECAST_HOLD_STEPS)  # held frames: odd steps repeat them
    fr = np.array(cfg.speed_limit_fractions)
    # Every scene's paths, their starts (the ego's projection) and leader-search substrings, each in one
    # batched call (the per-path code's bits: `tests/eval/test_path_batches.py`).
    scene_paths = vertex_paths_batch([scene.centerline for scene in scenes], cfg.lateral_offsets)
    flat_paths = [path for paths in scene_paths for path in paths]
    egos = [scene.ego_state[None, :2] for scene, paths in zip(scenes, scene_paths) for _ in paths]
    s0_flat = np.array([s[0] for s, _ in project_and_distance_many([p.line for p in flat_paths], egos)])
    targets, starts, horizons = [], [], []
    g = 0
    for scene, scene_map, paths in zip(scenes, scene_maps, scene_paths):
        lane = navsim_starting_lane(scene, scene_map, vehicle)
        limit = cfg.fallback_speed_limit if lane is None or np.isnan(lane.speed_limit) else lane.speed_limit
        target = np.tile(fr * limit, len(paths))
        horizon = float(np.max(target)) * steps * dt
        targets.append(target)
        starts.append(s0_flat[g : g + len(paths)])
        horizons += [horizon] * len(paths)
        g += len(paths)
    substrings = substrings_batch(flat_paths, s0_flat, s0_flat + np.array(horizons))
    corridors = shapely.buffer(
        np.array([shapely.linestrings(pts) for pts in substrings], dtype=object),
        vehicle.half_width,
        cap_style="square",
    )
    shapely.prepare(corridors)
    # Path g of the batch belongs to scene scene_of_path[g]; its object centres are the held frames'.
    poff = np.concatenate([[0], np.cumsum([len(p) for p in scene_paths])])
    centres = [f.observation.centers[frames] for f in forecasts]  # (F, N, 2) per scene
    flat_lines = [path.line for paths in scene_paths for path in paths]
    flat_points = [centres[i].reshape(-1, 2) for i, paths in enumerate(scene_paths) for _ in paths]
    proj_dist = project_and_distance_many(flat_lines, flat_points)
    # Every (path, box near it) pair is settled by `classify_boxes` where certain; the rest get one
    # polygon per box and one elementwise shapely test.
    near, pair_path, pair_corners = [], [], []
    for i, f in enumerate(forecasts):
        obs = f.observation
        shape = centres[i].shape[:2]
        reach = vehicle.half_width * np.sqrt(2) + obs.radius[frames]
        mine = [proj_dist[g][1].reshape(shape) <= reach for g in range(poff[i], poff[i + 1])]
        near.append(mine)
        held = obs.corners[frames]
        for k, m in enumerate(mine):
            pair_path.append(np.full(np.count_nonzero(m), poff[i] + k))
            pair_corners.append(held[m])
    on_pairs = np.zeros(0, dtype=bool)
    if pair_path:
        pp, pc = np.concatenate(pair_path), np.concatenate(pair_corners)
        verdict = classify_boxes(substrings, vehicle.half_width, pp, pc)
        on_pairs = verdict == HIT
        todo = np.flatnonzero(verdict == UNDECIDED)
        if len(todo):
            on_pairs[todo] = shapely.intersects(corridors[pp[todo]], shapely.polygons(pc[todo]))
    parts = []
    pair_at = 0
    for i, f in enumerate(forecasts):
        obs = f.observation
        paths, s0 = scene_paths[i], starts[i]
        n_p = len(paths)
        n_obj, n_red = obs.corners.shape[1], len(obs.red_geoms)
        hits = np.zeros((n_p, steps + 1, n_obj + n_red), dtype=bool)
        prog = np.zeros((n_p, steps + 1, n_obj + n_red))
        for k, path in enumerate(paths):
            g = poff[i] + k
            if n_obj:
                m = near[i][k]
                on = np.zeros(m.shape, dtype=bool)
                cnt = np.count_nonzero(m)
                on[m] = on_pairs[pair_at : pair_at + cnt]
                pair_at += cnt
                hits[k, :, :n_obj] = np.repeat(on, FORECAST_HOLD_STEPS, axis=0)[: steps + 1]
                prog_k = proj_dist[g][0].reshape(m.shape)
                prog[k, :, :n_obj] = np.repeat(prog_k, FORECAST_HOLD_STEPS, axis=0)[: steps + 1]
            for r, geom in enumerate(obs.red_geoms):
                if f.red_in_leader_search[r] and shapely.intersects(corridors[g], geom):
                    hits[k, :, n_obj + r] = True
                    cen = shapely.get_coordinates(shapely.centroid(geom))[0]
                    prog[k, :, n_obj + r] = path.line.project(cen)
        used = np.flatnonzero(hits.any(axis=(0, 1)))
        used_obj = used[used < n_obj]
        parts.append(
            _SceneRollout(
                paths=paths,
                path_of=np.repeat(np.arange(n_p), len(fr)),
                target=targets[i],
                s0=s0,
                hits=hits[:, :, used],
                prog=prog[:, :, used],
                corners=obs.corners[:, used_obj],
                centres=obs.centers[:, used_obj],
                radius=obs.radius[0, used_obj],
                lead_speed=f.agent_speed[used_obj],
                lead_heading=f.agent_heading[used_obj],
                red_geoms=[obs.red_geoms[r] for r in used[used >= n_obj] - n_obj],
            )
        )
    return parts


def navsim_idm_rollouts_batch(
    scenes: Sequence[ScoringScene],
    scene_maps: Sequence[SceneMap],
    forecasts: Sequence[NavsimForecast],
    cfg: PDMClosedConfig,
    vehicle: VehicleParameters,
    dt: float,
) -> list[np.ndarray]:
    """Per scene, global rear-axle poses (paths * fractions, num_poses + 1, 3) of NAVSIM's IDM proposals,
    ordered [centerline, offsets...] x speed fractions, pose 0 the ego's projection onto each path."""
    if not scenes:
        return []
    parts = _prepare_batch(scenes, scene_maps, forecasts, cfg, vehicle, dt)
    steps = cfg.num_poses
    # Global proposal, path and column layout: scene i owns proposals off[i]:off[i+1], paths
    # poff[i]:poff[i+1], and its candidate columns are padded to m_max (padding never hits).
    counts = np.array([len(p.path_of) for p in parts])
    off = np.concatenate([[0], np.cumsum(counts)])
    poff = np.concatenate([[0], np.cumsum([len(p.paths) for p in parts])])
    n = int(off[-1])
    scene_of = np.repeat(np.arange(len(parts)), counts)
    gpath = np.concatenate([p.path_of + poff[i] for i, p in enumerate(parts)])
    bank = _PathBank([path for p in parts for path in p.paths])
    m_max = max(1, max(p.hits.shape[2] for p in parts))
    o_max = max(1, max(p.corners.shape[1] for p in parts))
    hits = np.zeros((n, steps + 1, m_max), dtype=bool)
    prog = np.zeros((n, steps + 1, m_max))
    n_obj = np.array([p.corners.shape[1] for p in parts])
    corners = np.zeros((len(parts), steps + 1, o_max, 4, 2))
    centres = np.zeros((len(parts), steps + 1, o_max, 2))
    radius = np.zeros((len(parts), o_max))
    lead_speed = np.zeros((len(parts), o_max))
    lead_heading = np.zeros((len(parts), o_max))
    for i, p in enumerate(parts):
        m, o = p.hits.shape[2], p.corners.shape[1]
        hits[off[i] : off[i + 1], :, :m] = p.hits[p.path_of]
        prog[off[i] : off[i + 1], :, :m] = p.prog[p.path_of]
        corners[i, :, :o], centres[i, :, :o] = p.corners[: steps + 1], p.centres[: steps + 1]
        radius[i, :o] = p.radius
        lead_speed[i, :o], lead_heading[i, :o] = p.lead_speed, p.lead_heading
    target = np.concatenate([p.target for p in parts])
    length = bank.length[gpath]
    ego_r = float(np.hypot(vehicle.half_length, vehicle.half_width))

    s = np.zeros((n, steps + 1))
    v = np.zeros((n, steps + 1))
    poses = np.zeros((n, steps + 1, 3))
    s[:, 0] = np.concatenate([p.s0[p.path_of] for p in parts])
    v[:, 0] = np.repeat([sc.ego_state[3] for sc in scenes], counts)
    poses[:, 0] = bank.interpolate(gpath, s[:, 0])
    lead = np.zeros((n, 3))  # progress, velocity, rear length; zero-initialised as NAVSIM's array
    sqrt_ab = 2.0 * np.sqrt(cfg.accel_max * cfg.decel_max)
    for t in range(1, steps + 1):
        if t % LEADER_UPDATE_STEPS == 0:
            lead = _leaders(
                t,
                s[:, t - 1],
                poses[:, t - 1],
                hits[:, t],
                prog[:, t],
                length,
                scene_of,
                n_obj,
                parts,
                corners,
                centres,
                radius,
                lead_speed,
                lead_heading,
                vehicle,
                ego_r,
            )
        v_prev = v[:, t - 1]
        s_star = cfg.min_gap + v_prev * cfg.headway_time + v_prev * (v_prev - lead[:, 1]) / sqrt_ab
        s_alpha = np.maximum(lead[:, 0] - s[:, t - 1] - lead[:, 2], cfg.min_gap)
        acc = cfg.accel_max * (1 - (v_prev / target) ** cfg.idm_exponent - (s_star / s_alpha) ** 2)
        acc = np.clip(acc, -cfg.decel_max, cfg.accel_max)
        s[:, t] = s[:, t - 1] + dt * v_prev
        v[:, t] = v_prev + dt * acc
        if (t + 1) % LEADER_UPDATE_STEPS == 0:  # the next step's leader search starts from these poses
            poses[:, t] = bank.interpolate(gpath, s[:, t])
    # Every other step's poses in one call (interpolation is elementwise: the same poses).
    rest = np.array([t for t in range(1, steps + 1) if (t + 1) % LEADER_UPDATE_STEPS != 0])
    if len(rest):
        flat = bank.interpolate(np.repeat(gpath, len(rest)), s[:, rest].reshape(-1))
        poses[:, rest] = flat.reshape(n, len(rest), 3)
    return [poses[off[i] : off[i + 1]] for i in range(len(parts))]


def _leaders(
    t: int,
    s_prev: np.ndarray,
    pose_prev: np.ndarray,
    hits_t: np.ndarray,
    prog_t: np.ndarray,
    length: np.ndarray,
    scene_of: np.ndarray,
    n_obj: np.ndarray,
    parts: Sequence[_SceneRollout],
    corners: np.ndarray,
    centres: np.ndarray,
    radius: np.ndarray,
    lead_speed: np.ndarray,
    lead_heading: np.ndarray,
    vehicle: VehicleParameters,
    ego_r: float,
) -> np.ndarray:
    """The leading agent (n, 3: progress, velocity, rear length) of every proposal at step t."""
    n = len(s_prev)
    lead = np.zeros((n, 3))
    ahead = hits_t & (prog_t > s_prev[:, None])  # (n, M)
    free = ~ahead.any(axis=1)
    lead[free, 0] = length[free]
    lead[free, 2] = vehicle.half_length
    busy = np.flatnonzero(~free)
    if not len(busy):
        return lead
    sc = scene_of[busy]
    m_max = ahead.shape[1]
    is_obj = np.arange(m_max)[None] < n_obj[sc][:, None]  # (B, M)
    o_max = corners.shape[2]
    dist = np.full((len(busy), m_max), np.inf)
    obj_ahead = ahead[busy] & is_obj
    if obj_ahead.any():
        # Bounds from the box centres: prune the objects that cannot be the nearest.
        ego_c = ego_centers(pose_prev[busy], vehicle)  # (B, 2)
        cd = np.full((len(busy), m_max), np.inf)  # object columns come first: o_max <= m_max
        cd[:, :o_max] = np.hypot(*np.moveaxis(centres[sc, t] - ego_c[:, None], -1, 0))
        ub = np.where(obj_ahead, cd, np.inf)
        lb = np.full((len(busy), m_max), np.inf)
        lb[:, :o_max] = cd[:, :o_max] - ego_r - radius[sc]
        cand = obj_ahead & (lb - _BOUND_SLACK <= ub.min(axis=1, keepdims=True) + _BOUND_SLACK)
        bi, mi = np.nonzero(cand)
        ego_box = ego_corners(pose_prev[busy[bi]], vehicle)  # (K, 4, 2)
        dist[bi, mi] = rectangle_distance_pairs(ego_box, corners[sc[bi], t, mi])
    red = ahead[busy] & ~is_obj
    if red.any():
        for b, m in zip(*np.nonzero(red)):
            geom = parts[sc[b]].red_geoms[m - n_obj[sc[b]]]
            dist[b, m] = shapely.distance(shapely.polygons(ego_corners(pose_prev[busy[b]], vehicle)), geom)
    j = np.argmin(dist, axis=1)
    rows = np.arange(len(busy))
    lead[busy, 0] = s_prev[busy] + dist[rows, j]
    obj = j < n_obj[sc]
    jo = np.minimum(j, o_max - 1)
    rel = _normalize_angle(lead_heading[sc, jo] - pose_prev[busy, 2])
    lead[busy, 1] = np.where(obj, lead_speed[sc, jo] * np.cos(rel), 0.0)
    return lead
