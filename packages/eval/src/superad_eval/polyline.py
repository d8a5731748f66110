"""A planar polyline with arc-length parametrisation (numpy), for PDM-Closed's paths."""

from __future__ import annotations

import numpy as np


class Polyline:
    """Points (K, 2), K >= 2, with consecutive duplicates removed; arc length from the first point."""

    def __init__(self, points: np.ndarray) -> None:
        pts = np.asarray(points, dtype=np.float64)
        keep = np.concatenate([[True], np.linalg.norm(np.diff(pts, axis=0), axis=1) > 1e-9])
        pts = pts[keep]
        if len(pts) < 2:
            raise ValueError("Polyline: needs at least two distinct points")
        self.points = pts
        seg = np.diff(pts, axis=0)
        self.seg_len = np.linalg.norm(seg, axis=1)
        self.seg_heading = np.arctan2(seg[:, 1], seg[:, 0])
        self.s = np.concatenate([[0.0], np.cumsum(self.seg_len)])
        self._seg_start, self._seg_vec, self._seg_len_sq = pts[:-1], seg, self.seg_len**2

    @property
    def length(self) -> float:
        """Total arc length, m."""
        return float(self.s[-1])

    def interpolate(self, s: np.ndarray) -> np.ndarray:
        """Poses (..., 3) (x, y, heading of the segment) at arc lengths s (...,), clipped to the ends."""
        s = np.clip(np.asarray(s, dtype=np.float64), 0.0, self.length)
        i = np.clip(np.searchsorted(self.s, s, side="right") - 1, 0, len(self.seg_len) - 1)
        frac = (s - self.s[i]) / self.seg_len[i]
        xy = self.points[i] + frac[..., None] * (self.points[i + 1] - self.points[i])
        return np.concatenate([xy, self.seg_heading[i][..., None]], axis=-1)

    def _nearest(self, xy: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Nearest segment index, its parameter in [0, 1] and the distance, for points xy (..., 2).

        Written with elementwise products and plain indexing (no einsum / take_along_axis): this runs
        for every path of every PDM-Closed scene, where their per-call overhead dominated."""
        p = np.asarray(xy, dtype=np.float64)
        shape = p.shape[:-1]
        px, py = p.reshape(-1, 1, 2)[..., 0], p.reshape(-1, 1, 2)[..., 1]  # (M, 1)
        a, d = self._seg_start, self._seg_vec  # (K, 2)
        t = np.clip(((px - a[:, 0]) * d[:, 0] + (py - a[:, 1]) * d[:, 1]) / self._seg_len_sq, 0.0, 1.0)
        off_x = px - (a[:, 0] + t * d[:, 0])  # point minus its foot on segment k, (M, K)
        off_y = py - (a[:, 1] + t * d[:, 1])
        dist2 = off_x * off_x + off_y * off_y
        k = np.argmin(dist2, axis=-1)
        rows = np.arange(len(k))
        return k.reshape(shape), t[rows, k].reshape(shape), np.sqrt(dist2[rows, k]).reshape(shape)

    def project(self, xy: np.ndarray) -> np.ndarray:
        """Arc length (...,) of the nearest polyline point to each xy (..., 2)."""
        k, tk, _ = self._nearest(xy)
        return self.s[k] + tk * self.seg_len[k]

    def distance(self, xy: np.ndarray) -> np.ndarray:
        """Euclidean distance (...,) from each xy (..., 2) to the polyline."""
        return self._nearest(xy)[2]

    def offset(self, lateral: float) -> Polyline:
        """The polyline shifted `lateral` metres to the left of its direction (vertex bisector normals)."""
        if lateral == 0.0:
            return Polyline(self.points)
        h = self.seg_heading
        # Interior vertices use the mean direction of their two segments; unwrap so the mean is valid.
        hv = np.concatenate([[h[0]], h[:-1] + 0.5 * np.angle(np.exp(1j * (h[1:] - h[:-1]))), [h[-1]]])
        normal = np.stack([-np.sin(hv), np.cos(hv)], axis=1)
        return Polyline(self.points + lateral * normal)
