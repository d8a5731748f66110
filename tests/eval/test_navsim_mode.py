"""`navsim` mode against `spec` mode: each of NAVSIM's quirks pinned on hand-built inputs.

The references are written independently of the package: NAVSIM's velocity-fit system is assembled
literally (heading-dependent design matrix, its banded matrix built by the same two slice assignments
NAVSIM makes) and solved by stacked least squares; nuPlan's relative angle is evaluated as its source
states it (normalise, `np.dot`, unclipped `arccos`).
"""

from __future__ import annotations

import numpy as np
import pytest

from superad_eval.config import EvalMode, PDMClosedConfig, ScorerConfig, SimulatorConfig
from superad_eval.geometry import relative_angle
from superad_eval.handbuilt import ObjectSpec, straight_road_scene, transform_scene
from superad_eval.observation import log_replay_observation
from superad_eval.pdm_closed import pdm_closed_candidates, pdm_closed_reference
from superad_eval.pdm_navsim import VertexPath, navsim_forecast, vertex_headings
from superad_eval.scene_map import SceneMap
from superad_eval.scorer import proposal_metrics
from superad_eval.simulation import fit_profiles

DT = 0.1


def _banded_as_navsim_builds_it(rows: int) -> np.ndarray:
    """NAVSIM's `_make_banded_difference_matrix`: the +1 band, then the -1 band assigned over it."""
    b = np.zeros((rows, rows + 1))
    b[:, 1:] = np.eye(rows)
    b[:, :-1] = -np.eye(rows)
    return b


def _true_difference(rows: int) -> np.ndarray:
    b = np.zeros((rows, rows + 1))
    b[np.arange(rows), np.arange(rows)] = -1.0
    b[np.arange(rows), np.arange(rows) + 1] = 1.0
    return b


def _lstsq_velocity(poses: np.ndarray, band: np.ndarray, penalty: float) -> np.ndarray:
    """Velocity profile (N,) of min ||y - A x||^2 + penalty ||[0 | band] x||^2, x = [v0, a_0 ..]."""
    n = len(poses) - 1
    h = poses[:-1, 2]
    y = np.diff(poses[:, :2], axis=0).reshape(-1)
    a = np.zeros((2 * n, n))
    for k in range(n):
        a[2 * k, 0], a[2 * k + 1, 0] = np.cos(h[k]) * DT, np.sin(h[k]) * DT
        for j in range(1, k + 1):
            a[2 * k, j], a[2 * k + 1, j] = np.cos(h[k]) * DT**2, np.sin(h[k]) * DT**2
    r = np.concatenate([np.zeros((len(band), 1)), band], axis=1)
    x = np.linalg.lstsq(np.concatenate([a, np.sqrt(penalty) * r]), np.concatenate([y, np.zeros(len(r))]))[0]
    return x[0] + np.concatenate([[0.0], np.cumsum(x[1:] * DT)])


def _braking_poses(v0: float = 10.0, decel: float = 4.0, heading: float = 0.3) -> np.ndarray:
    """41 poses at 0.1 s of constant deceleration along a fixed heading (stops after v0 / decel s)."""
    t = np.arange(41) * DT
    tc = np.minimum(t, v0 / decel)
    s = v0 * tc - 0.5 * decel * tc**2
    return np.stack([s * np.cos(heading), s * np.sin(heading), np.full_like(s, heading)], axis=1)


def test_navsim_banded_matrix_is_an_effective_ridge() -> None:
    b = _banded_as_navsim_builds_it(6)
    # Only the last row keeps its +1: every acceleration but the last pair is penalised on its own.
    want = -np.eye(6, 7)
    want[5, 6] = 1.0
    np.testing.assert_array_equal(b, want)


@pytest.mark.parametrize(
    "mode, band", [(EvalMode.NAVSIM, _banded_as_navsim_builds_it), (EvalMode.SPEC, _true_difference)]
)
def test_velocity_fit_equals_literal_least_squares(mode: EvalMode, band) -> None:
    rng = np.random.default_rng(0)
    poses = _braking_poses()
    poses = poses + np.concatenate([rng.normal(0, 0.02, (41, 2)), np.zeros((41, 1))], axis=1)
    cfg = SimulatorConfig(mode=mode)
    vel, _ = fit_profiles(poses[None], cfg)
    want = _lstsq_velocity(poses, band(38), cfg.jerk_penalty)  # 39 accelerations, 38 rows
    np.testing.assert_allclose(vel[0], want, atol=1e-9)


def test_constant_deceleration_is_exact_in_spec_and_damped_in_navsim() -> None:
    # A constant deceleration has zero jerk: the spec fit reproduces it, NAVSIM's ridge pulls the
    # accelerations towards 0 (the speed drops more slowly at first).
    poses = _braking_poses(v0=10.0, decel=2.0)  # 2 m/s^2 for the whole 4 s: no stop inside the horizon
    # Step k's displacement is v_k dt under the fit's model, so the exact fit is the mid-step speed.
    true_v = 10.0 - 2.0 * (np.arange(40) + 0.5) * DT
    spec_v = fit_profiles(poses[None], SimulatorConfig(mode=EvalMode.SPEC))[0][0]
    nav_v = fit_profiles(poses[None], SimulatorConfig(mode=EvalMode.NAVSIM))[0][0]
    np.testing.assert_allclose(spec_v, true_v, atol=1e-8)
    assert np.abs(nav_v - true_v).max() > 1e-3


def _nuplan_relative_angle(ego_xy, ego_heading, agent_xy) -> float:
    agent_vector = np.array([agent_xy[0] - ego_xy[0], agent_xy[1] - ego_xy[1]])
    ego_vector = np.array([np.cos(ego_heading), np.sin(ego_heading)])
    with np.errstate(invalid="ignore"):
        return float(np.arccos(np.dot(ego_vector, agent_vector / np.linalg.norm(agent_vector))))


def test_relative_angle_navsim_equals_nuplan_bit_for_bit_including_nan() -> None:
    rng = np.random.default_rng(1)
    h = rng.uniform(-np.pi, np.pi, 4000)
    origin = rng.uniform(-500, 500, (4000, 2))
    dist = rng.uniform(0.5, 60, 4000)
    # Half the targets exactly on the heading line (where the rounding decides), half anywhere.
    ang = np.where(np.arange(4000) % 2 == 0, h, rng.uniform(-np.pi, np.pi, 4000))
    target = origin + dist[:, None] * np.stack([np.cos(ang), np.sin(ang)], axis=1)
    want = np.array([_nuplan_relative_angle(o, hh, t) for o, hh, t in zip(origin, h, target)])
    got = relative_angle(h, origin, target, EvalMode.NAVSIM)
    np.testing.assert_array_equal(got, want)  # NaN positions equal too
    nan = np.isnan(want)
    assert nan.sum() > 50  # the quirk really occurs on aligned targets
    spec = relative_angle(h, origin, target, EvalMode.SPEC)
    assert not np.isnan(spec).any()
    np.testing.assert_allclose(spec[~nan], want[~nan], atol=1e-7)
    np.testing.assert_allclose(spec[nan], 0.0, atol=1e-7)  # clipped: straight ahead or behind (pi)
    assert np.all((spec[nan] < 1e-7) | (spec[nan] > np.pi - 1e-7))


def _aligned_ttc_case() -> tuple:
    """A rotated straight road whose ego (held at the origin, 5 m/s) faces a parked car 8 m ahead on
    its own heading; the heading is chosen so that nuPlan's normalised dot product rounds past 1."""
    for i in range(1, 2000):
        angle = 0.0137 * i
        scene = transform_scene(
            straight_road_scene(objects=[ObjectSpec("car", "vehicle", 8.0, 0.0)]), angle, (0.0, 0.0)
        )
        centre = scene.object_boxes[0, 0, :2]
        heading = scene.ego_state[2]
        if np.isnan(_nuplan_relative_angle(scene.ego_state[:2], heading, centre)):
            return scene, heading
    raise AssertionError("no aligned heading found")


def test_ttc_ignores_an_aligned_agent_in_navsim_mode_only() -> None:
    scene, heading = _aligned_ttc_case()
    states = np.zeros((1, 41, 11))
    states[..., :2] = scene.ego_state[:2]  # the rear axle stays put, so every step sees the same angle
    states[..., 2] = heading
    states[..., 3] = 5.0  # the TTC projections (0.3, 0.6, 0.9 s) move the box 1.5 .. 4.5 m ahead
    smap = SceneMap(scene)
    obs = log_replay_observation(scene, smap, ScorerConfig().vehicle)
    got = {}
    for mode in EvalMode:
        cfg = ScorerConfig.for_mode(mode)
        got[mode] = proposal_metrics(states, smap, obs, cfg, "epdms")
    # The projection 0.6 s ahead reaches the parked car (front bumper 4.049 + 3.0 > 8 - 2.25): spec
    # sees it straight ahead; NAVSIM's arccos is NaN, the car is neither ahead nor behind and, in a
    # single lane on drivable ground, it is ignored for the rest of the horizon.
    assert got[EvalMode.SPEC]["ttc"][0] == 0.0
    assert got[EvalMode.NAVSIM]["ttc"][0] == 1.0
    assert got[EvalMode.SPEC]["nc"][0] == got[EvalMode.NAVSIM]["nc"][0] == 1.0


def test_mode_rejects_unknown_value() -> None:
    with pytest.raises(ValueError, match="ScorerConfig.mode is 'exact'"):
        ScorerConfig(mode="exact")  # type: ignore[arg-type]


# ---------------------------------------------------------------- PDM-Closed (NAVSIM's metric caching)

PDM = PDMClosedConfig()
VEH = ScorerConfig().vehicle


def _rollouts(scene, mode: EvalMode = EvalMode.NAVSIM) -> np.ndarray:
    return pdm_closed_candidates(scene, SceneMap(scene), ScorerConfig.for_mode(mode), PDM).proposals


def _idm_reference(v0: float, target: float, leader_at, steps: int = 50) -> tuple[np.ndarray, np.ndarray]:
    """NAVSIM's IDM recurrence on the straight road, written out: path arc length s (the road starts at
    x = -60), explicit Euler, the leader refreshed on even steps from the previous step's state (step 1
    keeps the zero entry), `leader_at(s_prev)` giving (progress, speed, rear length)."""
    s, v = [60.0], [v0]
    lead = (0.0, 0.0, 0.0)
    for t in range(1, steps + 1):
        if t % 2 == 0:
            lead = leader_at(s[-1])
        s_star = PDM.min_gap + v[-1] * PDM.headway_time + v[-1] * (v[-1] - lead[1]) / (2 * np.sqrt(4.5))
        gap = max(lead[0] - s[-1] - lead[2], PDM.min_gap)
        acc = PDM.accel_max * (1 - (v[-1] / target) ** 10 - (s_star / gap) ** 2)
        acc = min(max(acc, -PDM.decel_max), PDM.accel_max)
        s.append(s[-1] + 0.1 * v[-1])
        v.append(v[-1] + 0.1 * acc)
    return np.array(s), np.array(v)


def _free(s_prev: float) -> tuple[float, float, float]:
    return (360.0, 0.0, VEH.half_length)  # path end, the ego half length as rear length


def test_navsim_idm_free_road_matches_the_written_out_recurrence() -> None:
    props = _rollouts(straight_road_scene(ego_speed=10.0))
    for f, frac in enumerate(PDM.speed_limit_fractions):
        s, _ = _idm_reference(10.0, 15.0 * frac, _free)
        np.testing.assert_allclose(props[f, :, 0], s - 60.0, atol=1e-9)
    # Step 1 brakes at the limit for the zero-initialised leader: v1 = 9.7, so x2 = 1.0 + 0.97.
    np.testing.assert_allclose(props[:, 1, 0], 1.0, atol=1e-12)
    np.testing.assert_allclose(props[:, 2, 0], 1.97, atol=1e-12)
    spec = _rollouts(straight_road_scene(ego_speed=10.0), EvalMode.SPEC)
    assert spec[4, 2, 0] > 2.0  # no phantom leader in the spec's planner: the 15 m/s one speeds up


def test_navsim_idm_does_not_clip_the_speed_at_zero() -> None:
    # A reversing ego (-0.5 m/s): NAVSIM integrates its signed speed, the spec clips it to 0.
    ego = np.array([0.0, 0.0, 0.0, -0.5, 0.0, 0.0, 0.0])
    nav = _rollouts(straight_road_scene(ego_state=ego))
    spec = _rollouts(straight_road_scene(ego_state=ego), EvalMode.SPEC)
    np.testing.assert_allclose(nav[:, 1, 0], -0.05, atol=1e-12)
    assert np.all(np.diff(spec[:, :, 0], axis=1) >= -1e-12)


def test_navsim_leader_gap_is_the_footprint_distance_on_even_steps() -> None:
    car = ObjectSpec("car", "vehicle", 40.0, 0.0)  # parked, rear bumper at x = 37.75
    props = _rollouts(straight_road_scene(ego_speed=10.0, objects=[car]))

    def leader(s_prev: float) -> tuple[float, float, float]:
        front = s_prev - 60.0 + VEH.front_length
        return (s_prev + max(37.75 - front, 0.0), 0.0, 0.0)

    s, _ = _idm_reference(10.0, 3.0, leader)
    np.testing.assert_allclose(props[0, :, 0], s - 60.0, atol=1e-9)


def test_navsim_leader_search_ends_at_v_max_times_five_seconds() -> None:
    # 15 m/s * 5 s = 75 m of corridor from the ego: a parked car at 90 m is not searched.
    far = straight_road_scene(ego_speed=10.0, objects=[ObjectSpec("car", "vehicle", 90.0, 0.0)])
    free = _rollouts(straight_road_scene(ego_speed=10.0))
    np.testing.assert_array_equal(_rollouts(far), free)
    spec_far = _rollouts(far, EvalMode.SPEC)
    spec_free = _rollouts(straight_road_scene(ego_speed=10.0), EvalMode.SPEC)
    assert np.abs(spec_far - spec_free).max() > 0.1  # the spec's 150 m look-ahead brakes for it


def test_navsim_forecast_holds_moves_along_heading_filters_and_drops_t0_overlaps() -> None:
    objects = [
        ObjectSpec("fwd", "vehicle", 30.0, 4.0, vx=3.0, vy=4.0),  # |v| = 5 along heading 0
        ObjectSpec("back", "vehicle", 50.0, 4.0, vx=-5.0),  # drives backwards: heading reversed
        ObjectSpec("touch", "vehicle", 5.0, 0.0),  # overlaps the ego box at t = 0
    ] + [ObjectSpec(f"far{i}", "vehicle", 40.0 + 2 * (i % 20), 10.0 + 5 * (i // 20)) for i in range(60)]
    scene = straight_road_scene(objects=objects, num_frames=9)
    fc = navsim_forecast(scene, VEH, SceneMap(scene), 50, 0.1)
    ids = fc.observation.ids
    assert "touch" not in ids
    vehicles = [i for i in ids if i.startswith("far")]
    d = [np.hypot(40.0 + 2 * (i % 20) - VEH.rear_axle_to_center, 10.0 + 5 * (i // 20)) for i in range(60)]
    # The cap of 50 is applied before t = 0 overlaps are dropped: touch, fwd, back and 47 of these.
    nearest = {f"far{i}" for i in np.argsort(d, kind="stable")[:47]}
    assert set(vehicles) == nearest
    c = fc.observation.centers
    j, b = ids.index("fwd"), ids.index("back")
    np.testing.assert_allclose(c[[0, 1, 2, 3, 4], j, 0], [30.0, 30.0, 31.0, 31.0, 32.0], atol=1e-12)
    np.testing.assert_allclose(c[:, j, 1], 4.0, atol=1e-12)
    np.testing.assert_allclose(c[[2, 3], b, 0], [49.0, 49.0], atol=1e-12)


def test_navsim_proposals_start_at_the_projection_and_offset_along_vertex_headings() -> None:
    scene = straight_road_scene(ego_speed=5.0, ego_state=np.array([0.0, 0.5, 0.0, 5.0, 0.0, 0.0, 0.0]))
    nav, spec = _rollouts(scene), _rollouts(scene, EvalMode.SPEC)
    np.testing.assert_allclose(nav[0, 0], [0.0, 0.0, 0.0], atol=1e-12)  # centerline proposal
    np.testing.assert_allclose(nav[5, 0], [0.0, -1.0, 0.0], atol=1e-12)  # -1 m offset path
    np.testing.assert_allclose(spec[:, 0], np.tile(scene.ego_state[:3], (15, 1)))
    # A bend: the corner vertex takes the heading of the segment leaving it, is offset along that
    # heading's normal, and headings interpolate linearly between vertices.
    pts = np.array([[0.0, 0.0], [10.0, 0.0], [10.0, 10.0]])
    path = VertexPath(pts, vertex_headings(pts))
    np.testing.assert_allclose(path.offset(1.0).points, [[0.0, 1.0], [9.0, 0.0], [9.0, 10.0]], atol=1e-12)
    np.testing.assert_allclose(path.interpolate(np.array([5.0]))[0], [5.0, 0.0, np.pi / 4], atol=1e-12)


def test_navsim_and_spec_pdm_closed_references_differ_end_to_end() -> None:
    scene = straight_road_scene(ego_speed=10.0, objects=[ObjectSpec("car", "vehicle", 30.0, 0.0, vx=5.0)])
    smap = SceneMap(scene)
    nav = pdm_closed_reference(scene, smap, ScorerConfig.for_mode(EvalMode.NAVSIM))
    spec = pdm_closed_reference(scene, smap, ScorerConfig.for_mode(EvalMode.SPEC))
    assert nav.shape == spec.shape == (51, 3)
    assert np.abs(nav[1:, 0] - spec[1:, 0]).max() > 0.05


def test_cli_mode_flag_selects_the_code_path(tmp_path) -> None:
    from superad_eval.cli import main
    from superad_eval.evaluate import run_baseline
    from superad_eval.handbuilt import demo_scenes
    from superad_eval.io import save_scoring_scenes

    scenes = demo_scenes(4)
    save_scoring_scenes(tmp_path / "scoring" / "s.npz", scenes)
    ep = {}
    for mode in EvalMode:
        out = tmp_path / f"{mode.value}.csv"
        args = ["baseline", "--agent", "constant_velocity", "--scenes", str(tmp_path), "--out", str(out)]
        assert main([*args, "--mode", mode.value, "--quiet"]) == 0
        rows = out.read_text().splitlines()
        col = rows[0].split(",").index("EP")
        ep[mode] = {r.split(",")[0]: float(r.split(",")[col]) for r in rows[1:]}
        want = run_baseline("constant_velocity", demo_scenes(4), config=ScorerConfig.for_mode(mode))
        for token, row in want.tokens.items():
            assert ep[mode][token] == pytest.approx(row.metrics["ep"], abs=1e-9)
    assert ep[EvalMode.NAVSIM] != ep[EvalMode.SPEC]
