"""Reactive IDM traffic agents on hand-built roads, against IDM integrations written out here.

The references follow the IDM of nuPlan / NAVSIM as stated in the package README ("Reactive traffic"):
forward-Euler steps of 0.1 s, acceleration a (1 - (v / v0)^4 - (s* / max(gap, s0))^2) clipped to
[-b, a], s* = s0 + v T + v (v - v_lead) / (2 sqrt(a b)), the leader gap measured from the agent's
footprint stretched by v T (the snapped box on the first step), a free road braking for the path end.
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest
import shapely

from superad_eval import (
    LaneGraph,
    MapLayer,
    MapPolygon,
    ReactiveTrafficConfig,
    ScorerConfig,
    Traffic,
    Trajectory,
)
from superad_eval.config import EvalMode, Protocol, VehicleParameters
from superad_eval.handbuilt import ObjectSpec, straight_road_scene
from superad_eval.idm_traffic import idm_step, simulate_idm_traffic
from superad_eval.polyline import Polyline
from superad_eval.scene_evaluator import SceneEvaluator
from superad_eval.simulation import initial_state

CFG = ReactiveTrafficConfig()
VEH = VehicleParameters()
SPACING = 2.0  # centerline vertex spacing of the hand-built lanes, m


def _rect(x0: float, x1: float, y0: float, y1: float) -> np.ndarray:
    return np.array([[x0, y0], [x1, y0], [x1, y1], [x0, y1]], dtype=np.float64)


def _line(x0: float, x1: float, y: float = 0.0) -> np.ndarray:
    x = np.arange(x0, x1 + 1e-9, SPACING)
    return np.stack([x, np.full(len(x), y)], axis=1)


def _stopped_ego(x: float, y: float, heading: float, steps: int) -> np.ndarray:
    state = initial_state(np.array([x, y, heading, 0.0, 0.0, 0.0, 0.0]))
    return np.repeat(state[None], steps + 1, axis=0)


def _one_lane_scene(agent: ObjectSpec, ego_x: float, lane_end: float = 300.0, speed_limit: float = 15.0):
    """An eastbound lane (y in [-2, 2]) from x = -100 to `lane_end`, the ego standing at `ego_x`."""
    lane = MapPolygon(
        "lane", MapLayer.LANE, _rect(-100, lane_end, -2, 2), "rb", _line(-100, lane_end), speed_limit
    )
    road = MapPolygon("rb", MapLayer.ROADBLOCK, _rect(-100, lane_end, -2, 2))
    graph = LaneGraph(("lane",), ("rb",), np.array([False]), ((),), ((),), np.array([speed_limit]))
    base = straight_road_scene("reactive-1", ego_speed=0.0, objects=[agent])
    ego = np.array([ego_x, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0])
    return replace(
        base,
        map_polygons=(road, lane),
        route_lane_ids=("lane",),
        centerline=_line(-100, lane_end),
        ego_state=ego,
        past_ego_states=np.repeat(ego[None], 4, axis=0),
        lane_graph=graph,
    )


def _idm_accel(v: float, gap: float, v_lead: float, v0: float) -> float:
    s_star = (
        CFG.min_gap + v * CFG.headway_time + v * (v - v_lead) / (2 * np.sqrt(CFG.accel_max * CFG.decel_max))
    )
    a = CFG.accel_max * (1 - (v / v0) ** 4 - (s_star / max(gap, CFG.min_gap)) ** 2)
    return float(np.clip(a, -CFG.decel_max, CFG.accel_max))


def test_idm_step_is_the_written_out_formula() -> None:
    for v, gap, vl, v0 in [
        (10.0, 30.0, 5.0, 15.0),
        (0.0, 0.2, 0.0, 10.0),
        (14.0, 500.0, 0.0, 15.0),
        (3, 8, 9, 12),
    ]:
        adv, v_new = idm_step(v, gap, vl, v0, CFG)
        assert adv == pytest.approx(0.1 * v, abs=1e-12)
        assert v_new == pytest.approx(max(v + 0.1 * _idm_accel(v, gap, vl, v0), 0.0), abs=1e-12)


def test_agent_behind_stopped_ego_stops_at_the_minimum_gap() -> None:
    """A 10 m/s agent 60 m behind a standing ego brakes and stops s0 behind the ego's rear bumper, the
    IDM equilibrium for a stopped leader (s0 + v T at v = 0), along the integration written out here."""
    length = 4.5
    agent = ObjectSpec("car", "vehicle", -60.0, 0.0, vx=10.0, length=length)
    steps = 600
    scene = _one_lane_scene(agent, ego_x=0.0)
    out = simulate_idm_traffic(scene, _stopped_ego(0.0, 0.0, 0.0, steps), CFG, VEH, EvalMode.NAVSIM)
    assert out.is_idm.tolist() == [True]
    x = out.boxes[:, 0, 0]
    v = np.hypot(out.velocities[:, 0, 0], out.velocities[:, 0, 1])
    ego_rear = -VEH.rear_length
    # reference: progress p (box centre x), the footprint's front at p + L/2 + v T after each step
    p, vel, stretch = -60.0, 10.0, 0.0
    ref_x, ref_v = [p], [vel]
    for _ in range(steps):
        gap = max(ego_rear - (p + length / 2 + stretch), 0.0)
        acc = _idm_accel(vel, gap, 0.0, 15.0)
        p, vel = p + 0.1 * vel, max(vel + 0.1 * acc, 0.0)
        stretch = vel * CFG.headway_time
        ref_x.append(p)
        ref_v.append(vel)
    np.testing.assert_allclose(x, ref_x, atol=1e-9)
    np.testing.assert_allclose(v, ref_v, atol=1e-9)
    assert np.all(np.diff(v[1:]) <= 1e-12)  # braking all the way once the ego is seen
    assert v[-1] < 1e-3
    final_gap = ego_rear - (x[-1] + length / 2)
    assert final_gap == pytest.approx(CFG.min_gap, abs=0.05)
    assert np.allclose(out.boxes[:, 0, 1], 0.0) and np.allclose(out.boxes[:, 0, 2], 0.0)


def test_free_road_agent_accelerates_toward_the_speed_limit() -> None:
    """An agent ahead of the ego on a 1.4 km lane speeds up from 5 m/s toward the 15 m/s limit by the IDM
    free-road term (the path end, one vertex short of the lane end in navsim mode, is the only leader;
    6 s keep it within the 100 m radius around the ego beyond which agents are dropped)."""
    length, lane_end = 4.5, 1300.0
    agent = ObjectSpec("car", "vehicle", 20.0, 0.0, vx=5.0, length=length)
    scene = _one_lane_scene(agent, ego_x=0.0, lane_end=lane_end)
    steps = 60
    out = simulate_idm_traffic(scene, _stopped_ego(0.0, 0.0, 0.0, steps), CFG, VEH, EvalMode.NAVSIM)
    v = np.hypot(out.velocities[:, 0, 0], out.velocities[:, 0, 1])
    path_end = lane_end - SPACING  # nuPlan's create_path_from_se2 drops the last vertex
    p, vel, ref = 20.0, 5.0, [5.0]
    for _ in range(steps):
        acc = _idm_accel(vel, path_end - p - length / 2, 0.0, 15.0)
        p, vel = p + 0.1 * vel, max(vel + 0.1 * acc, 0.0)
        ref.append(vel)
    np.testing.assert_allclose(v, ref, atol=1e-9)
    assert np.all(np.diff(v) > 0) and v[-1] < 15.0
    assert v[-1] > 9.0  # 6 s at up to 1 m/s^2, the (v / v0)^4 term easing it off
    assert out.present.all()


def test_navsim_agent_stops_at_the_end_of_its_lane() -> None:
    """NAVSIM's agents never extend their route (no traffic-light status in its metric cache): the end of
    the starting lane is a standing leader, so the agent stops s0 short of it."""
    length = 4.5
    scene = _one_lane_scene(ObjectSpec("car", "vehicle", 0.0, 0.0, vx=8.0, length=length), -30.0, lane_end=60)
    out = simulate_idm_traffic(scene, _stopped_ego(-30.0, 0.0, 0.0, 300), CFG, VEH, EvalMode.NAVSIM)
    assert out.present.all()
    front = out.boxes[-1, 0, 0] + length / 2
    assert np.hypot(*out.velocities[-1, 0]) < 1e-3
    assert front == pytest.approx(60.0 - SPACING - CFG.min_gap, abs=0.05)


def _junction_scene(straight_red: bool):
    """lane_w (eastbound, x -100..0) enters a junction with two connectors: lc_straight (x 0..20, a
    traffic light, red when `straight_red`) and lc_left (a quarter circle of radius 20 to (20, 20)
    heading north); lane_e continues east from x = 20, lane_n north from y = 20."""
    r = 20.0
    ang = np.linspace(-np.pi / 2, 0.0, 17)
    arc = np.stack([r * np.cos(ang), r + r * np.sin(ang)], axis=1)  # centre (0, 20): from (0, 0) to (20, 20)
    arc_poly = shapely.buffer(shapely.linestrings(arc), 2.0, cap_style="flat")
    left_ext = np.asarray(arc_poly.exterior.coords)[:-1]
    north = np.stack([np.full(101, 20.0), 20.0 + SPACING * np.arange(101)], axis=1)
    polys = (
        MapPolygon("rb_w", MapLayer.ROADBLOCK, _rect(-100, 0, -2, 2)),
        MapPolygon("rb_e", MapLayer.ROADBLOCK, _rect(20, 220, -2, 2)),
        MapPolygon("rb_n", MapLayer.ROADBLOCK, _rect(18, 22, 20, 220)),
        MapPolygon("isec", MapLayer.INTERSECTION, _rect(0, 22, -2, 20)),
        MapPolygon("lane_w", MapLayer.LANE, _rect(-100, 0, -2, 2), "rb_w", _line(-100, 0), 15.0),
        MapPolygon("lc_straight", MapLayer.LANE_CONNECTOR, _rect(0, 20, -2, 2), "isec", _line(0, 20), 15.0),
        MapPolygon("lc_left", MapLayer.LANE_CONNECTOR, left_ext, "isec", arc, 10.0),
        MapPolygon("lane_e", MapLayer.LANE, _rect(20, 220, -2, 2), "rb_e", _line(20, 220), 15.0),
        MapPolygon("lane_n", MapLayer.LANE, _rect(18, 22, 20, 220), "rb_n", north, 15.0),
    )
    graph = LaneGraph(
        lane_ids=("lane_w", "lc_straight", "lc_left", "lane_e", "lane_n"),
        roadblock_ids=("rb_w", "rbc_s", "rbc_l", "rb_e", "rb_n"),
        is_connector=np.array([False, True, True, False, False]),
        successors=(("lc_left", "lc_straight"), ("lane_e",), ("lane_n",), (), ()),
        predecessors=((), ("lane_w",), ("lane_w",), ("lc_straight",), ("lc_left",)),
        speed_limits=np.array([15.0, 15.0, 10.0, 15.0, 15.0]),
    )
    agent = ObjectSpec("car", "vehicle", -40.0, 0.0, vx=10.0)
    ego = np.array([10.0, -40.0, np.pi / 2, 0.0, 0.0, 0.0, 0.0])  # standing off the road, south of it
    base = straight_road_scene("reactive-junction", ego_speed=0.0, objects=[agent])
    return replace(
        base,
        map_polygons=polys,
        route_lane_ids=("lane_w",),
        centerline=_line(-100, 0),
        ego_state=ego,
        past_ego_states=np.repeat(ego[None], 4, axis=0),
        traffic_light_lane_ids=("lc_straight",),
        traffic_light_red=np.full((9, 1), straight_red),
        lane_graph=graph,
    )


@pytest.mark.parametrize("straight_red", [False, True])
def test_spec_agent_follows_a_successor_through_the_junction(straight_red: bool) -> None:
    """spec mode (nuPlan's route planning): the agent appends the straightest successor that is not red,
    so it drives on through lc_straight onto lane_e, or, with lc_straight red, turns left on lc_left onto
    lane_n; every pose lies on the centerlines of its route, heading along them."""
    scene = _junction_scene(straight_red)
    steps = 80
    ego = scene.ego_state
    out = simulate_idm_traffic(scene, _stopped_ego(ego[0], ego[1], ego[2], steps), CFG, VEH, EvalMode.SPEC)
    assert out.present.all()
    xy, heading = out.boxes[1:, 0, :2], out.boxes[1:, 0, 2]
    lanes = {p.id: Polyline(p.centerline) for p in scene.map_polygons if p.centerline is not None}
    route = ["lane_w", "lc_left", "lane_n"] if straight_red else ["lane_w", "lc_straight", "lane_e"]
    on_route = np.min([lanes[i].distance(xy) for i in route], axis=0)
    assert on_route.max() < 1e-6
    end = xy[-1]
    if straight_red:
        assert end[0] == pytest.approx(20.0, abs=1e-6) and end[1] > 21.0
        assert heading[-1] == pytest.approx(np.pi / 2, abs=1e-6)
        mid = np.flatnonzero((xy[:, 0] > 2) & (xy[:, 1] < 18))  # on the arc: heading turns from 0 to pi/2
        assert len(mid) and np.all(np.diff(heading[mid]) >= -1e-9)
    else:
        assert end[0] > 25.0 and end[1] == pytest.approx(0.0, abs=1e-6)
        assert np.allclose(heading, 0.0, atol=1e-9)
    travelled = np.sum(np.hypot(*np.diff(xy, axis=0).T))
    assert travelled > 45.0  # it never stopped for the end of lane_w (x = 0)


def test_navsim_agent_does_not_enter_the_junction() -> None:
    scene = _junction_scene(False)
    ego = scene.ego_state
    out = simulate_idm_traffic(scene, _stopped_ego(ego[0], ego[1], ego[2], 200), CFG, VEH, EvalMode.NAVSIM)
    assert out.boxes[-1, 0, 0] + 4.5 / 2 == pytest.approx(0.0 - SPACING - CFG.min_gap, abs=0.05)


def test_spec_agent_stops_at_a_red_connector_it_must_take() -> None:
    """With lc_left gone, the only way on is the red lc_straight: the agent does not plan onto it and stops
    at the end of lane_w."""
    scene = _junction_scene(True)
    graph = scene.lane_graph
    graph = LaneGraph(
        graph.lane_ids,
        graph.roadblock_ids,
        graph.is_connector,
        (("lc_straight",), ("lane_e",), (), (), ()),
        ((), ("lane_w",), (), ("lc_straight",), ()),
        graph.speed_limits,
    )
    scene = replace(scene, lane_graph=graph)
    ego = scene.ego_state
    out = simulate_idm_traffic(scene, _stopped_ego(ego[0], ego[1], ego[2], 200), CFG, VEH, EvalMode.SPEC)
    front = out.boxes[-1, 0, 0] + 4.5 / 2
    assert front < 0.0 and front == pytest.approx(-CFG.min_gap, abs=0.05)  # spec keeps the last vertex


def test_spec_agent_stops_at_the_stop_line_of_a_connector_turning_red() -> None:
    """The agent plans onto lc_straight while it is green; when it turns red (t = 1 s) a stop line at
    the connector's entry (x = 0) becomes its leader and it stops s0 before it."""
    scene = _junction_scene(False)
    red = np.zeros((9, 1), dtype=bool)
    red[2:] = True
    scene = replace(scene, traffic_light_red=red)
    ego = scene.ego_state
    out = simulate_idm_traffic(scene, _stopped_ego(ego[0], ego[1], ego[2], 300), CFG, VEH, EvalMode.SPEC)
    assert out.boxes[-1, 0, 0] + 4.5 / 2 == pytest.approx(-CFG.min_gap, abs=0.05)
    assert np.hypot(*out.velocities[-1, 0]) < 1e-3


def test_which_objects_are_simulated() -> None:
    """Vehicles on a lane become IDM agents; pedestrians and cones keep their logged tracks; a vehicle far
    off the centerline standing still outside every lane stays parked at its t = 0 box."""
    objs = [
        ObjectSpec("car", "vehicle", 30.0, 0.0, vx=5.0),
        ObjectSpec("ped", "pedestrian", 20.0, 7.5, vx=1.0, length=0.6, width=0.6),
        ObjectSpec("cone", "traffic_cone", 40.0, 6.6, length=0.4, width=0.4),
        ObjectSpec("parked", "vehicle", 50.0, -12.0),
    ]
    scene = straight_road_scene("reactive-types", ego_speed=5.0, objects=objs)
    cfg = ScorerConfig(traffic=Traffic.REACTIVE)
    ev = SceneEvaluator(scene, Protocol.EPDMS, False, cfg)
    states = _stopped_ego(0.0, 0.0, 0.0, 40)
    obs = ev.observation_for(states)
    log = ev.observation
    np.testing.assert_array_equal(obs.centers[:, 1:3], log.centers[:, 1:3])  # ped and cone: log replay
    assert obs.present[:, 3].all() and np.allclose(obs.centers[:, 3], [50.0, -12.0])
    car_x = obs.centers[:, 0, 0]
    assert np.all(np.diff(car_x) > 0) and not np.allclose(car_x, log.centers[:, 0, 0])


def test_scores_use_each_drivers_traffic() -> None:
    """The ego creeps at 1 m/s in the oncoming lane towards a car coming at 10 m/s: the logged car hits it
    (NC 0), the reactive car brakes for the ego in its lane and stops short (NC 1)."""
    onc = ObjectSpec("onc", "vehicle", 45.0, 4.0, heading=np.pi, vx=-10.0)
    ego = np.array([0.0, 4.0, 0.0, 1.0, 0.0, 0.0, 0.0])
    scene = straight_road_scene("reactive-onc", ego_speed=1.0, objects=[onc])
    past = scene.past_ego_states.copy()
    past[:, 1] = 4.0
    scene = replace(scene, ego_state=ego, past_ego_states=past)
    creep = Trajectory(np.stack([np.arange(1, 9) * 0.5, np.zeros(8), np.zeros(8)], axis=1))
    log = SceneEvaluator(scene, Protocol.EPDMS, False, ScorerConfig(traffic=Traffic.LOG_REPLAY)).evaluate(
        creep
    )
    react = SceneEvaluator(scene, Protocol.EPDMS, False, ScorerConfig(traffic=Traffic.REACTIVE))
    result = react.evaluate(creep)
    assert log.raw_metrics["nc"] == 0.0
    assert result.raw_metrics["nc"] == 1.0
    obs = react.observation_for(result.states)
    speed = np.hypot(obs.velocities[:, 0, 0], obs.velocities[:, 0, 1])
    assert speed[-1] < speed[0] - 7.0  # it braked hard (2 m/s^2 at most)


def test_auto_traffic_follows_the_aggregation() -> None:
    cfg = ScorerConfig()
    assert cfg.traffic == Traffic.AUTO
    assert cfg.resolve_traffic(Protocol.EPDMS, two_stage=True).traffic == Traffic.REACTIVE
    assert cfg.resolve_traffic(Protocol.EPDMS, two_stage=False).traffic == Traffic.LOG_REPLAY
    assert cfg.resolve_traffic(Protocol.PDMS, two_stage=True).traffic == Traffic.LOG_REPLAY
    with pytest.raises(ValueError, match="EPDMS"):
        ScorerConfig(traffic=Traffic.REACTIVE).resolve_traffic(Protocol.PDMS, two_stage=False)
    with pytest.raises(ValueError, match="traffic"):
        ScorerConfig(traffic="sometimes")


def test_spec_mode_needs_the_lane_graph() -> None:
    scene = straight_road_scene("no-graph", objects=[ObjectSpec("car", "vehicle", 30.0, 0.0, vx=5.0)])
    with pytest.raises(ValueError, match="lane_graph"):
        simulate_idm_traffic(scene, _stopped_ego(0, 0, 0, 5), CFG, VEH, EvalMode.SPEC)


def test_cli_traffic_option(tmp_path, capsys) -> None:
    """`--traffic reactive` on a one-stage split scores what the API gives with traffic REACTIVE (not the
    one-stage default); an unknown value is refused by the parser."""
    from superad_eval import run_baseline, save_scoring_scenes
    from superad_eval.cli import main
    from superad_eval.handbuilt import demo_scenes

    scenes = demo_scenes(2, seed=1, n_agents=12)
    save_scoring_scenes(tmp_path / "scoring" / "s.npz", scenes)
    argv = ["baseline", "--agent", "constant_velocity", "--scenes", str(tmp_path), "--split", "navtest"]
    assert main(argv + ["--out", str(tmp_path / "r.csv"), "--traffic", "reactive", "--quiet"]) == 0
    want = run_baseline("constant_velocity", scenes, split="navtest", config=ScorerConfig(traffic="reactive"))
    want.per_scene_table().to_csv(tmp_path / "want.csv")
    assert (tmp_path / "r.csv").read_text() == (tmp_path / "want.csv").read_text()
    with pytest.raises(SystemExit) as exc:
        main(argv + ["--out", str(tmp_path / "x.csv"), "--traffic", "sometimes"])
    assert exc.value.code == 2
    assert "--traffic" in capsys.readouterr().err
