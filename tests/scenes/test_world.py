"""The world: lane graph consistency, spawn without overlaps, the expert on the drivable area and smooth."""

from __future__ import annotations

import numpy as np
import pytest
import shapely

from superad_eval.types import DRIVABLE_LAYERS
from superad_scenes import profile
from superad_scenes.generate import generate_scene, simulate_scene
from superad_scenes.geometry import box_corners, wrap_angle
from superad_scenes.network import NetworkSpec, build_network
from superad_scenes.scenarios import SAFE_TYPES
from superad_scenes.traffic import EGO_LENGTH, EGO_REAR_TO_CENTER, EGO_WIDTH

SPECS = [
    NetworkSpec(transition="diverge"),
    NetworkSpec(
        lanes_forward=3,
        lanes_backward=2,
        curvature=(0.012, -0.008),
        transition="merge",
        shoulder=2.5,
        parked_cars=4,
        construction=True,
        crosswalk=True,
    ),  # fmt: skip
    NetworkSpec(lanes_forward=1, lanes_backward=0, transition="diverge", curvature=(-0.01, 0.0)),
    NetworkSpec(layout="cross", lanes_forward=2, arm_jitter_deg=6.0),
    NetworkSpec(layout="tee", lanes_forward=1, arm_jitter_deg=6.0),
]
CFG = profile("smoke")


@pytest.mark.parametrize("spec", SPECS, ids=lambda s: f"{s.layout}-{s.transition}-{s.lanes_forward}")
def test_connectors_join_their_lanes(spec: NetworkSpec) -> None:
    rmap = build_network(spec, np.random.default_rng(3))
    connectors = [ln for ln in rmap.lanes.values() if ln.is_connector]
    assert connectors, "every layout here has connectors"
    for lane in rmap.lanes.values():
        assert lane.polygon.is_valid and lane.polygon.area > 0, lane.id
        for succ_id in lane.successors:
            succ = rmap.lanes[succ_id]
            assert lane.id in succ.predecessors, (lane.id, succ_id)
            # Positions coincide and headings are continuous where a lane hands over to its successor.
            assert np.linalg.norm(lane.centerline[-1] - succ.centerline[0]) < 1e-6, (lane.id, succ_id)
            h_end = lane.path.pose(lane.length - 0.5)[2]
            h_start = succ.path.pose(0.5)[2]
            assert abs(wrap_angle(h_end - h_start)) < 0.2, (lane.id, succ_id, h_end, h_start)
    for c in connectors:
        assert c.predecessors and c.successors, f"connector {c.id} must join two lanes"
        assert not rmap.lanes[c.predecessors[0]].is_connector and not rmap.lanes[c.successors[0]].is_connector
    for lid, light in rmap.lights.items():
        assert rmap.lanes[lid].is_connector
        states = light.status(np.arange(0.0, light.cycle, 0.5))
        assert {0, 2} <= set(states.tolist()), "each light cycles through green and red"


def test_opposite_junction_phases_never_both_green() -> None:
    rmap = build_network(NetworkSpec(layout="cross", lanes_forward=1), np.random.default_rng(0))
    t = np.arange(0.0, 120.0, 0.25)
    a0 = rmap.lights["conn_a00_a20"].status(t)
    a1 = rmap.lights["conn_a10_a30"].status(t)
    assert not np.any((a0 == 0) & (a1 == 0)), "crossing straight movements must not share a green"


def _drivable(scene) -> shapely.Geometry:
    polys = [shapely.Polygon(p.exterior) for p in scene.map_polygons if p.layer in DRIVABLE_LAYERS]
    return shapely.union_all([p.buffer(0) for p in polys]).buffer(0.02)


CASES = (
    [("navtest", i) for i in range(10)]
    + [("navsafe", i) for i in range(7)]
    + [("navhard", i) for i in range(5)]
)


@pytest.mark.parametrize("split, index", CASES)
def test_spawn_has_no_overlaps_and_expert_stays_on_the_road(split: str, index: int) -> None:
    sim = simulate_scene(split, index, 11, CFG)
    frames, k0 = sim.frames, 3
    ego = frames.ego[k0]
    centre = ego[:2] + EGO_REAR_TO_CENTER * np.array([np.cos(ego[2]), np.sin(ego[2])])
    ego_poly = shapely.Polygon(box_corners(centre[0], centre[1], ego[2], EGO_LENGTH, EGO_WIDTH))
    boxes = frames.boxes[k0]
    polys = [shapely.Polygon(box_corners(*b)) for b in boxes]
    for i, p in enumerate(polys):
        assert not p.intersects(ego_poly), f"{frames.ids[i]} overlaps the ego at t=0"
        kind_i = frames.types[i]
        for j in range(i):
            if {kind_i, frames.types[j]} <= {"traffic_cone", "barrier"}:
                continue
            assert not p.intersects(polys[j]), f"{frames.ids[i]} overlaps {frames.ids[j]} at t=0"
    _, scoring = generate_scene(split, index, 11, CFG)
    area = _drivable(scoring)
    for k in range(k0, k0 + 9):
        st = frames.ego[k]
        c = st[:2] + EGO_REAR_TO_CENTER * np.array([np.cos(st[2]), np.sin(st[2])])
        corners = box_corners(c[0], c[1], st[2], EGO_LENGTH, EGO_WIDTH)
        inside = shapely.contains_xy(area, corners[:, 0], corners[:, 1])
        assert inside.all(), f"{split}[{index}] {sim.episode.scenario}: expert corner off-road at t={k - k0}"


@pytest.mark.parametrize("index", range(12))
def test_everyday_expert_kinematics_within_comfort_bounds(index: int) -> None:
    """NAVSIM's HC bounds on the 2 Hz expert: longitudinal accel (-4.05, 2.40), yaw rate < 0.95 rad/s."""
    sim = simulate_scene("navtest", index, 5, CFG)
    ego = sim.frames.ego
    assert np.all(ego[:, 5] > -4.05) and np.all(ego[:, 5] < 2.40), ego[:, 5]
    yaw_rate = np.diff(np.unwrap(ego[:, 2])) / 0.5
    assert np.all(np.abs(yaw_rate) < 0.95), yaw_rate
    assert np.all(np.abs(ego[:, 6]) < 4.89), ego[:, 6]


def test_navsafe_cycles_through_the_nhtsa_types() -> None:
    seen = {simulate_scene("navsafe", i, 0, CFG).episode.scenario for i in range(40)}
    assert seen == set(SAFE_TYPES)


@pytest.mark.parametrize("split, count", [("navtest", 12), ("navhard", 24)])
def test_expert_does_not_run_into_anything_for_four_seconds(split: str, count: int) -> None:
    """Everyday and navhard experts (stage-2 follow-ups included) stay clear of every vehicle and object."""
    for index in range(count):
        sim = simulate_scene(split, index, 0, CFG)
        f = sim.frames
        for k in range(3, 12):
            st = f.ego[k]
            c = st[:2] + EGO_REAR_TO_CENTER * np.array([np.cos(st[2]), np.sin(st[2])])
            ego = shapely.Polygon(box_corners(c[0], c[1], st[2], EGO_LENGTH, EGO_WIDTH))
            for j, box in enumerate(f.boxes[k]):
                if f.types[j] != "pedestrian":
                    hit = shapely.Polygon(box_corners(*box)).intersects(ego)
                    assert not hit, f"{split}[{index}] {sim.slot.role}: ego hits {f.ids[j]} at {k - 3}"
