"""LQR tracker + kinematic bicycle: constants, profile fits and tracking error on feasible references."""

from __future__ import annotations

import numpy as np
import pytest

from superad_eval.config import EvalMode, SimulatorConfig, VehicleParameters
from superad_eval.handbuilt import ObjectSpec, straight_road_scene
from superad_eval.interpolation import interpolate_history, interpolate_objects, reference_from_trajectory
from superad_eval.simulation import fit_profiles, simulate
from superad_eval.types import Trajectory

DT = 0.1
T = np.arange(41) * DT


def test_pacifica_geometry() -> None:
    v = VehicleParameters()
    assert v.half_length == pytest.approx(2.588)
    assert v.rear_axle_to_center == pytest.approx(1.461)
    assert 2 * v.half_width == pytest.approx(2.297)


def _ego(speed: float) -> np.ndarray:
    return np.array([0.0, 0.0, 0.0, speed, 0.0, 0.0, 0.0])


def test_profile_fit_recovers_constant_speed_and_curvature() -> None:
    r, v = 25.0, 8.0
    ang = v * T / r
    poses = np.stack([r * np.sin(ang), r * (1 - np.cos(ang)), ang], axis=1)[None]
    vel, kappa = fit_profiles(poses, SimulatorConfig())
    # Chord length / dt is slightly below the arc speed; the fit sees the chords.
    chord = 2 * r * np.sin(v * DT / (2 * r)) / DT
    np.testing.assert_allclose(vel[0], chord, rtol=1e-3)
    np.testing.assert_allclose(kappa[0], 1 / r, rtol=2e-3)


def test_straight_reference_is_tracked_exactly() -> None:
    ref = np.stack([10.0 * T, 0 * T, 0 * T], axis=1)[None]
    s = simulate(ref, _ego(10.0))
    np.testing.assert_allclose(s[0, :, :2], ref[0, :, :2], atol=1e-6)
    np.testing.assert_allclose(s[0, :, 3], 10.0, atol=1e-6)


def test_arc_reference_is_tracked_within_bounds() -> None:
    r, v = 30.0, 8.0
    ang = v * T / r
    ref = np.stack([r * np.sin(ang), r * (1 - np.cos(ang)), ang], axis=1)[None]
    s = simulate(ref, _ego(v))
    err = np.linalg.norm(s[0, :, :2] - ref[0, :, :2], axis=1)
    # NAVSIM's ego starts with zero steering and the one-step LQR (steering rate as input, no weight on
    # the steering angle) lags into the curve by up to ~1 m before pulling back (measured: 0.96 m peak,
    # 0.58 m at 4 s); bounds leave a margin but would catch a sign or gain error.
    assert err.max() < 1.2
    assert err[-1] < 0.8
    assert err[:5].max() < 0.2
    head = np.abs(np.angle(np.exp(1j * (s[0, :, 2] - ref[0, :, 2]))))
    assert head.max() < 0.1
    assert np.abs(s[0, :, 7]).max() <= np.pi / 3


def test_stop_reference_brakes_to_standstill() -> None:
    # Constant deceleration 2 m/s^2 from 6 m/s: standstill at 3 s after 9 m, then hold.
    tt = np.minimum(T, 3.0)
    x = 6.0 * tt - tt**2
    ref = np.stack([x, 0 * x, 0 * x], axis=1)[None]
    s = simulate(ref, _ego(6.0))
    # The longitudinal LQR tracks the fitted speed 1 s ahead with no position feedback and a 0.2 s lag, so
    # it brakes late and overshoots the stop point by ~1.5 m (measured 1.46 m), ending nearly at rest.
    assert np.abs(s[0, :, 0] - x).max() < 2.0
    assert 9.0 < s[0, -1, 0] < 11.0
    assert 0.0 <= s[0, -1, 3] < 0.3
    assert np.all(np.diff(s[0, :, 3]) <= 1e-9)  # monotone braking, never reversing
    assert np.abs(s[0, :, 1]).max() < 1e-9  # no lateral motion on a straight stop


def test_bicycle_lags_and_no_lateral_acceleration() -> None:
    ref = np.stack([12.0 * T, 0 * T, 0 * T], axis=1)[None]
    s = simulate(ref, _ego(8.0))
    # First step: LQR command u_a = -(10/11)(8 - 12) = 40/11, lagged by dt / (dt + 0.2) = 1/3.
    assert s[0, 1, 5] == pytest.approx(40 / 33, rel=1e-6)
    # Euler step: speed takes the new acceleration, position moves with the current speed.
    assert s[0, 1, 3] == pytest.approx(8.0 + 0.1 * 40 / 33, rel=1e-6)
    assert s[0, 1, 0] == pytest.approx(0.8)
    assert np.all(s[0, :, 6] == 0.0)
    assert np.all(s[0, 1:, 4] == 0.0)


def test_reference_from_trajectory_prepends_ego_and_interpolates_in_global_frame() -> None:
    scene = straight_road_scene(
        ego_state=np.array([100.0, 50.0, np.pi / 2, 5.0, 0, 0, 0]),
    )
    poses = np.stack([np.arange(1, 9) * 2.5, np.zeros(8), np.zeros(8)], axis=1)
    ref = reference_from_trajectory(scene, Trajectory(poses))
    assert ref.shape == (41, 3)
    np.testing.assert_allclose(ref[0], [100.0, 50.0, np.pi / 2])
    np.testing.assert_allclose(ref[5], [100.0, 52.5, np.pi / 2], atol=1e-12)
    np.testing.assert_allclose(ref[2], [100.0, 51.0, np.pi / 2], atol=1e-12)


def test_heading_interpolation_unwraps_across_pi() -> None:
    scene = straight_road_scene(ego_state=np.array([0.0, 0.0, np.pi - 0.05, 5.0, 0, 0, 0]))
    poses = np.zeros((8, 3))
    poses[:, 0] = np.arange(1, 9)
    poses[:, 2] = 0.1 * np.arange(1, 9)  # the global heading crosses +pi
    ref = reference_from_trajectory(scene, Trajectory(poses))
    assert np.all(np.diff(ref[:, 2]) > 0)
    assert ref[5, 2] == pytest.approx(np.pi + 0.05)


def test_object_interpolation_quirks() -> None:
    scene = straight_road_scene(
        objects=[ObjectSpec("a", "vehicle", 10, 0, vx=2.0), ObjectSpec("b", "vehicle", 50, 0)]
    )
    present = scene.object_present.copy()
    present[:, 1] = False
    present[3, 1] = True  # "b" seen once (at 1.5 s): present everywhere with that box
    present[:2, 0] = False  # "a" first seen at 1.0 s: absent before
    import dataclasses

    scene = dataclasses.replace(scene, object_present=present)
    obs = interpolate_objects(scene)
    assert obs.present[:, 1].all()
    assert not obs.present[:10, 0].any() and obs.present[10:, 0].all()
    np.testing.assert_allclose(obs.boxes[13, 0, 0], 10 + 2.0 * 1.3)
    np.testing.assert_allclose(obs.first_velocity[0], [2.0, 0.0])


def test_history_drops_the_last_sample() -> None:
    h = interpolate_history(straight_road_scene(ego_speed=10.0))
    assert len(h) == 14
    np.testing.assert_allclose(h[:, 0], 10.0 * (-1.5 + 0.1 * np.arange(14)), atol=1e-9)


def _explicit_lateral(e, psi, d, v, a, kap, cfg, wheel_base):
    """Reference: compose the H per-step matrices of the spec literally and solve the one-step LQR."""
    from superad_eval.geometry import wrap_angle

    dt, h = cfg.dt, cfg.tracking_horizon
    vk = v + a * dt * np.arange(h)
    big_a, big_b, g = np.eye(3), np.zeros(3), np.zeros(3)
    for k in range(h):
        ak = np.array([[1, vk[k] * dt, 0], [0, 1, vk[k] * dt / wheel_base], [0, 0, 1]])
        big_a, big_b, g = (
            ak @ big_a,
            ak @ big_b + np.array([0, 0, dt]),
            ak @ g + np.array([0, -vk[k] * kap[k] * dt, 0]),
        )
    x = big_a @ np.array([e, psi, d]) + g
    x[1], x[2] = wrap_angle(x[1]), wrap_angle(x[2])
    q = np.diag(cfg.q_lateral)
    bm = big_b[:, None]
    return float((-np.linalg.inv(bm.T @ q @ bm + cfg.r_lateral) @ bm.T @ q @ x)[0])


def test_lateral_lqr_closed_form_matches_explicit_composition() -> None:
    from superad_eval.simulation import _curvature_window_sums, _lateral_command

    cfg = SimulatorConfig()
    rng = np.random.default_rng(0)
    curv = rng.normal(size=(1, 40)) * 0.05
    sums = _curvature_window_sums(curv, cfg.tracking_horizon)
    for i in (0, 7, 29, 30, 35, 39):  # windows before, at and after the padding starts
        ref_idx = min(i + 10, 39)
        kap = np.array([curv[0, min(i + k, ref_idx)] for k in range(10)])
        e, psi, d, a = rng.normal(size=4)
        v = abs(rng.normal()) * 5
        want = _explicit_lateral(e, psi, d, v, a, kap, cfg, 3.089)
        got = _lateral_command(
            np.array([e]), np.array([psi]), np.array([d]), np.array([v]), np.array([a]),
            tuple(s[:, i] for s in sums), cfg, 3.089,
        )[0]  # fmt: skip
        assert got == pytest.approx(want, rel=1e-9, abs=1e-12)


def test_profile_fit_matches_regularised_least_squares_by_pinv() -> None:
    # The spec's jerk penalty (true first differences); NAVSIM's as-built matrix is pinned in
    # test_navsim_mode.py.
    cfg = SimulatorConfig(mode=EvalMode.SPEC)
    rng = np.random.default_rng(1)
    steps = np.cumsum(rng.uniform(0.3, 1.2, size=40))
    head = np.cumsum(rng.normal(0, 0.02, size=41))
    xy = np.zeros((41, 2))
    for k in range(40):
        xy[k + 1] = xy[k] + (steps[k] - (steps[k - 1] if k else 0)) * np.array(
            [np.cos(head[k]), np.sin(head[k])]
        )
    poses = np.concatenate([xy, head[:, None]], axis=1)[None]
    vel, kappa = fit_profiles(poses, cfg)
    n, dt = 40, 0.1
    a = np.zeros((2 * n, n))
    for k in range(n):
        row = np.concatenate([[1.0], np.where(np.arange(n - 1) < k, dt, 0.0)]) * dt
        a[2 * k], a[2 * k + 1] = row * np.cos(head[k]), row * np.sin(head[k])
    y = np.diff(xy, axis=0).reshape(-1)
    dmat = np.zeros((n - 2, n))
    for j in range(n - 2):
        dmat[j, j + 1], dmat[j, j + 2] = -1.0, 1.0
    sol = np.linalg.pinv(a.T @ a + 1e-4 * dmat.T @ dmat) @ a.T @ y
    v_ref = sol[0] + np.concatenate([[0.0], np.cumsum(sol[1:] * dt)])
    np.testing.assert_allclose(vel[0], v_ref, rtol=1e-8, atol=1e-9)
    b = np.zeros((n, n))
    for k in range(n):
        b[k] = np.concatenate([[1.0], np.where(np.arange(n - 1) < k, dt, 0.0)]) * dt * v_ref[k]
    reg = np.diag(np.concatenate([[1e-10], np.full(n - 1, 1e-2)]))
    dth = np.angle(np.exp(1j * np.diff(head)))
    solk = np.linalg.pinv(b.T @ b + reg) @ b.T @ dth
    k_ref = solk[0] + np.concatenate([[0.0], np.cumsum(solk[1:] * dt)])
    np.testing.assert_allclose(kappa[0], k_ref, rtol=1e-6, atol=1e-9)
