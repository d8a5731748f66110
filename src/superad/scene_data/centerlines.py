"""The L_center target: the map's vector lane centerlines as ego-frame segments (paper Eq. 6, in metres).

The scene's scoring scene holds every lane and lane connector near the ego with its centerline polyline
in the global frame (``superad_eval.MapPolygon.centerline``). Each polyline is moved into the t = 0 ego frame
(x forward, y left, origin at the rear axle) and cut into segments; segments whose bounding box comes within
``MARGIN_M`` of the BEV grid are kept, nearest to the ego first, zero-padded to a fixed count so samples
stack into a batch.
"""

from __future__ import annotations

import numpy as np

from superad_contracts import BEVGrid
from superad_eval import MapLayer, ScoringScene

MAX_SEGMENTS = 512
"""Segments kept per sample (the cpu world's scenes have 60-250 near the grid; the rest are far away)."""
MARGIN_M = 8.0
"""Segments this close to the grid rectangle are kept (a point planned near the border can be nearest
to a centerline just outside it)."""


def to_ego(points: np.ndarray, ego_state: np.ndarray) -> np.ndarray:
    """(..., 2) global points into the ego frame of ``ego_state`` (x, y, heading first)."""
    x0, y0, yaw = float(ego_state[0]), float(ego_state[1]), float(ego_state[2])
    c, s = np.cos(yaw), np.sin(yaw)
    d = np.asarray(points, dtype=np.float64) - (x0, y0)
    return np.stack([c * d[..., 0] + s * d[..., 1], -s * d[..., 0] + c * d[..., 1]], axis=-1)


def centerline_segments(
    scene: ScoringScene, grid: BEVGrid, max_segments: int = MAX_SEGMENTS
) -> tuple[np.ndarray, np.ndarray]:
    """float32 ``(max_segments, 2, 2)`` ego-frame segments (start, end) of the lane centerlines near the
    grid, nearest first, and bool ``(max_segments,)`` marking the real ones (no centerline: all False)."""
    parts = [
        to_ego(p.centerline, scene.ego_state)
        for p in scene.map_polygons
        if p.layer in (MapLayer.LANE, MapLayer.LANE_CONNECTOR) and p.centerline is not None
    ]
    segs = (
        np.concatenate([np.stack([q[:-1], q[1:]], axis=1) for q in parts]) if parts else np.zeros((0, 2, 2))
    )
    lo, hi = segs.min(axis=1), segs.max(axis=1)  # (S, 2) bounding boxes
    near = (
        (hi[:, 0] >= grid.x_min - MARGIN_M)
        & (lo[:, 0] <= grid.x_max + MARGIN_M)
        & (hi[:, 1] >= grid.y_min - MARGIN_M)
        & (lo[:, 1] <= grid.y_max + MARGIN_M)
    )
    segs = segs[near]
    order = np.argsort(point_segment_distance(np.zeros((1, 2)), segs)[0], kind="stable")[:max_segments]
    out = np.zeros((max_segments, 2, 2), np.float32)
    mask = np.zeros(max_segments, bool)
    out[: len(order)] = segs[order]
    mask[: len(order)] = True
    return out, mask


def point_segment_distance(points: np.ndarray, segs: np.ndarray) -> np.ndarray:
    """(N, S) distance of each point (N, 2) to each segment (S, 2, 2), numpy (for selection)."""
    a, b = segs[None, :, 0], segs[None, :, 1]
    ab = b - a
    ap = points[:, None] - a
    t = np.clip((ap * ab).sum(-1) / np.maximum((ab * ab).sum(-1), 1e-12), 0.0, 1.0)
    return np.linalg.norm(ap - t[..., None] * ab, axis=-1)
