"""Rigid transforms of NAVSIM's logs: (w, x, y, z) quaternions, 4x4 poses and SE(2) poses.

Quaternions are stored as OpenScene writes them (pyquaternion order, scalar first). SE(2) poses are
`(x, y, heading)`, headings in radians counter-clockwise from +x.
"""

from __future__ import annotations

import numpy as np


def normalize_angle(angle: np.ndarray | float) -> np.ndarray:
    """Angles wrapped into [-pi, pi)."""
    return (np.asarray(angle, dtype=np.float64) + np.pi) % (2.0 * np.pi) - np.pi


def quaternion_to_matrix(q: np.ndarray) -> np.ndarray:
    """3x3 rotation matrix of a (w, x, y, z) quaternion (normalised first)."""
    q = np.asarray(q, dtype=np.float64)
    norm = float(np.linalg.norm(q))
    if q.shape != (4,) or not np.isfinite(norm) or norm < 1e-9:
        raise ValueError(f"not a (w, x, y, z) rotation quaternion: {q.tolist()}")
    w, x, y, z = q / norm
    return np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
            [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
            [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)],
        ]
    )


def quaternion_yaw(q: np.ndarray) -> float:
    """Yaw (rotation about +z) of a (w, x, y, z) quaternion: pyquaternion's `yaw_pitch_roll[0]`,
    which NAVSIM takes as the ego heading."""
    w, x, y, z = np.asarray(q, dtype=np.float64) / np.linalg.norm(q)
    return float(np.arctan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z)))


def yaw_quaternion(yaw: float) -> np.ndarray:
    """The (w, x, y, z) quaternion of a pure rotation by `yaw` about +z."""
    return np.array([np.cos(yaw / 2.0), 0.0, 0.0, np.sin(yaw / 2.0)])


def pose_matrix(rotation: np.ndarray, translation: np.ndarray) -> np.ndarray:
    """4x4 homogeneous transform from a 3x3 rotation (or a (w, x, y, z) quaternion) and a translation."""
    rotation = np.asarray(rotation, dtype=np.float64)
    out = np.eye(4)
    out[:3, :3] = quaternion_to_matrix(rotation) if rotation.shape == (4,) else rotation
    out[:3, 3] = np.asarray(translation, dtype=np.float64).reshape(3)
    return out


def se2_to_local(poses: np.ndarray, origin: np.ndarray) -> np.ndarray:
    """Global `(..., 3)` SE(2) poses expressed in the frame of the global pose `origin` (3,)."""
    poses = np.asarray(poses, dtype=np.float64)
    c, s = np.cos(origin[2]), np.sin(origin[2])
    dx, dy = poses[..., 0] - origin[0], poses[..., 1] - origin[1]
    return np.stack([c * dx + s * dy, -s * dx + c * dy, normalize_angle(poses[..., 2] - origin[2])], axis=-1)


def se2_to_global(poses: np.ndarray, origin: np.ndarray) -> np.ndarray:
    """Poses `(..., 3)` given in the frame of the global pose `origin` (3,), expressed globally."""
    poses = np.asarray(poses, dtype=np.float64)
    c, s = np.cos(origin[2]), np.sin(origin[2])
    x = origin[0] + c * poses[..., 0] - s * poses[..., 1]
    y = origin[1] + s * poses[..., 0] + c * poses[..., 1]
    return np.stack([x, y, normalize_angle(poses[..., 2] + origin[2])], axis=-1)


def points_to_local(points: np.ndarray, origin: np.ndarray) -> np.ndarray:
    """Global `(..., 2)` points in the frame of the global pose `origin` (3,)."""
    points = np.asarray(points, dtype=np.float64)
    c, s = np.cos(origin[2]), np.sin(origin[2])
    dx, dy = points[..., 0] - origin[0], points[..., 1] - origin[1]
    return np.stack([c * dx + s * dy, -s * dx + c * dy], axis=-1)


def rotate_vectors(vectors: np.ndarray, angle: float) -> np.ndarray:
    """`(..., 2)` vectors rotated counter-clockwise by `angle`."""
    vectors = np.asarray(vectors, dtype=np.float64)
    c, s = np.cos(angle), np.sin(angle)
    return np.stack(
        [c * vectors[..., 0] - s * vectors[..., 1], s * vectors[..., 0] + c * vectors[..., 1]], -1
    )
