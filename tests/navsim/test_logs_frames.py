"""Log pickle parsing and frame conventions against hand-computed values."""

from __future__ import annotations

import pickle
from pathlib import Path

import numpy as np
import pytest

from superad_navsim.cameras import camera_to_ego, lidar_to_camera, load_image
from superad_navsim.fixture import FIXTURE_LOG, FIXTURE_SPLIT
from superad_navsim.geometry import quaternion_to_matrix, quaternion_yaw, yaw_quaternion
from superad_navsim.logs import parse_frame, read_log


def _frame(**over) -> dict:
    raw = {
        "token": "a" * 16,
        "timestamp": 1_000_000,
        "log_name": "log",
        "scene_token": "s",
        "map_location": "m",
        "roadblock_ids": ["1"],
        "traffic_lights": [(21, True)],
        "ego2global_translation": [100.0, 200.0, 0.0],
        "ego2global_rotation": yaw_quaternion(np.radians(30)),
        "ego_dynamic_state": [5.0, 0.1, 0.5, 0.0],
        "driving_command": [0, 0, 1, 0],
        "lidar2ego_translation": [1.5, 0.0, 1.8],
        "lidar2ego_rotation": [1.0, 0.0, 0.0, 0.0],
        "cams": {},
        "anns": {
            "gt_boxes": np.array([[10.0, 0.0, 0.8, 4.0, 2.0, 1.6, 0.25]]),
            "gt_names": np.array(["vehicle"]),
            "gt_velocity_3d": np.array([[3.0, 0.0, 0.0]]),
            "instance_tokens": ["i"],
            "track_tokens": ["t"],
        },
    }
    raw.update(over)
    return raw


def test_ego_pose_from_quaternion() -> None:
    f = parse_frame(_frame(), "x")
    assert np.allclose(f.ego_pose, [100.0, 200.0, np.radians(30)])
    assert np.allclose(
        f.ego2global[:2, :2],
        [[np.cos(np.pi / 6), -np.sin(np.pi / 6)], [np.sin(np.pi / 6), np.cos(np.pi / 6)]],
    )
    assert f.traffic_lights == (("21", True),)
    assert f.driving_command.tolist() == [0, 0, 1, 0]


def test_quaternion_matrix_matches_hand_rotation() -> None:
    # 90 degrees about +x: y -> z, z -> -y
    q = np.array([np.cos(np.pi / 4), np.sin(np.pi / 4), 0.0, 0.0])
    assert np.allclose(quaternion_to_matrix(q) @ [0, 1, 0], [0, 0, 1])
    assert np.allclose(quaternion_to_matrix(q) @ [0, 0, 1], [0, -1, 0])
    assert quaternion_yaw(yaw_quaternion(-2.0)) == pytest.approx(-2.0)


def test_bad_frames_name_the_field() -> None:
    raw = _frame()
    del raw["ego_dynamic_state"]
    with pytest.raises(ValueError, match=r"x: frame lacks keys \['ego_dynamic_state'\]"):
        parse_frame(raw, "x")
    with pytest.raises(ValueError, match="driving_command"):
        parse_frame(_frame(driving_command=[0, 2, 0, 0]), "x")
    bad = _frame()
    bad["anns"]["track_tokens"] = []
    with pytest.raises(ValueError, match="track_tokens"):
        parse_frame(bad, "x")


def test_read_log_rejects_a_non_list(tmp_path: Path) -> None:
    p = tmp_path / "log.pkl"
    p.write_bytes(pickle.dumps({"token": 1}))
    with pytest.raises(ValueError, match="holds a list of frame dicts"):
        read_log(p)
    p.write_bytes(b"not a pickle")
    with pytest.raises(ValueError, match="not a readable log pickle"):
        read_log(p)


def test_fixture_cameras_compose_lidar_and_sensor_frames(navsim_root: Path) -> None:
    frames = read_log(navsim_root / "navsim_logs" / FIXTURE_SPLIT / f"{FIXTURE_LOG}.pkl")
    f = frames[3]
    assert len(f.cameras) == 8
    cam = f.cameras["CAM_F0"]
    t = camera_to_ego(f, cam)
    # camera 0.5 m ahead of the lidar (1.5, 0, 1.8): origin at (2.0, 0, 1.8); optical axis = ego +x,
    # image x (right) = ego -y, image y (down) = ego -z
    assert np.allclose(t[:3, 3], [2.0, 0.0, 1.8])
    assert np.allclose(t[:3, :3], [[0, 0, 1], [-1, 0, 0], [0, -1, 0]], atol=1e-12)
    # a lidar point 10 m ahead of the camera (the lidar is turned 90 degrees: ego +x is lidar -y)
    p_lidar = np.array([0.0, -10.5, 0.0, 1.0])
    p_cam = lidar_to_camera(cam) @ p_lidar
    assert np.allclose(p_cam[:3], [0.0, 0.0, 10.0], atol=1e-9)
    uvw = cam.intrinsics @ p_cam[:3]
    assert np.allclose(uvw[:2] / uvw[2], [80.0, 45.0])
    left = camera_to_ego(f, f.cameras["CAM_L0"])  # yaw 55 degrees: optical axis turned left
    assert np.allclose(left[:3, 2], [np.cos(np.radians(55)), np.sin(np.radians(55)), 0.0])
    img = load_image(navsim_root / "sensor_blobs" / FIXTURE_SPLIT, cam)
    assert img.shape == (90, 160, 3) and img.dtype == np.uint8
