"""Each sub-metric on hand-built scenes and hand-made ego states whose answers follow from the spec.

Geometry used throughout (superad_eval.handbuilt): ego lane y in [-2, 2] (centerline y = 0, on route),
oncoming lane y in [2, 6] (off route); the ego box is 5.176 x 2.297 m with the rear axle 1.127 m
from its back, so at heading 0 its corners sit at y +- 1.1485 and its front bumper 4.049 m ahead.
"""

from __future__ import annotations

import numpy as np
import pytest

from superad_eval.comfort import extended_comfort, history_comfort
from superad_eval.config import Protocol, ScorerConfig
from superad_eval.handbuilt import (
    ObjectSpec,
    states_from_poses,
    straight_poses,
    straight_road_scene,
)
from superad_eval.metrics import normalised_progress
from superad_eval.observation import log_replay_observation
from superad_eval.scene_evaluator import SceneEvaluator
from superad_eval.scene_map import SceneMap
from superad_eval.scorer import score_proposals
from superad_eval.types import Trajectory

CFG = ScorerConfig()


def metrics_of(scene, states, protocol=Protocol.EPDMS, with_history=False) -> dict[str, float]:
    smap = SceneMap(scene)
    steps = states.shape[1] - 1 + (10 if protocol == Protocol.PDMS else 0)
    obs = log_replay_observation(scene, smap, CFG.vehicle, steps)
    history = SceneEvaluator(scene).history if with_history else None
    m = score_proposals(states, smap, obs, CFG, protocol, history)
    return {k: float(v[0]) for k, v in m.items()}


# ---------------------------------------------------------------- DAC


def test_dac_one_corner_out_at_one_step() -> None:
    scene = straight_road_scene()
    y = np.full(41, -0.8)  # right corners at -1.9485: inside the road edge y = -2
    assert metrics_of(scene, states_from_poses(straight_poses(5.0, y)))["dac"] == 1.0
    y[23] = -1.0  # right corners at -2.1485 at this single step
    assert metrics_of(scene, states_from_poses(straight_poses(5.0, y)))["dac"] == 0.0


def test_dac_counts_t0_and_uses_only_roadblock_intersection_carpark() -> None:
    scene = straight_road_scene()
    y = np.full(41, 0.0)
    y[0] = -1.0
    assert metrics_of(scene, states_from_poses(straight_poses(5.0, y)))["dac"] == 0.0
    # A lane polygon alone is not drivable area: drop the roadblocks, keep the lanes.
    lanes_only = straight_road_scene(
        map_polygons=tuple(p for p in scene.map_polygons if p.layer.value != "roadblock")
    )
    assert metrics_of(lanes_only, states_from_poses(straight_poses(5.0)))["dac"] == 0.0


# ---------------------------------------------------------------- NC


def test_nc_head_on_into_moving_vehicle_is_zero() -> None:
    car = ObjectSpec("car", "vehicle", 40.0, 0.0, heading=np.pi, vx=-10.0)
    m = metrics_of(straight_road_scene(objects=[car]), states_from_poses(straight_poses(10.0)))
    # Closing at 20 m/s over 40 - 2.25 - 4.049 m: contact at 1.69 s, front bumper inside the car.
    assert m["nc"] == 0.0
    assert m["ttc"] == 0.0


def test_nc_into_a_cone_is_half() -> None:
    cone = ObjectSpec("cone", "traffic_cone", 30.0, 0.0, length=0.5, width=0.5)
    m = metrics_of(straight_road_scene(objects=[cone]), states_from_poses(straight_poses(10.0)))
    assert m["nc"] == 0.5


def test_nc_into_a_stopped_vehicle_is_zero_and_a_passed_one_is_one() -> None:
    parked = ObjectSpec("car", "vehicle", 30.0, 0.0)
    assert (
        metrics_of(straight_road_scene(objects=[parked]), states_from_poses(straight_poses(10.0)))["nc"]
        == 0.0
    )
    beside = ObjectSpec("car", "vehicle", 30.0, 4.0)  # in the oncoming lane, 4 m to the left: no contact
    assert (
        metrics_of(straight_road_scene(objects=[beside]), states_from_poses(straight_poses(10.0)))["nc"]
        == 1.0
    )


def test_nc_rear_ended_while_stopped_is_one() -> None:
    follower = ObjectSpec("car", "vehicle", -15.0, 0.0, vx=8.0)  # front reaches x = -1.127 at 1.45 s
    scene = straight_road_scene(objects=[follower], ego_speed=0.0)
    m = metrics_of(scene, states_from_poses(straight_poses(0.0)))
    assert m["nc"] == 1.0
    # Moving slowly forward it is an ACTIVE_REAR collision: still not at fault.
    m = metrics_of(
        straight_road_scene(objects=[follower], ego_speed=1.0), states_from_poses(straight_poses(1.0))
    )
    assert m["nc"] == 1.0


def test_nc_lateral_contact_at_fault_only_across_lanes() -> None:
    # A car in the oncoming lane drifting right into the ego's side at the same speed.
    merger = ObjectSpec("car", "vehicle", 1.5, 4.0, vx=10.0, vy=-1.0)
    scene = straight_road_scene(objects=[merger])
    in_lane = metrics_of(scene, states_from_poses(straight_poses(10.0, 0.0)))
    assert in_lane["nc"] == 1.0  # ACTIVE_LATERAL within one lane: the other car's fault
    straddling = metrics_of(scene, states_from_poses(straight_poses(10.0, 1.0)))
    assert straddling["nc"] == 0.0  # corners in two lanes (MULTIPLE_LANES): ego at fault


# ---------------------------------------------------------------- DDC


@pytest.mark.parametrize(("speed", "expected"), [(1.5, 1.0), (3.0, 0.5), (7.0, 0.0)])
def test_ddc_distance_against_traffic_within_one_second(speed: float, expected: float) -> None:
    # The whole horizon in the off-route oncoming lane: the window of 11 steps holds 11 * 0.1 * speed m:
    # 1.65 m (< 2: 1), 3.3 m (in [2, 6): 0.5), 7.7 m (>= 6: 0).
    m = metrics_of(straight_road_scene(), states_from_poses(straight_poses(speed, 4.0)))
    assert m["ddc"] == expected


def test_ddc_three_metres_in_one_second_is_half_and_seven_is_zero() -> None:
    def run(metres: float) -> float:
        # Waiting in the oncoming lane, then driving `metres` over 10 steps (1 s), then waiting again.
        x = np.zeros(41)
        x[10:20] = np.linspace(metres / 10, metres, 10)
        x[20:] = metres
        return metrics_of(
            straight_road_scene(), states_from_poses(np.stack([x, 4.0 + 0 * x, 0 * x], axis=1))
        )["ddc"]

    assert run(3.0) == 0.5
    assert run(7.0) == 0.0
    assert run(1.9) == 1.0


def test_ddc_intersection_exclusion_v2_only() -> None:
    scene = straight_road_scene(intersection_x=(-100.0, 400.0), num_frames=11)
    states = states_from_poses(straight_poses(7.0, 4.0))
    assert metrics_of(scene, states)["ddc"] == 1.0
    assert metrics_of(scene, states, Protocol.PDMS)["ddc"] == 0.0


# ---------------------------------------------------------------- TLC


def test_tlc_crossing_red_connector_is_zero() -> None:
    states = states_from_poses(straight_poses(10.0))
    red = straight_road_scene(intersection_x=(30.0, 50.0), red_light_frames=range(9))
    assert metrics_of(red, states)["tlc"] == 0.0
    # Red only for t < 1 s, when the front bumper is still before x = 14: compliant.
    early = straight_road_scene(intersection_x=(30.0, 50.0), red_light_frames=[0, 1])
    assert metrics_of(early, states)["tlc"] == 1.0
    # A red light on a connector outside the (uncorrected) route is ignored.
    off_route = straight_road_scene(
        intersection_x=(30.0, 50.0), red_light_frames=range(9), tl_route_lane_ids=("lane_east",)
    )
    assert metrics_of(off_route, states)["tlc"] == 1.0


# ---------------------------------------------------------------- LK


def _offset_for(steps: int) -> np.ndarray:
    y = np.zeros(41)
    y[5 : 5 + steps] = 0.6
    return y


def test_lk_off_centerline_outside_and_inside_intersection() -> None:
    plain = straight_road_scene()
    assert metrics_of(plain, states_from_poses(straight_poses(5.0, _offset_for(25))))["lk"] == 0.0  # 2.5 s
    assert metrics_of(plain, states_from_poses(straight_poses(5.0, _offset_for(19))))["lk"] == 1.0  # 1.9 s
    assert metrics_of(plain, states_from_poses(straight_poses(5.0, _offset_for(20))))["lk"] == 0.0  # 2.0 s
    inside = straight_road_scene(intersection_x=(-100.0, 400.0))
    assert metrics_of(inside, states_from_poses(straight_poses(5.0, _offset_for(25))))["lk"] == 1.0


def test_lk_intersection_steps_do_not_reset_the_counter() -> None:
    # An intersection holds the box centre for steps 12..19. Off-centre steps 2..33 count 10 before it and
    # 14 after it: 24 >= 20 only because the intersection steps neither count nor reset the counter.
    speed = 5.0
    x_center = speed * 0.1 * np.arange(41) + CFG.vehicle.rear_axle_to_center
    isec = (x_center[12] - 0.1, x_center[19] + 0.1)  # centre inside for steps 12..19
    scene = straight_road_scene(intersection_x=isec)
    y = np.zeros(41)
    y[2:34] = 0.6
    assert metrics_of(scene, states_from_poses(straight_poses(speed, y)))["lk"] == 0.0
    y[:] = 0
    y[2:26] = 0.6  # 10 before + 6 after: 16 < 20
    assert metrics_of(scene, states_from_poses(straight_poses(speed, y)))["lk"] == 1.0


# ---------------------------------------------------------------- HC / C / EC


def test_hc_acceleration_spike_fails() -> None:
    scene = straight_road_scene()
    poses = straight_poses(10.0)
    assert metrics_of(scene, states_from_poses(poses), with_history=True)["hc"] == 1.0
    spike = np.zeros(41)
    spike[15:27] = -6.0  # beyond the -4.05 m/s^2 bound for longer than the 8-sample window
    assert metrics_of(scene, states_from_poses(poses, accel=spike), with_history=True)["hc"] == 0.0
    mild = np.zeros(41)
    mild[15:27] = -1.0  # a constant -1 block: jerk at its edges 1 / 0.1 s smoothed, below 4.13
    assert metrics_of(scene, states_from_poses(poses, accel=mild * 0.3), with_history=True)["hc"] == 1.0


@pytest.mark.parametrize(("rate", "expected"), [(0.5, 1.0), (1.2, 0.0)])
def test_hc_yaw_rate_bound(rate: float, expected: float) -> None:
    poses = straight_poses(5.0)
    poses[:, 2] = rate * 0.1 * np.arange(41)  # a linear heading ramp: SG derivative is exactly `rate`
    m = metrics_of(straight_road_scene(), states_from_poses(poses), with_history=False)
    assert history_comfort(states_from_poses(poses), 0.1, CFG.vehicle.rear_axle_to_center)[0] == expected
    assert m["hc"] == 1.0  # without history NAVSIM does not check HC


def test_v1_comfort_and_pdms() -> None:
    scene = straight_road_scene(num_frames=11)
    m = metrics_of(scene, states_from_poses(straight_poses(10.0)), Protocol.PDMS)
    assert (m["nc"], m["dac"], m["ttc"], m["c"], m["ep"]) == (1.0, 1.0, 1.0, 1.0, 1.0)
    assert m["pdm_score"] == 1.0
    spike = np.zeros(41)
    spike[10:30] = 3.0  # above the 2.40 m/s^2 longitudinal bound
    m = metrics_of(scene, states_from_poses(straight_poses(10.0), accel=spike), Protocol.PDMS)
    assert m["c"] == 0.0
    assert m["pdm_score"] == pytest.approx(10 / 12)


def test_v1_needs_five_seconds_of_objects() -> None:
    with pytest.raises(ValueError, match="object_present"):
        metrics_of(straight_road_scene(), states_from_poses(straight_poses(10.0)), Protocol.PDMS)


def test_ec_overlap_thresholds() -> None:
    a = states_from_poses(straight_poses(10.0))[0]
    assert extended_comfort(a, a.copy(), 0.5) == 1.0
    b = a.copy()
    b[:, 5] = -3.0  # |a| differs by 3 m/s^2 over the whole overlap: RMS 3 > 0.7
    assert extended_comfort(a, b, 0.5) == 0.0
    c = a.copy()
    c[:, 2] = 0.2 * 0.1 * np.arange(41)  # yaw rate 0.2 rad/s vs 0: RMS 0.2 > 0.1
    assert extended_comfort(a, c, 0.5) == 0.0
    d = a.copy()
    d[:, 2] = 0.05 * 0.1 * np.arange(41)  # 0.05 rad/s: within
    assert extended_comfort(a, d, 0.5) == 1.0
    with pytest.raises(ValueError, match="time gap"):
        extended_comfort(a, a, 0.6)


def test_ec_compares_the_shifted_overlap() -> None:
    # The previous plan braked during its first 0.5 s only; the overlap starts after that, so EC passes.
    prev = states_from_poses(straight_poses(10.0))[0]
    prev[:5, 5] = -3.0
    cur = states_from_poses(straight_poses(10.0))[0]
    assert extended_comfort(cur, prev, 0.5) == 1.0
    prev[5:15, 5] = -3.0
    assert extended_comfort(cur, prev, 0.5) == 0.0


# ---------------------------------------------------------------- EP


def test_ep_ratio_and_five_metre_rule() -> None:
    one = np.ones(2)
    np.testing.assert_allclose(normalised_progress(np.array([20.0, 10.0]), one, 5.0), [1.0, 0.5])
    np.testing.assert_allclose(normalised_progress(np.array([20.0, 30.0]), one, 5.0), [20 / 30, 1.0])
    # A failed PDM-Closed (M = 0) does not set the reference: the raw numerator is clipped at 1.
    np.testing.assert_allclose(
        normalised_progress(np.array([20.0, 10.0]), np.array([0.0, 1.0]), 5.0), [1.0, 1.0]
    )
    # Best masked progress <= 5 m: everyone gets 1.
    np.testing.assert_allclose(normalised_progress(np.array([4.0, 1.0]), one, 5.0), [1.0, 1.0])
    np.testing.assert_allclose(normalised_progress(np.array([5.0, 1.0]), one, 5.0), [1.0, 1.0])
    # v1: the numerator is masked too, and below the threshold M decides.
    np.testing.assert_allclose(
        normalised_progress(np.array([20.0, 10.0]), np.array([1.0, 0.5]), 5.0, v1=True), [1.0, 0.25]
    )
    np.testing.assert_allclose(
        normalised_progress(np.array([4.0, 1.0]), np.array([1.0, 0.0]), 5.0, v1=True), [1.0, 0.0]
    )


def test_ep_against_pdm_closed_end_to_end() -> None:
    scene = straight_road_scene(ego_speed=8.0)
    ev = SceneEvaluator(scene)
    slow = ev.evaluate(Trajectory(straight_poses(4.0, steps=9, dt=0.5)[1:]))
    pdm = ev.evaluate(ev.pdm_closed_trajectory())
    # Progress of the box centre along y = 0 equals its x displacement here.
    assert slow.progress == pytest.approx(slow.states[-1, 0] - slow.states[0, 0], abs=1e-6)
    ref_progress = pdm.progress  # PDM-Closed scored as the prediction reproduces its own reference closely
    assert slow.metrics["ep"] == pytest.approx(slow.progress / ref_progress, rel=0.02)
    assert 0.3 < slow.metrics["ep"] < 0.9
    assert pdm.metrics["ep"] == pytest.approx(1.0, abs=0.02)


def test_map_polygons_with_different_vertex_counts() -> None:
    from superad_eval.types import MapLayer, MapPolygon

    base = straight_road_scene()
    # A pentagonal carpark to the right of the road makes y in [-8, -2] drivable (ragged rings).
    carpark = MapPolygon(
        "park", MapLayer.CARPARK, np.array([[-10, -8], [60, -8], [70, -5], [60, -2], [-10, -2.0]])
    )
    scene = straight_road_scene(map_polygons=base.map_polygons + (carpark,))
    y = np.full(41, -0.8)
    y[23] = -1.0  # the right corners reach y = -2.1485: off the roadblock but inside the carpark
    assert metrics_of(base, states_from_poses(straight_poses(5.0, y)))["dac"] == 0.0
    assert metrics_of(scene, states_from_poses(straight_poses(5.0, y)))["dac"] == 1.0
