"""The simulation's shortcuts give exactly what the full computation gives.

Each shortcut in superad_scenes.traffic / scenarios skips work it can prove irrelevant (a curve cap that
cannot bind, a pedestrian too far from a crosswalk, two boxes too far apart to touch); the references
below do that work every time, as the package did before, on random paths and on generated worlds.
"""

from __future__ import annotations

import bisect
import math

import numpy as np
import pytest
import shapely

from superad_scenes import profile
from superad_scenes.geometry import FastPath, box_corners
from superad_scenes.scenarios import T_START, _drop_overlaps, build_episode
from superad_scenes.traffic import CURVE_A_LAT, Route, Simulation, _inside


def _curvy_polyline(rng: np.random.Generator, n: int, bend: float) -> np.ndarray:
    heading = np.cumsum(rng.normal(0, bend, n))
    step = rng.uniform(0.3, 3.0, n)
    return np.cumsum(np.stack([step * np.cos(heading), step * np.sin(heading)], 1), axis=0) * 3.0


@pytest.mark.parametrize("seed", range(4))
def test_free_speed_is_the_tight_lower_bound_of_the_curve_cap(seed: int) -> None:
    rng = np.random.default_rng(seed)
    path = FastPath(_curvy_polyline(rng, 60, 0.15))
    route = Route(["a"], [0.0], path)
    free = route.free_speed
    caps = [
        path.speed_cap(float(s), float(v), CURVE_A_LAT)
        for s, v in zip(rng.uniform(-5, path.length + 5, 300), rng.uniform(0, 20, 300))
    ]
    assert all(c >= free for c in caps)
    assert min(caps) < 2 * free  # the bound is near what the caps reach, not a trivial 0
    # At the sharpest vertex, standing still, the cap is that vertex's curve speed: the bound itself.
    kappa = np.abs(np.gradient(path.vertex_heading, path.s))
    j = int(np.argmax(kappa))
    assert path.speed_cap(float(path.s[j]), 0.0, CURVE_A_LAT) == free


def test_free_speed_of_a_straight_route_is_infinite() -> None:
    path = FastPath(np.stack([np.linspace(0, 200, 50), np.full(50, 3.0)], 1))
    assert Route(["a"], [0.0], path).free_speed == math.inf
    assert path.speed_cap(10.0, 15.0, CURVE_A_LAT) == math.inf


def test_lane_at_clamps_like_the_full_formula() -> None:
    rng = np.random.default_rng(0)
    starts = [0.0, *np.cumsum(rng.uniform(5, 60, 6)).tolist()]
    route = Route([f"l{i}" for i in range(len(starts))], starts, FastPath(np.array([[0.0, 0.0], [1.0, 0.0]])))
    for s in [*rng.uniform(-30, starts[-1] + 80, 500), *starts, -0.0]:
        want = min(max(bisect.bisect_right(starts, s) - 1, 0), len(starts) - 1)
        assert route.lane_at(float(s)) == want


def _ref_crosswalk_busy(sim: Simulation) -> list[int]:
    """Every pedestrian at every look-ahead time through the even-odd test of every crosswalk."""
    taus = (0.0, 1.0, 2.0, 3.0, 4.0, 5.0)
    if not sim.index.crosswalks or not sim.pedestrians:
        return [0] * len(sim.index.crosswalks)
    st = np.array([p.state(sim.t + tau)[:2] for tau in taus for p in sim.pedestrians])
    out = []
    for ring in sim.index.crosswalks:
        inside = _inside(ring, st[:, 0], st[:, 1]).reshape(len(taus), -1)
        out.append(2 if inside[0].any() else 1 if inside.any() else 0)
    return out


def _world(scenario: str, seed: int, split: str = "navtest") -> Simulation:
    ep = build_episode(split, np.random.default_rng(seed), profile("smoke"), scenario=scenario)
    return Simulation(ep.map, ep.vehicles, ep.pedestrians, T_START, np.random.default_rng(seed), ep.index)


def test_crosswalk_busy_equals_testing_every_pedestrian() -> None:
    seen = set()
    for seed in range(6):
        for scenario in ("crosswalk", "junction_straight", "pedestrian_crossing"):
            sim = _world(scenario, seed)
            while sim.t < 6.0:
                got = sim._crosswalk_busy()
                assert got == _ref_crosswalk_busy(sim), (scenario, seed, sim.t)
                seen.update(got)
                sim.step()
    assert seen == {0, 1, 2}  # someone on a crosswalk, someone about to step on, nobody


def _ref_keep(sim: Simulation) -> list[str]:
    """Ids kept by testing every pair of spawn boxes with shapely."""
    polys = []
    for veh in sim.vehicles:
        x, y, h = veh.pose(sim.t)
        if veh.is_ego:
            x, y = x + 1.461 * math.cos(h), y + 1.461 * math.sin(h)
        polys.append(shapely.Polygon(box_corners(x, y, h, veh.length + 0.6, veh.width + 0.4)))
    statics = [
        shapely.Polygon(box_corners(o.pose[0], o.pose[1], o.pose[2], o.length, o.width))
        for o in sim.map.static_objects
    ]
    keep = [True] * len(polys)
    for i in range(1, len(polys)):
        keep[i] = not any(keep[j] and polys[i].intersects(polys[j]) for j in range(i))
        keep[i] = keep[i] and not any(polys[i].intersects(p) for p in statics)
    return [v.id for v, k in zip(sim.vehicles, keep) if k]


def test_spawn_overlap_rejection_equals_testing_every_pair() -> None:
    dropped = 0
    for seed in range(12):
        for scenario, split in (
            ("dense_traffic", "navhard"),
            ("parked_cars", "navtest"),
            ("merge", "navtest"),
        ):
            sim = _world(scenario, seed, split)
            want = _ref_keep(sim)
            before = len(sim.vehicles)
            _drop_overlaps(sim)
            assert [v.id for v in sim.vehicles] == want, (scenario, seed)
            dropped += before - len(want)
    assert dropped > 0  # the rejection had something to reject


def _build_index_reference(rmap) -> tuple[dict, dict]:
    """build_index's crosswalk spans and left-turn conflicts, one lane / one connector pair at a time."""
    from superad_scenes.traffic import _segments_cross

    spans: dict = {}
    crosswalks = [a for a in rmap.areas if a.kind == "crosswalk"]
    for ci, cw in enumerate(crosswalks):
        ring = cw.outline
        lo, hi = ring.min(0), ring.max(0)
        for lane in rmap.lanes.values():
            line = lane.centerline
            if np.any(line.max(0) + lane.width < lo) or np.any(line.min(0) - lane.width > hi):
                continue
            s, lat = lane.path.project(ring)
            if np.all(np.abs(lat) > lane.width * 3) or s.min() >= lane.length - 1e-6 or s.max() <= 1e-6:
                continue
            if lat.min() < 0 < lat.max() and (s.max() - s.min()) < 12.0:
                spans.setdefault(lane.id, []).append((float(s.min()), float(s.max()), ci))
    conflicts: dict = {}
    conns = [ln for ln in rmap.lanes.values() if ln.is_connector and ln.id in rmap.lights]
    for lt in [ln for ln in conns if ln.turn == "left"]:
        for other in conns:
            if other.roadblock_id.split("_")[1] == lt.roadblock_id.split("_")[1] or other.turn == "left":
                continue
            a, b = lt.centerline, other.centerline
            hit, t, u = _segments_cross(a[:-1, None], a[1:, None], b[None, :-1], b[None, 1:])
            if hit.any():
                i, j = np.argwhere(hit)[0]
                sa = lt.path.s[i] + t[i, j] * (lt.path.s[i + 1] - lt.path.s[i])
                sb = other.path.s[j] + u[i, j] * (other.path.s[j + 1] - other.path.s[j])
                conflicts.setdefault(lt.id, []).append((other.id, float(sa), float(sb)))
    return spans, conflicts


@pytest.mark.parametrize("split", ["navtest", "navsafe"])
def test_build_index_equals_the_pairwise_construction(split: str) -> None:
    """The batched ring projections and connector crossings give the pairwise loop's spans and conflict
    points, bit for bit, in the same order, on generated junction and road maps."""
    from superad_scenes.generate import _rngs
    from superad_scenes.traffic import build_index

    cfg = profile("cpu")
    found = 0
    for index in range(12):
        rmap = build_episode(split, _rngs(split, 0, index)[0], cfg).map
        got = build_index(rmap)
        spans, conflicts = _build_index_reference(rmap)
        assert repr(got.crosswalk_spans) == repr(spans) and repr(got.conflicts) == repr(conflicts)
        found += sum(len(v) for v in conflicts.values())
    assert found > 0  # some maps have junctions with left turns, so the conflicts were compared
