"""Camera images and calibration of a NAVSIM frame: JPEGs under sensor_blobs, frames composed to ego."""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np

from superad_navsim.geometry import pose_matrix
from superad_navsim.logs import CameraRecord, LogFrame


def load_image(sensor_dir: str | Path, camera: CameraRecord) -> np.ndarray:
    """uint8 (H, W, 3) RGB of one camera (NAVSIM reads them with PIL, also RGB)."""
    path = Path(sensor_dir) / camera.data_path
    if not path.is_file():
        raise FileNotFoundError(f"{camera.name} image not found: {path}")
    bgr = cv2.imread(str(path), cv2.IMREAD_COLOR)
    if bgr is None:
        raise ValueError(f"{path}: not a readable image")
    return cv2.cvtColor(bgr, cv2.COLOR_BGR2RGB)


def camera_to_lidar(camera: CameraRecord) -> np.ndarray:
    """float64 (4, 4): camera (x right, y down, z forward) -> lidar."""
    return pose_matrix(camera.sensor2lidar_rotation, camera.sensor2lidar_translation)


def camera_to_ego(frame: LogFrame, camera: CameraRecord) -> np.ndarray:
    """float64 (4, 4): camera -> ego (rear axle): lidar2ego composed with sensor2lidar."""
    return frame.lidar2ego @ camera_to_lidar(camera)


def lidar_to_camera(camera: CameraRecord) -> np.ndarray:
    """float64 (4, 4): lidar -> camera, the inverse of sensor2lidar (what projects lidar points)."""
    return np.linalg.inv(camera_to_lidar(camera))
