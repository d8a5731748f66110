"""Distance to the nearest lane-centerline pixel, the target map of L_center (paper Eq. 6)."""

from __future__ import annotations

import cv2
import numpy as np

from superad_contracts import BEV_CLASSES

CENTERLINE_CLASS = BEV_CLASSES.index("centerline")
"""Index of the centerline class in the BEV semantic raster (contracts.md)."""


def centerline_distance_map(
    bev_semantic: np.ndarray, resolution: float, centerline_class: int = CENTERLINE_CLASS
) -> np.ndarray:
    """(H, W) float32 metres from each pixel centre to the nearest centerline pixel centre.

    Exact Euclidean distance transform (cv2.DIST_L2 with DIST_MASK_PRECISE) of the raster's centerline
    class, scaled by `resolution` (metres per pixel). Centerline pixels are 0. A raster without any
    centerline pixel gives an all-NaN map: there is no lane to follow, and L_center skips such samples.
    """
    sem = np.asarray(bev_semantic)
    if sem.ndim != 2:
        raise ValueError(f"centerline_distance_map: bev_semantic must be (H, W), got shape {sem.shape}")
    if not np.issubdtype(sem.dtype, np.integer):
        raise TypeError(f"centerline_distance_map: bev_semantic must hold integer classes, got {sem.dtype}")
    if not resolution > 0:
        raise ValueError(f"centerline_distance_map: resolution must be > 0, got {resolution}")
    on_line = sem == centerline_class
    if not on_line.any():
        return np.full(sem.shape, np.nan, dtype=np.float32)
    # distanceTransform measures the distance to the nearest zero pixel, so the centerline is the zero set.
    src = np.where(on_line, 0, 255).astype(np.uint8)
    dist = cv2.distanceTransform(src, cv2.DIST_L2, cv2.DIST_MASK_PRECISE)
    return (dist * np.float32(resolution)).astype(np.float32)
