"""The SceneSample of docs/contracts.md ("A scene sample"): what a scene source yields per token."""

from __future__ import annotations

from dataclasses import dataclass, field, fields
from typing import Any

import numpy as np

from superad_contracts.layout import AGENT_BOX_DIM, EGO_STATUS_DIM, NUM_POSES, POSE_DIM

#: The array fields with their dtype; shapes are checked against each other in ``validate``.
ARRAY_FIELDS: dict[str, np.dtype] = {
    "images": np.dtype(np.uint8),
    "intrinsics": np.dtype(np.float32),
    "cam_to_ego": np.dtype(np.float32),
    "bev_semantic": np.dtype(np.int64),
    "bev_visibility": np.dtype(np.float32),
    "agent_boxes": np.dtype(np.float32),
    "agent_mask": np.dtype(np.bool_),
    "agent_labels": np.dtype(np.int64),
    "map_polylines": np.dtype(np.float32),
    "map_labels": np.dtype(np.int64),
    "map_mask": np.dtype(np.bool_),
    "trajectory": np.dtype(np.float32),
    "lane_follow": np.dtype(np.bool_),
    "ego_status": np.dtype(np.float32),
}


@dataclass(frozen=True, eq=False)
class SceneSample:
    """One scene token's model inputs and targets; every array is in the ego frame of the t = 0 pose.

    Ego frame: x forward, y left, origin at the rear axle, headings in radians. ``N`` cameras of
    ``H_img x W_img`` pixels, ``(H, W)`` the BEV grid of the config, ``E`` map elements of ``P`` points.
    """

    token: str
    """Unique scene token."""
    split: str
    """One of navtrain, navval, navtest, navhard, navsafe."""
    images: np.ndarray
    """uint8 ``(N, H_img, W_img, 3)``: RGB of the current frame after degradations."""
    intrinsics: np.ndarray
    """float32 ``(N, 3, 3)``: pinhole K per camera (pixels)."""
    cam_to_ego: np.ndarray
    """float32 ``(N, 4, 4)``: camera frame (x right, y down, z forward; OpenCV) to ego frame."""
    bev_semantic: np.ndarray
    """int64 ``(H, W)``: BEV class per pixel (``BEV_CLASSES``), grid of docs/contracts.md."""
    bev_visibility: np.ndarray
    """float32 ``(H, W)`` in [0, 1]: how well the cameras show each BEV pixel (0 = occluded or out of
    view, 1 = clear line of sight in clear air); a target-side label for analysis, never a model input.
    NaN where the source has no such label (real logs)."""
    agent_boxes: np.ndarray
    """float32 ``(30, 5)``: (x, y, heading, length, width) in the ego frame; zero rows past the mask."""
    agent_mask: np.ndarray
    """bool ``(30,)``: which rows are real agents (vehicles and pedestrians, nearest first)."""
    agent_labels: np.ndarray
    """int64 ``(30,)``: 0 vehicle, 1 pedestrian (0 on padding rows)."""
    map_polylines: np.ndarray
    """float32 ``(E, P, 2)``: ego-frame (x, y) points of road boundaries and lane dividers, resampled to P."""
    map_labels: np.ndarray
    """int64 ``(E,)``: 0 road boundary, 1 lane divider."""
    map_mask: np.ndarray
    """bool ``(E,)``: which rows of ``map_polylines`` are real."""
    trajectory: np.ndarray
    """float32 ``(8, 3)``: expert future poses (x, y, heading) at t = 0.5 .. 4.0 s."""
    lane_follow: np.ndarray
    """bool ``(8,)``: M_gt, whether each future pose follows its lane centerline."""
    ego_status: np.ndarray
    """float32 ``(8,)``: command one-hot (left, straight, right, unknown), velocity (2), acceleration (2)."""
    metadata: dict[str, Any] = field(default_factory=dict)
    """Scenario type, weather, severity, log name, timestamp, stage / parent token, camera names, ..."""

    def validate(self, max_agents: int = 30) -> SceneSample:
        """Check dtypes and mutually consistent shapes; raise ValueError naming the bad field."""
        for name, dtype in ARRAY_FIELDS.items():
            value = getattr(self, name)
            if not isinstance(value, np.ndarray):
                raise TypeError(f"SceneSample.{name} must be a numpy array, got {type(value).__name__}")
            if value.dtype != dtype:
                raise ValueError(f"SceneSample.{name} has dtype {value.dtype}, expected {dtype}")
        n = self.images.shape[0]
        expected = {
            "images": (n, None, None, 3),
            "intrinsics": (n, 3, 3),
            "cam_to_ego": (n, 4, 4),
            "bev_semantic": (None, None),
            "bev_visibility": self.bev_semantic.shape,
            "agent_boxes": (max_agents, AGENT_BOX_DIM),
            "agent_mask": (max_agents,),
            "agent_labels": (max_agents,),
            "map_polylines": (None, None, 2),
            "map_labels": (self.map_polylines.shape[0],),
            "map_mask": (self.map_polylines.shape[0],),
            "trajectory": (NUM_POSES, POSE_DIM),
            "lane_follow": (NUM_POSES,),
            "ego_status": (EGO_STATUS_DIM,),
        }
        for name, shape in expected.items():
            got = getattr(self, name).shape
            if len(got) != len(shape) or any(s is not None and s != g for s, g in zip(shape, got)):
                raise ValueError(f"SceneSample.{name} has shape {got}, expected {shape} (None = any)")
        vis = self.bev_visibility[~np.isnan(self.bev_visibility)]
        if vis.size and (vis.min() < 0.0 or vis.max() > 1.0):
            raise ValueError(
                f"SceneSample.bev_visibility must lie in [0, 1] (or be NaN), got [{vis.min()}, {vis.max()}]"
            )
        return self

    def arrays(self) -> dict[str, np.ndarray]:
        """The array fields by name (for serialisation)."""
        return {f.name: getattr(self, f.name) for f in fields(self) if f.name in ARRAY_FIELDS}

    def equals(self, other: SceneSample) -> bool:
        """Exact equality of every field (bytes of arrays, token, split, metadata)."""
        if (self.token, self.split, self.metadata) != (other.token, other.split, other.metadata):
            return False
        return all(
            a.shape == b.shape and a.dtype == b.dtype and np.array_equal(a, b)
            for a, b in zip(self.arrays().values(), other.arrays().values())
        )
