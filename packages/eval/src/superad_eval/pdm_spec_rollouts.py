"""Spec-mode PDM-Closed IDM rollouts for many scenes at once (`EvalMode.SPEC`; see `pdm_closed`).

One scene at a time the rollout was Python overhead: per path a few shapely calls for the leader
candidates, per step a handful of small numpy calls. Here the shapely work of every path of every scene
runs as one elementwise call per kind (corridor buffers, box polygons, corridor tests, arc-length
projections) after numpy settles most (path, box) pairs from the box centres' distances to the path (the
answer is still shapely's for every pair), and one IDM loop steps every proposal of the batch. Each element
is computed by the same formula as the per-scene code (`tests/eval/old_spec_rollouts.py` keeps it, and
`tests/eval/test_spec_rollouts_batched.py` checks the poses bit for bit):

- the candidate columns of each scene are padded to one count with "never ahead" (inf) columns after
  the scene's own, so every argmin picks the same column, value and speed as before;
- the heading at a projected arc length is `Polyline.interpolate`'s segment heading, its segment index
  #(s <= q) - 1 counted on the padded arc lengths exactly as `searchsorted(side="right")` does.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
import shapely

from superad_eval.config import PDMClosedConfig, ScorerConfig
from superad_eval.corridor import (
    HIT,
    MISS,
    UNDECIDED,
    beyond_reach,
    classify_boxes,
    classify_by_centre_distance,
)
from superad_eval.geos_linear import line_locate_points
from superad_eval.observation import ScoringObservation, stacked_rows
from superad_eval.polyline import Polyline, offset_polylines_batch, project_and_distance_many
from superad_eval.scene_map import SceneMap
from superad_eval.types import LANE_LAYERS, ScoringScene


def starting_speed_limit(scene: ScoringScene, scene_map: SceneMap, fallback: float) -> float:
    """Speed limit (m/s) of the on-route lane holding the ego rear axle with the least heading error.

    Falls back to any lane holding the rear axle, then to `fallback` when none has a limit.
    """
    return starting_speed_limits([scene], [scene_map], fallback)[0]


def starting_speed_limits(
    scenes: Sequence[ScoringScene], scene_maps: Sequence[SceneMap], fallback: float
) -> list[float]:
    """`[starting_speed_limit(scene, scene_map, fallback) for ...]`: the same lanes, keys and limits, with
    the rear-axle containment test of every (scene, lane with a limit) pair in one shapely call."""
    pairs = [
        (i, p)
        for i, scene in enumerate(scenes)
        for p in scene.map_polygons
        if p.layer in LANE_LAYERS and not np.isnan(p.speed_limit)
    ]
    rear = shapely.points(np.array([scene.ego_state[:2] for scene in scenes]).reshape(-1, 2))
    geoms = np.array([scene_maps[i].polygon_of(p.id) for i, p in pairs], dtype=object)
    inside = shapely.contains(geoms, rear[[i for i, _ in pairs]]) if pairs else np.zeros(0, dtype=bool)
    hits = [(i, p) for (i, p), hit in zip(pairs, inside) if hit]
    # The lane heading at the rear axle's projection, for every hit lane with a centerline at once (the
    # bits of `Polyline(c).interpolate(Polyline(c).project(xy))[2]`, `tests/eval/test_path_batches.py`).
    with_line = [k for k, (_, p) in enumerate(hits) if p.centerline is not None]
    lane_h = np.full(len(hits), np.nan)
    if with_line:
        lines = [ls[0] for ls in offset_polylines_batch([hits[k][1].centerline for k in with_line], (0.0,))]
        rear_xy = [scenes[hits[k][0]].ego_state[None, :2] for k in with_line]
        s_rear = np.array([s[0] for s, _ in project_and_distance_many(lines, rear_xy)])
        lane_h[with_line] = _segment_headings(lines, np.arange(len(lines)), s_rear)
    best: list[tuple[float, float] | None] = [None] * len(scenes)
    routes = [set(scene.route_lane_ids) for scene in scenes]
    for (i, p), lh in zip(hits, lane_h):
        err = np.pi
        if p.centerline is not None:
            err = abs(float(np.angle(np.exp(1j * (scenes[i].ego_state[2] - lh)))))
        key = (0.0 if p.id in routes[i] else 1.0) * 10 + err
        if best[i] is None or key < best[i][0]:
            best[i] = (key, p.speed_limit)
    return [b[1] if b is not None else fallback for b in best]


def _segment_headings(paths: Sequence[Polyline], path_of: np.ndarray, s: np.ndarray) -> np.ndarray:
    """`paths[path_of[m]].interpolate(s[m])[2]` for every m: the heading of the segment holding arc length
    s (clipped to the path), (M,)."""
    k = max(len(p.s) for p in paths)
    arc = np.full((len(paths), k), np.inf)
    heading = np.zeros((len(paths), k - 1))
    for g, p in enumerate(paths):
        arc[g, : len(p.s)] = p.s
        heading[g, : len(p.seg_heading)] = p.seg_heading
    length = np.array([p.length for p in paths])[path_of]
    n_seg = np.array([len(p.seg_len) for p in paths])[path_of]
    q = np.clip(s, 0.0, length)
    i = np.clip(np.count_nonzero(arc[path_of] <= q[:, None], axis=1) - 1, 0, n_seg - 1)
    return heading[path_of, i]


def _gather(per_scene: Sequence[np.ndarray], sc: np.ndarray, pt: np.ndarray, pn: np.ndarray) -> np.ndarray:
    """`per_scene[sc[m]][pt[m], pn[m]]` for every m (sc sorted), (M, ...)."""
    rows = stacked_rows(per_scene)
    if rows is not None:  # the scenes' arrays are rows of one buffer (`constant_velocity_observations`)
        return rows[sc, pt, pn]
    out = np.empty((len(sc),) + per_scene[0].shape[2:])
    bounds = np.searchsorted(sc, np.arange(len(per_scene) + 1))
    for i in np.flatnonzero(np.diff(bounds)):
        sel = slice(bounds[i], bounds[i + 1])
        out[sel] = per_scene[i][pt[sel], pn[sel]]
    return out


def _centre_bounds(obs: ScoringObservation) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Per object, the lower and upper corners (N, 2) of the box holding its centres in every present
    frame (NaN where a centre is not finite) and its largest corner radius (N,)."""
    present = obs.present[..., None]
    lo = np.where(present, obs.centers, np.inf).min(axis=0)
    hi = np.where(present, obs.centers, -np.inf).max(axis=0)
    radius = np.where(obs.present, obs.radius, 0.0).max(axis=0, initial=0.0)
    return lo, hi, radius


def lead_candidates_batch(
    scene_paths: Sequence[Sequence[Polyline]], observations: Sequence[ScoringObservation], half_width: float
) -> list[tuple[np.ndarray, np.ndarray]]:
    """Per path (scene by scene, paths in order), the arc length (T, N + R) at which every object, then
    every red light, starts on the path corridor (the path buffered by `half_width`; inf when it does not
    touch it) and its speed along the path (red lights 0)."""
    paths = [p for ps in scene_paths for p in ps]
    scene_of = np.repeat(np.arange(len(scene_paths)), [len(ps) for ps in scene_paths])
    line_points = [p.points for p in paths]
    lines = np.array([shapely.linestrings(pts) for pts in line_points], dtype=object)
    corridors = shapely.buffer(lines, half_width)
    shapely.prepare(corridors)
    # Every (path, present box) pair, scene by scene: path g, frame, object; objects whose centres stay
    # in a box too far from the path's bounding box for any of their frames to reach the corridor
    # (`beyond_reach`: those pairs are MISS for certain) are left out.
    pg, pt, pn, path_centres, path_radius = [], [], [], [], []
    path_lo = np.array([p.points.min(axis=0) for p in paths]).reshape(-1, 2)
    path_hi = np.array([p.points.max(axis=0) for p in paths]).reshape(-1, 2)
    g0 = 0
    for obs, ps in zip(observations, scene_paths):
        gs = np.arange(g0, g0 + len(ps))
        g0 += len(ps)
        if not obs.present.any():
            continue
        lo, hi, radius = _centre_bounds(obs)
        far = beyond_reach(path_lo[gs, None], path_hi[gs, None], lo, hi, radius, half_width, False)  # (G, N)
        gi, ti, ni = np.nonzero(obs.present[None] & ~far[:, None, :])
        counts = np.bincount(gi, minlength=len(gs))
        pg.append(gs[gi])
        pt.append(ti)
        pn.append(ni)
        cuts = np.cumsum(counts)[:-1]
        path_centres += zip(gs, np.split(obs.centers[ti, ni], cuts))
        path_radius.append(obs.radius[ti, ni])
    out_start = [np.full(observations[scene_of[g]].present.shape, np.inf) for g in range(len(paths))]
    out_speed = [np.zeros(observations[scene_of[g]].present.shape) for g in range(len(paths))]
    n_pairs = sum(len(a) for a in pg)
    if n_pairs:
        pg, pt, pn = np.concatenate(pg), np.concatenate(pt), np.concatenate(pn)
        sc = scene_of[pg]
        # First pass on the box centres' distances to each path (numpy, every pair at once): most pairs
        # are certain from them (`classify_by_centre_distance`), the rest go to `classify_boxes`, and what
        # that leaves to one shapely polygon per (scene, frame, object), shared by the paths as the
        # per-scene code shared them, and one elementwise corridor test.
        tested = [(g, c) for g, c in path_centres if len(c)]
        dists = project_and_distance_many([paths[g] for g, _ in tested], [c for _, c in tested])
        dist = np.concatenate([d for _, d in dists])
        radius = np.concatenate(path_radius)
        verdict = classify_by_centre_distance(dist, radius, half_width, square_caps=False)
        keep = np.flatnonzero(verdict != MISS)
        verdict = verdict[keep]
        # Corners and centres are gathered only for the pairs that need them: the undecided ones for the
        # box tests, the pairs on the corridor for the arc lengths.
        near = np.flatnonzero(verdict == UNDECIDED)
        if len(near):
            kn = keep[near]
            near_corners = _gather([o.corners for o in observations], sc[kn], pt[kn], pn[kn])
            verdict[near] = classify_boxes(line_points, half_width, pg[kn], near_corners)
        on = verdict == HIT
        todo = np.flatnonzero(verdict == UNDECIDED)  # a subset of near
        if len(todo):
            kt = keep[todo]
            base = np.concatenate([[0], np.cumsum([o.present.size for o in observations])])
            width = np.array([o.present.shape[1] for o in observations])
            box_key = base[sc[kt]] + pt[kt] * width[sc[kt]] + pn[kt]
            _, first, inverse = np.unique(box_key, return_index=True, return_inverse=True)
            polys = shapely.polygons(near_corners[np.searchsorted(near, todo[first])])
            on[todo] = shapely.intersects(corridors[pg[kt]], polys[inverse.reshape(-1)])
        sel = keep[on]
        pg, pt, pn, sc = pg[sel], pt[sel], pn[sel], sc[sel]
        if len(pg):
            centres = _gather([o.centers for o in observations], sc, pt, pn)
            corners = _gather([o.corners for o in observations], sc, pt, pn)
            # Arc length of the box centre, minus the box's reach backwards along the local path
            # direction: where the box starts on the path (exact on straight path pieces).
            s_center = line_locate_points(line_points, pg, centres)  # GEOS's floats, no point objects
            h = _segment_headings(paths, pg, s_center)
            cos_h, sin_h = np.cos(h), np.sin(h)
            tangent = np.stack([cos_h, sin_h], axis=-1)
            rel = corners - centres[:, None]
            first = s_center + np.einsum("mkd,md->mk", rel, tangent).min(axis=-1)
            vel = _gather([o.velocities for o in observations], sc, pt, pn)
            speed = vel[:, 0] * cos_h + vel[:, 1] * sin_h
            bounds = np.searchsorted(pg, np.arange(len(paths) + 1))  # pairs are ordered by path
            for g in np.flatnonzero(np.diff(bounds)):
                sel = slice(bounds[g], bounds[g + 1])
                out_start[g][pt[sel], pn[sel]] = first[sel]
                out_speed[g][pt[sel], pn[sel]] = speed[sel]
    result = []
    for g in range(len(paths)):
        obs = observations[scene_of[g]]
        t, r = obs.present.shape[0], len(obs.red_geoms)
        red_start = np.full((t, r), np.inf)
        for k, geom in enumerate(obs.red_geoms):
            if shapely.intersects(corridors[g], geom):
                ring = shapely.points(shapely.get_coordinates(geom))
                red_start[obs.red_active[:, k], k] = shapely.line_locate_point(lines[g], ring).min()
        result.append(
            (
                np.concatenate([out_start[g], red_start], axis=1),
                np.concatenate([out_speed[g], np.zeros((t, r))], axis=1),
            )
        )
    return result


def idm_rollouts_batch(
    scenes: Sequence[ScoringScene],
    scene_maps: Sequence[SceneMap],
    observations: Sequence[ScoringObservation],
    cfg: PDMClosedConfig,
    scorer_cfg: ScorerConfig,
) -> list[np.ndarray]:
    """Per scene, global rear-axle poses (paths * fractions, num_poses + 1, 3) of the spec IDM proposals,
    ordered [centerline, offsets...] x speed fractions (`pdm_closed.idm_rollouts` of each scene)."""
    if not scenes:
        return []
    dt = scorer_cfg.simulator.dt
    veh = scorer_cfg.vehicle
    steps = cfg.num_poses
    fr = np.array(cfg.speed_limit_fractions)
    n_f = len(fr)
    # Every scene's paths in one batched call, and the ego's projection onto each in another (the per-path
    # code's bits: `tests/eval/test_path_batches.py`).
    scene_paths = offset_polylines_batch([scene.centerline for scene in scenes], (0.0, *cfg.lateral_offsets))
    egos = [scene.ego_state[None, :2] for scene, paths in zip(scenes, scene_paths) for _ in paths]
    flat_paths = [path for paths in scene_paths for path in paths]
    s_flat = np.array([s[0] for s, _ in project_and_distance_many(flat_paths, egos)])
    limits = starting_speed_limits(scenes, scene_maps, cfg.fallback_speed_limit)
    targets = [np.tile(fr * limit, len(paths)) for limit, paths in zip(limits, scene_paths)]
    leads = lead_candidates_batch(scene_paths, observations, veh.half_width)
    # Per scene (paths, T, M + 1) with a sentinel column "nothing ahead"; only objects that touch some
    # corridor at some time can lead (dropping the rest changes no argmin).
    per_s, per_v, g = [], [], 0
    for i, paths in enumerate(scene_paths):
        t_obs = observations[i].present.shape[0]
        mine = leads[g : g + len(paths)]
        g += len(paths)
        lead_s = np.stack([np.concatenate([ls, np.full((t_obs, 1), np.inf)], axis=1) for ls, _ in mine])
        lead_v = np.stack([np.concatenate([lv, np.zeros((t_obs, 1))], axis=1) for _, lv in mine])
        used = np.isfinite(lead_s).any(axis=(0, 1))
        used[-1] = True
        per_s.append(lead_s[:, :, used])
        per_v.append(lead_v[:, :, used])
    counts = np.array([len(ps) * n_f for ps in scene_paths])
    g_off = np.concatenate([[0], np.cumsum([len(ps) for ps in scene_paths])])
    off = np.concatenate([[0], np.cumsum(counts)])
    n = int(off[-1])
    m_max = max(ls.shape[2] for ls in per_s)
    t_max = max(ls.shape[1] for ls in per_s)
    # (T_max, proposals, M_max), frame-major so a step reads one contiguous slice: padding columns never
    # lead (inf); frames past a scene's last repeat it.
    cand_s_all = np.full((t_max, n, m_max), np.inf)
    cand_v_all = np.zeros((t_max, n, m_max))
    t_last = np.zeros(n, dtype=np.int64)
    s = np.empty(n)
    length = np.empty(n)
    for i, paths in enumerate(scene_paths):
        path_of = np.repeat(np.arange(len(paths)), n_f)
        ls, lv = per_s[i], per_v[i]
        rows = slice(off[i], off[i + 1])
        cand_s_all[: ls.shape[1], rows, : ls.shape[2]] = ls[path_of].swapaxes(0, 1)
        cand_v_all[: lv.shape[1], rows, : lv.shape[2]] = lv[path_of].swapaxes(0, 1)
        t_last[rows] = ls.shape[1] - 1
        length[rows] = np.array([p.length for p in paths])[path_of]
        s[rows] = s_flat[g_off[i] : g_off[i] + len(paths)][path_of]
    target = np.concatenate(targets)
    v = np.repeat([max(0.0, float(sc.ego_state[3])) for sc in scenes], counts)
    rows_all = np.arange(n)
    t_first_last = int(t_last.min())
    prog = np.zeros((n, steps + 1))
    prog[:, 0] = s
    sqrt_ab = 2.0 * np.sqrt(cfg.accel_max * cfg.decel_max)
    for i in range(steps):
        if i <= t_first_last:  # every proposal reads frame i
            cand_s, cand_v = cand_s_all[i], cand_v_all[i]  # (proposals, M + 1)
        else:
            fi = np.minimum(i, t_last)
            cand_s, cand_v = cand_s_all[fi, rows_all], cand_v_all[fi, rows_all]
        gap = np.where(cand_s > s[:, None], cand_s - (s[:, None] + veh.front_length), np.inf)
        j = np.argmin(gap, axis=1)
        g_, vl = gap[rows_all, j], cand_v[rows_all, j]
        # The path end acts as a standstill obstacle so the ego never runs off the centerline.
        end_gap = length - (s + veh.front_length)
        use_end = end_gap < g_
        g_ = np.where(use_end, end_gap, g_)
        vl = np.where(use_end, 0.0, vl)
        free = 1.0 - (v / np.maximum(target, 1e-6)) ** cfg.idm_exponent
        s_star = cfg.min_gap + v * cfg.headway_time + v * (v - vl) / sqrt_ab
        inter = np.where(np.isfinite(g_), (s_star / np.maximum(g_, cfg.min_gap)) ** 2, 0.0)
        acc = np.clip(cfg.accel_max * (free - inter), -cfg.decel_max, cfg.accel_max)
        v_new = np.maximum(0.0, v + acc * dt)
        s = np.minimum(s + 0.5 * (v + v_new) * dt, length)
        v = v_new
        prog[:, i + 1] = s
    gpath = np.concatenate(
        [g_off[i] + np.repeat(np.arange(len(ps)), n_f) for i, ps in enumerate(scene_paths)]
    )
    poses = _interpolate_paths(flat_paths, gpath, prog)
    poses[:, 0] = np.repeat(
        [sc.ego_state[:3] for sc in scenes], counts, axis=0
    )  # the ego pose, not its projection
    poses[..., 2] = np.unwrap(poses[..., 2], axis=1)
    return [poses[off[i] : off[i + 1]] for i in range(len(scenes))]


def _interpolate_paths(paths: Sequence[Polyline], path_of: np.ndarray, s: np.ndarray) -> np.ndarray:
    """`paths[path_of[m]].interpolate(s[m])` for every row m: poses (M, T, 3) at arc lengths s (M, T), in
    one set of numpy calls on the paths padded to one vertex count (the segment index #(s <= q) - 1, as
    `searchsorted(side="right")` counts it, then `Polyline.interpolate`'s clips and formula)."""
    k = max(len(p.s) for p in paths)
    arc = np.full((len(paths), k), np.inf)
    pts = np.zeros((len(paths), k, 2))
    seg_len = np.ones((len(paths), k - 1))
    heading = np.zeros((len(paths), k - 1))
    for g, p in enumerate(paths):
        arc[g, : len(p.s)], pts[g, : len(p.s)] = p.s, p.points
        seg_len[g, : len(p.seg_len)], heading[g, : len(p.seg_len)] = p.seg_len, p.seg_heading
    length = np.array([p.length for p in paths])[path_of]
    n_seg = np.array([len(p.seg_len) for p in paths])[path_of]
    q = np.clip(s, 0.0, length[:, None])
    i = np.count_nonzero(arc[path_of][:, None, :] <= q[..., None], axis=2) - 1
    i = np.clip(i, 0, (n_seg - 1)[:, None])
    g = path_of[:, None]
    frac = (q - arc[g, i]) / seg_len[g, i]
    xy = pts[g, i] + frac[..., None] * (pts[g, i + 1] - pts[g, i])
    return np.concatenate([xy, heading[g, i][..., None]], axis=-1)
