"""The expert obeys what the scorer checks: it never touches a connector while its light is red (stage-2
follow-ups included), and navhard stage-2 histories have no heading kink from the follow-up's set-up;
it leaves its lane for a reason (a slow or stopped car ahead, a closed lane) often enough for M_gt."""

from __future__ import annotations

import math

import numpy as np
import pytest
import shapely

from superad_scenes import profile
from superad_scenes.frames import extract_frames
from superad_scenes.generate import navhard_group_size, simulate_scene
from superad_scenes.geometry import box_corners
from superad_scenes.scenarios import build_episode, run_episode
from superad_scenes.traffic import EGO_LENGTH, EGO_REAR_TO_CENTER, EGO_WIDTH, stopping_distance

CFG = profile("smoke")
#: Seed-0 groups 0..11 hold a junction_right and unprotected_left groups whose experts ran red lights.
GROUPS = range(12)


def _ego_polygon(state: np.ndarray) -> shapely.Polygon:
    c = state[:2] + EGO_REAR_TO_CENTER * np.array([math.cos(state[2]), math.sin(state[2])])
    return shapely.Polygon(box_corners(c[0], c[1], state[2], EGO_LENGTH, EGO_WIDTH))


def test_expert_never_touches_a_red_connector_on_any_navhard_token() -> None:
    size = navhard_group_size(CFG)
    for index in range(size * len(GROUPS)):
        sim = simulate_scene("navhard", index, 0, CFG)
        f, rmap = sim.frames, sim.episode.map
        # The connectors of the roadblocks the ego drives through (what the scorer's TLC checks).
        blocks = {rmap.lanes[lid].roadblock_id for route in f.ego_route[3:12] for lid in route}
        on_route = {c: red for c, red in f.red.items() if rmap.lanes[c].roadblock_id in blocks}
        for k in range(3, 12):
            ego = _ego_polygon(f.ego[k])
            for conn, red in on_route.items():
                if red[k] and ego.intersects(shapely.Polygon(rmap.lanes[conn].outline)):
                    pytest.fail(f"navhard[{index}] {sim.slot.role} {sim.episode.scenario}: ego in red {conn} "
                                f"at t0 + {0.5 * (k - 3):.1f} s")  # fmt: skip


def test_stage2_history_heading_has_no_kink() -> None:
    """Yaw acceleration from the 2 Hz headings t0 - 1.5 .. t0 + 1 s of every stage-2 token: the sideways
    ease of a follow-up used to swing a slow ego's heading by up to 1.6 rad/s^2 (HC fails above 1.93 on
    the 10 Hz filter); junction turns themselves stay near 0.5."""
    size = navhard_group_size(CFG)
    worst = 0.0
    for group in GROUPS:
        for m in range(2, size):
            sim = simulate_scene("navhard", group * size + m, 0, CFG)
            yaw = np.unwrap(sim.frames.ego[:6, 2])
            worst = max(worst, float(np.abs(np.diff(yaw, 2)).max()) / 0.25)
    assert worst < 0.8, worst


def test_stopping_distance_matches_a_fine_integration() -> None:
    for v, a, b, jerk in [
        (10.0, 0.5, 3.0, 3.0),
        (6.0, -1.0, 3.0, 3.0),
        (12.0, 0.0, 2.5, 0.0),
        (2.0, 1.0, 3.0, 3.0),
    ]:
        dt, x, vel, acc = 1e-4, 0.0, v, a
        while vel > 0:
            acc = max(acc - jerk * dt, -b) if jerk > 0 else -b
            x += vel * dt
            vel += acc * dt
        assert stopping_distance(v, a, b, jerk) == pytest.approx(x, rel=0.02) or (
            stopping_distance(v, a, b, jerk) >= x  # stops inside the ramp: an overestimate by design
        )


def test_navtrain_expert_leaves_its_lane_in_a_tenth_of_poses() -> None:
    """Issue 18's lane world: M_gt (lane_follow) is 0 for at least 10 % of navtrain's future poses."""
    follow = np.concatenate(
        [simulate_scene("navtrain", i, 1, CFG).frames.ego_follow[4:12] for i in range(96)]
    )
    assert 1.0 - follow.mean() >= 0.10, 1.0 - follow.mean()


@pytest.mark.parametrize("seed", range(6))
def test_expert_passes_a_stopped_car_in_its_lane(seed: int) -> None:
    """overtake_stopped: the expert changes lanes around the stopped car ahead (M_gt 0 while it does),
    ends in another lane and never touches the car."""
    rng = np.random.default_rng(seed)
    ep = build_episode("navtrain", rng, CFG, scenario="overtake_stopped")
    sim = run_episode(ep, rng, until=6.0)
    frames = extract_frames(ep.map, sim.vehicles, ep.pedestrians, np.arange(-1.5, 6.01, 0.5))
    stopped = [i for i, v in enumerate(sim.vehicles[1:]) if v.v0 == 0.0]
    assert stopped, "the scene has no stopped car"
    assert not frames.ego_follow.all() and frames.ego_lane[-1] != frames.ego_lane[0]
    box = frames.boxes[:, stopped[0]]
    for k in range(len(frames.times)):
        car = shapely.Polygon(box_corners(*box[k]))
        assert not _ego_polygon(frames.ego[k]).intersects(car), f"seed {seed}: ego hits the car at {k}"
