"""The per-scene steps of scoring that now run for a whole batch of scenes (history comfort, EC pairs,
history interpolation) give every scene the very floats of its own call, bit for bit, on random
inputs; the old per-scene forms are written out here as the references."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from superad_eval.comfort import (
    _ec_features,
    extended_comfort,
    extended_comfort_batch,
    extended_comfort_rms,
    extended_comfort_rms_batch,
    history_comfort,
)
from superad_eval.config import ScorerConfig, SimulatorConfig
from superad_eval.interpolation import interpolate_histories, interpolate_history
from superad_eval.scorer import padded_history_comfort, padded_history_comfort_batch


def _random_states(rng: np.random.Generator, shape: tuple[int, ...], scale: float) -> np.ndarray:
    """States (..., n, 11) with smooth-ish columns and headings that wrap, so unwrap and the
    comfort bounds both see edge cases."""
    st = rng.normal(scale=scale, size=shape + (11,))
    st[..., 2] = np.cumsum(rng.normal(scale=0.8, size=shape), axis=-1)
    return st


def _ec_rms_one_pair(current: np.ndarray, previous: np.ndarray, time_gap: float, dt: float) -> list[float]:
    """`extended_comfort_rms` as written before the batch form: one (2, n - s) call per pair."""
    s = int(round(time_gap / dt))
    n = current.shape[0]
    both = _ec_features(np.stack([current[: n - s], previous[s:]]), dt)
    return [float(np.sqrt(np.mean((f[0] - f[1]) ** 2))) for f in both]


@pytest.mark.parametrize("scale", [0.05, 0.5, 3.0])
def test_extended_comfort_batch_equals_one_pair_at_a_time(scale: float) -> None:
    rng = np.random.default_rng(int(scale * 100))
    e = 48
    cur, prev = _random_states(rng, (e, 41), scale), _random_states(rng, (e, 41), scale)
    gaps = rng.choice([0.5, 0.5, 0.3, 0.1, 0.54], size=e)
    for i in range(e // 2):  # the previous plan continues into the current one: these pairs can pass
        s = int(round(gaps[i] / 0.1))
        prev[i, s:] = cur[i, : 41 - s] + rng.normal(scale=1e-3, size=(41 - s, 11))
    got = extended_comfort_rms_batch(cur, prev, gaps, 0.1)
    want = np.array([_ec_rms_one_pair(c, p, g, 0.1) for c, p, g in zip(cur, prev, gaps)])
    assert got.tobytes() == want.tobytes()
    assert [list(extended_comfort_rms(c, p, g)) for c, p, g in zip(cur, prev, gaps)] == want.tolist()
    ec = extended_comfort_batch(cur, prev, gaps, 0.1)
    assert ec.tolist() == [extended_comfort(c, p, g) for c, p, g in zip(cur, prev, gaps)]
    if scale == 0.05:
        assert 0.0 < ec.mean() < 1.0
    with pytest.raises(ValueError, match="outside"):
        extended_comfort_rms_batch(cur[:2], prev[:2], np.array([0.5, 0.55]), 0.1)


def _padded_one_call(states: np.ndarray, history: np.ndarray, cfg: ScorerConfig) -> np.ndarray:
    """`padded_history_comfort` as written before: one (P, H + T) `history_comfort` call."""
    hist = np.broadcast_to(history, (states.shape[0],) + history.shape)
    padded = np.concatenate([hist, states], axis=1)
    return history_comfort(padded, cfg.simulator.dt, cfg.vehicle.rear_axle_to_center)


def test_history_comfort_batch_equals_one_call_per_scene() -> None:
    rng = np.random.default_rng(7)
    cfg = ScorerConfig()
    # (P, H) per call: mostly single proposals with the usual 13-sample history, some other shapes.
    shapes = [(1, 13)] * 20 + [(1, 0), (3, 13), (3, 13), (1, 5)]
    # Every other call calm enough to pass HC, the rest far beyond its bounds.
    scales = [0.002 if i % 2 else rng.uniform(0.2, 2.0) for i in range(len(shapes))]
    states = [_random_states(rng, (p, 41), 0.6) * c for (p, _), c in zip(shapes, scales)]
    histories = [_random_states(rng, (h,), 0.6) * c for (_, h), c in zip(shapes, scales)]
    for h in histories:
        h[:, 7:] = 0.0
    got = padded_history_comfort_batch(states, histories, cfg)
    for st, h, g in zip(states, histories, got):
        want = _padded_one_call(st, h, cfg)
        assert g.dtype == want.dtype and g.shape == want.shape and g.tobytes() == want.tobytes()
        assert g.tobytes() == padded_history_comfort(st, h, cfg).tobytes()
    flags = np.concatenate(got)
    assert 0.0 < flags.mean() < 1.0  # both outcomes occur

    # The filter outputs themselves, not just the flags: every rounded signal of each scene.
    from superad_eval.comfort import _center_ax, _sg

    padded = np.stack([np.concatenate([h, st[0]], axis=0) for st, h in zip(states[:20], histories[:20])])
    ax = _center_ax(padded, cfg.vehicle.rear_axle_to_center)
    batched = _sg(ax[:, None], 8, 2)[:, 0]
    for r in range(20):
        assert batched[r].tobytes() == _sg(ax[r : r + 1], 8, 2)[0].tobytes()


def test_interpolated_histories_equal_one_scene_at_a_time() -> None:
    from superad_eval.handbuilt import demo_scenes

    scenes = list(demo_scenes(8, seed=5, n_agents=4).values())
    rng = np.random.default_rng(3)
    varied = []
    for i, s in enumerate(scenes):
        past = s.past_ego_states.copy()
        past[:, 2] += rng.choice([0.0, 3.1, -3.1]) * np.arange(len(past))  # headings that wrap
        past[:, 3:] += rng.normal(size=past[:, 3:].shape)
        varied.append(dataclasses.replace(s, token=f"v{i}", past_ego_states=past))
    s = scenes[0]
    varied.append(dataclasses.replace(s, token="short", past_ego_states=s.past_ego_states[-2:],
                                      past_times_s=s.past_times_s[-2:]))  # fmt: skip
    varied.append(dataclasses.replace(s, token="one", past_ego_states=s.past_ego_states[-1:],
                                      past_times_s=s.past_times_s[-1:]))  # fmt: skip
    times = s.past_times_s.copy()
    times[0] -= 0.05
    varied.append(dataclasses.replace(s, token="odd-times", past_times_s=times))
    got = interpolate_histories(varied, 0.1)
    for sc, g in zip(varied, got):
        want = interpolate_history(sc, 0.1)
        assert g.dtype == want.dtype and g.shape == want.shape and g.tobytes() == want.tobytes(), sc.token
    assert got[0].shape[0] >= 10 and got[-2].shape == (0, 7)


def _assert_equals_per_scene_construction(got, scene, scene_map) -> None:  # type: ignore[no-untyped-def]
    """`got` equals the observation built the former way: `interpolate_objects` of the scene alone,
    boxed by `to_scoring_observation`, objects on the t = 0 ego removed."""
    from superad_eval.config import VehicleParameters
    from superad_eval.geometry import ego_corners, rectangles_intersect
    from superad_eval.interpolation import interpolate_objects
    from superad_eval.observation import frames_of_steps, red_lights, to_scoring_observation

    so = to_scoring_observation(
        interpolate_objects(scene, 40, 0.1), red_lights(scene, scene_map, frames_of_steps(40, 0.1))
    )
    ego0 = ego_corners(scene.ego_state[None, :3], VehicleParameters())[0]
    overlap0 = so.present[0] & rectangles_intersect(so.corners[0], ego0[None])
    want = dataclasses.replace(so, present=so.present & ~overlap0[None])
    for f in dataclasses.fields(got):
        a, b = getattr(got, f.name), getattr(want, f.name)
        if f.name in ("ids", "red_geoms"):
            assert list(a) == list(b)
        else:
            assert a.dtype == b.dtype and a.shape == b.shape and a.tobytes() == b.tobytes(), (
                scene.token,
                f.name,
            )


def test_object_batch_of_joint_observations_equals_the_padded_copy() -> None:
    """`ObjectBatch.of` stacks the per-scene views of one `log_replay_observations` call without a
    copy; the arrays equal those padded from contiguous copies, and a mixed set still pads."""
    from superad_eval.config import VehicleParameters
    from superad_eval.handbuilt import demo_scenes
    from superad_eval.observation import ObjectBatch, log_replay_observations
    from superad_eval.scene_map import SceneMap

    scenes = list(demo_scenes(5, seed=2, n_agents=12).values())
    boxes = scenes[1].object_boxes.copy()
    boxes[:, 3, :3] = scenes[1].ego_state[:3]  # an object on the ego at t = 0: dropped from `present`
    scenes[1] = dataclasses.replace(scenes[1], object_boxes=boxes)
    maps = [SceneMap(s) for s in scenes]
    obs = log_replay_observations(scenes, maps, VehicleParameters(), 40, 0.1)
    # The scene-major batch equals the per-scene construction, also with objects missing in some
    # frames (the joint interpolation read scene-major).
    present = [sc.object_present.copy() for sc in scenes]
    present[2][3:, 5] = False
    present[4][:2, 0] = False
    holes = [dataclasses.replace(sc, object_present=pr) for sc, pr in zip(scenes, present)]
    for batch in (scenes, holes):
        got = log_replay_observations(batch, maps, VehicleParameters(), 40, 0.1)
        for scene, scene_map, o in zip(batch, maps, got):
            _assert_equals_per_scene_construction(o, scene, scene_map)
            assert o.corners.flags.c_contiguous and o.present.flags.c_contiguous
    assert not got[2].present[-1, 5] and got[0].velocities.flags.c_contiguous is False
    copies = [
        dataclasses.replace(
            o, **{k: np.array(getattr(o, k)) for k in ("corners", "centers", "radius", "present")}
        )
        for o in obs
    ]
    fields = ("corners", "centers", "radius", "present")
    for idx in (range(5), range(1, 4), range(2, 3)):
        view = ObjectBatch.of([obs[i] for i in idx])
        assert not view.corners.flags.writeable  # stacked without a copy
        padded = ObjectBatch.of([copies[i] for i in idx]) if len(idx) > 1 else None
        for k in fields:
            a = getattr(view, k)
            b = getattr(padded, k) if padded is not None else np.array(getattr(obs[idx[0]], k))[None]
            assert (
                a.dtype == b.dtype and a.shape == b.shape and np.ascontiguousarray(a).tobytes() == b.tobytes()
            )
    assert not obs[1].present[:, 3].any()
    mixed = ObjectBatch.of([obs[0], copies[1], obs[2]])
    assert mixed.corners.flags.writeable and mixed.corners[1].tobytes() == copies[1].corners.tobytes()


def _simulate_row_major(reference: np.ndarray, ego_state: np.ndarray) -> np.ndarray:
    """`simulation.simulate` as written before its column-major loop (default configs)."""
    from superad_eval.config import VehicleParameters
    from superad_eval.geometry import wrap_angle
    from superad_eval.simulation import _curvature_window_sums, _lateral_command, fit_profiles

    cfg, L = SimulatorConfig(), VehicleParameters().wheel_base
    p, n1, _ = reference.shape
    n, dt = n1 - 1, cfg.dt
    velocity, curvature = fit_profiles(reference, cfg)
    states = np.zeros((p, n1, 11))
    states[:, 0, :7] = ego_state
    b_lon = cfg.tracking_horizon * dt
    gain_lon = b_lon * cfg.q_longitudinal / (b_lon * b_lon * cfg.q_longitudinal + cfg.r_longitudinal)
    hzn = cfg.tracking_horizon
    ksums = _curvature_window_sums(curvature, hzn)
    sin_ref, cos_ref = np.sin(reference[:, :, 2]), np.cos(reference[:, :, 2])
    for i in range(n):
        s = states[:, i]
        v_ref = velocity[:, min(i + hzn, n - 1)]
        ref_pose = reference[:, i]
        dx, dy = s[:, 0] - ref_pose[:, 0], s[:, 1] - ref_pose[:, 1]
        e = -dx * sin_ref[:, i] + dy * cos_ref[:, i]
        psi = wrap_angle(s[:, 2] - ref_pose[:, 2])
        v = s[:, 3]
        stop = (v_ref <= cfg.stopping_velocity) & (v <= cfg.stopping_velocity)
        accel_cmd = np.where(stop, -cfg.stopping_gain * (v - v_ref), -gain_lon * (v - v_ref))
        kappa_i = tuple(k[:, i] for k in ksums)
        steer_rate_cmd = _lateral_command(e, psi, s[:, 7], v, accel_cmd, kappa_i, cfg, L)
        steer_rate_cmd = np.where(stop, 0.0, steer_rate_cmd)
        a_new = s[:, 5] + dt / (dt + cfg.accel_time_constant) * (accel_cmd - s[:, 5])
        delta = s[:, 7]
        ideal = delta + dt * steer_rate_cmd
        delta_tmp = delta + dt / (dt + cfg.steering_time_constant) * (ideal - delta)
        rate_new = (delta_tmp - delta) / dt
        nxt = states[:, i + 1]
        nxt[:, 0] = s[:, 0] + dt * v * np.cos(s[:, 2])
        nxt[:, 1] = s[:, 1] + dt * v * np.sin(s[:, 2])
        nxt[:, 2] = wrap_angle(s[:, 2] + dt * v * np.tan(delta) / L)
        nxt[:, 3] = v + dt * a_new
        nxt[:, 5] = a_new
        nxt[:, 7] = np.clip(delta + dt * rate_new, -cfg.max_steering_angle, cfg.max_steering_angle)
        nxt[:, 8] = rate_new
        nxt[:, 9] = nxt[:, 3] * np.tan(nxt[:, 7]) / L
        nxt[:, 10] = (nxt[:, 9] - s[:, 9]) / dt
    return states


def test_simulate_equals_the_row_major_loop_bit_for_bit() -> None:
    """Random references: cruising, stopping (the stopping controller), sharp turns past the steering
    limit and heading wraps, from one shared and from per-row ego states."""
    from superad_eval.simulation import simulate

    rng = np.random.default_rng(11)
    p = 60
    speed = np.where(
        rng.uniform(size=(p, 1)) < 0.3, rng.uniform(0.0, 0.3, (p, 1)), rng.uniform(1, 20, (p, 1))
    )
    yaw_rate = rng.normal(scale=0.6, size=(p, 1)) * (rng.uniform(size=(p, 1)) < 0.7)
    t = np.arange(41) * 0.1
    heading = rng.uniform(-np.pi, np.pi, (p, 1)) + yaw_rate * t + rng.normal(scale=0.02, size=(p, 41))
    step = speed[..., None] * 0.1 * np.stack([np.cos(heading), np.sin(heading)], axis=-1)
    xy = np.cumsum(step, axis=1) + rng.normal(scale=50.0, size=(p, 1, 2))
    reference = np.concatenate([xy, np.angle(np.exp(1j * heading))[..., None]], axis=-1)
    egos = np.concatenate([reference[:, 0], rng.normal(size=(p, 4))], axis=1)
    egos[:, 3] = speed[:, 0] + rng.normal(scale=0.5, size=p)
    for ego in (egos, egos[0]):
        got, want = simulate(reference, ego), _simulate_row_major(reference, ego)
        assert got.flags.c_contiguous and got.shape == want.shape
        assert got.tobytes() == want.tobytes()
    assert (np.abs(got[..., 7]) == SimulatorConfig().max_steering_angle).any()
    assert (got[:, 1:, 3] < 0.2).any()
