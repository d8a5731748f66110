"""The vectorised scorer against a literal, loop-by-loop restatement of spec §4-§5 written with shapely.

The reference below walks time steps and objects exactly as the spec's pseudocode does (no candidate
pruning, no separating axes, no batching); on busy random scenes every sub-metric must agree.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
import shapely

from superad_eval.config import Protocol, ScorerConfig
from superad_eval.handbuilt import demo_scenes
from superad_eval.interpolation import reference_from_trajectory
from superad_eval.observation import log_replay_observation
from superad_eval.scene_map import SceneMap
from superad_eval.scorer import proposal_metrics
from superad_eval.simulation import simulate
from superad_eval.types import Trajectory

CFG = ScorerConfig()
HL, HW, D = 2.588, 1.1485, 1.461


def _ego_poly(x: float, y: float, h: float) -> tuple[shapely.Polygon, list[tuple[float, float]]]:
    cx, cy = x + D * math.cos(h), y + D * math.sin(h)
    c, s = math.cos(h), math.sin(h)
    pts = [
        (cx + c * lo - s * la, cy + s * lo + c * la)
        for lo, la in ((HL, HW), (-HL, HW), (-HL, -HW), (HL, -HW))
    ]
    return shapely.Polygon(pts), pts


def _angle(h: float, origin: tuple[float, float], target: tuple[float, float]) -> float:
    dx, dy = target[0] - origin[0], target[1] - origin[1]
    return math.acos(max(-1.0, min(1.0, (math.cos(h) * dx + math.sin(h) * dy) / math.hypot(dx, dy))))


def literal_metrics(scene, states: np.ndarray) -> dict[str, float]:
    smap = SceneMap(scene)
    obs = log_replay_observation(scene, smap, CFG.vehicle)
    polys = {i: shapely.polygons(smap.geoms[k].exterior.coords) for k, i in enumerate(smap.ids)}
    layer = dict(zip(smap.ids, smap.layers))
    route = set(scene.route_lane_ids)
    lanes = [i for i in smap.ids if layer[i] in (1, 2)]
    drivable = [i for i in smap.ids if layer[i] in (0, 3, 4)]
    isecs = [i for i in smap.ids if layer[i] == 3]
    line = shapely.LineString(scene.centerline)
    t_n = states.shape[0]
    ml, nd, onc, cisec, risec, centers, egos = [], [], [], [], [], [], []
    for t in range(t_n):
        x, y, h = states[t, :3]
        poly, corners = _ego_poly(x, y, h)
        center = (x + D * math.cos(h), y + D * math.sin(h))
        inside = {i: sum(shapely.contains_xy(polys[i], *c) for c in corners) for i in lanes}
        ml.append(sum(v > 0 for v in inside.values()) > 1 and not any(v == 4 for v in inside.values()))
        nd.append(any(not any(shapely.contains_xy(polys[i], *c) for i in drivable) for c in corners))
        onc.append(not any(shapely.contains_xy(polys[i], *center) for i in lanes if i in route))
        cisec.append(any(shapely.contains_xy(polys[i], *center) for i in isecs))
        risec.append(any(shapely.contains_xy(polys[i], x, y) for i in isecs))
        centers.append(center)
        egos.append((poly, corners))
    obj_poly = [
        [shapely.Polygon(obs.corners[t, n]) for n in range(len(obs.ids))] for t in range(obs.corners.shape[0])
    ]
    speed = np.hypot(states[:, 3], states[:, 4])
    # NC
    nc, ignored = 1.0, set()
    for t in range(t_n):
        poly, corners = egos[t]
        for n in range(len(obs.ids)):
            if not obs.present[t, n] or n in ignored or not poly.intersects(obj_poly[t][n]):
                continue
            if speed[t] <= 0.05:
                ignored.add(n)
                continue
            if not obs.is_agent[n] or obs.first_speed[n] <= 0.05:
                fault = True
            elif _angle(states[t, 2], tuple(states[t, :2]), tuple(obs.centers[t, n])) > math.radians(150):
                fault = False
            elif shapely.LineString([corners[0], corners[3]]).intersects(obj_poly[t][n]):
                fault = True
            else:
                fault = ml[t] or nd[t]
            if fault:
                nc = min(nc, 0.0 if obs.is_agent[n] else 0.5)
            else:
                ignored.add(n)
    # TTC
    ttc, ignored = 1.0, set()
    for t in range(t_n - 9):
        for k in (0, 3, 6, 9):
            shift = (speed[t] * math.cos(states[t, 2]) * k * 0.1, speed[t] * math.sin(states[t, 2]) * k * 0.1)
            proj = shapely.Polygon([(c[0] + shift[0], c[1] + shift[1]) for c in egos[t][1]])
            for n in range(len(obs.ids)):
                if not obs.present[t + k, n] or n in ignored or speed[t] < 0.005:
                    continue
                if not proj.intersects(obj_poly[t + k][n]):
                    continue
                ang = _angle(states[t, 2], tuple(states[t, :2]), tuple(obs.centers[t + k, n]))
                if ang < math.radians(30) or ((ml[t] or nd[t] or risec[t]) and not ang > math.radians(150)):
                    ttc = 0.0
                else:
                    ignored.add(n)
            if ttc == 0.0:
                break
        if ttc == 0.0:
            break
    # DDC
    d = [0.0] + [math.dist(centers[t], centers[t - 1]) for t in range(1, t_n)]
    d = [v if (onc[t] and not cisec[t]) else 0.0 for t, v in enumerate(d)]
    m = max(sum(d[max(0, t - 10) : t + 1]) for t in range(t_n))
    ddc = 1.0 if m < 2.0 else (0.5 if m < 6.0 else 0.0)
    # LK
    lk, count = 1.0, 0
    for t in range(t_n):
        if cisec[t]:
            continue
        count = count + 1 if line.distance(shapely.Point(centers[t])) > 0.5 else 0
        if count >= 20:
            lk = 0.0
            break
    # TLC
    tlc = 1.0
    for r, g in enumerate(obs.red_geoms):
        if any(obs.red_active[t, r] and egos[t][0].intersects(g) for t in range(t_n)):
            tlc = 0.0
    progress = max(0.0, line.project(shapely.Point(centers[-1])) - line.project(shapely.Point(centers[0])))
    return {
        "nc": nc,
        "dac": 0.0 if any(nd) else 1.0,
        "ddc": ddc,
        "tlc": tlc,
        "ttc": ttc,
        "lk": lk,
        "progress": progress,
    }


def _trajectories() -> list[Trajectory]:
    t = np.arange(1, 9) * 0.5
    return [
        Trajectory(np.stack([10 * t, 0 * t, 0 * t], axis=1)),
        Trajectory(np.stack([13 * t, 2.5 * np.sin(0.8 * t), 0.3 * np.cos(0.8 * t)], axis=1)),
        Trajectory(np.stack([6 * t, -0.4 * t, -0.05 * t], axis=1)),
        Trajectory(np.stack([16 * t, 4.0 * (t > 1.5), 0 * t], axis=1)),
    ]


@pytest.mark.parametrize("seed", [0, 1])
def test_vectorised_scorer_equals_literal_reference(seed: int) -> None:
    scenes = demo_scenes(6, seed=seed, n_agents=30)
    seen = {k: set() for k in ("nc", "dac", "ddc", "tlc", "ttc", "lk")}
    for scene in scenes.values():
        refs = np.stack([reference_from_trajectory(scene, tr) for tr in _trajectories()])
        states = simulate(refs, scene.ego_state)
        smap = SceneMap(scene)
        obs = log_replay_observation(scene, smap, CFG.vehicle)
        fast = proposal_metrics(states, smap, obs, CFG, Protocol.EPDMS)
        for p in range(len(refs)):
            slow = literal_metrics(scene, states[p])
            for k, v in slow.items():
                assert fast[k][p] == pytest.approx(v, abs=1e-6), (scene.token, p, k)
                seen.setdefault(k, set()).add(v)
    # The scenes exercise both outcomes of every binary metric.
    for k in ("nc", "dac", "ddc", "ttc", "lk"):
        assert len(seen[k]) > 1, (k, seen[k])
