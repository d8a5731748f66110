"""Vectorised planar geometry: angle wrapping, frame changes, oriented boxes and their overlap tests."""

from __future__ import annotations

import numpy as np

from superad_eval.config import EvalMode, VehicleParameters


def wrap_angle(a: np.ndarray | float) -> np.ndarray:
    """Angles mapped to [-pi, pi)."""
    return (np.asarray(a) + np.pi) % (2.0 * np.pi) - np.pi


def relative_to_global(origin: np.ndarray, poses: np.ndarray) -> np.ndarray:
    """Poses (..., 3) in the frame of `origin` (x, y, heading) expressed in the global frame."""
    c, s = np.cos(origin[2]), np.sin(origin[2])
    out = np.empty_like(poses, dtype=np.float64)
    out[..., 0] = origin[0] + c * poses[..., 0] - s * poses[..., 1]
    out[..., 1] = origin[1] + s * poses[..., 0] + c * poses[..., 1]
    out[..., 2] = origin[2] + poses[..., 2]
    return out


def global_to_relative(origin: np.ndarray, poses: np.ndarray) -> np.ndarray:
    """Global poses (..., 3) expressed in the frame of `origin` (x, y, heading)."""
    c, s = np.cos(origin[2]), np.sin(origin[2])
    dx, dy = poses[..., 0] - origin[0], poses[..., 1] - origin[1]
    out = np.empty_like(poses, dtype=np.float64)
    out[..., 0] = c * dx + s * dy
    out[..., 1] = -s * dx + c * dy
    out[..., 2] = wrap_angle(poses[..., 2] - origin[2])
    return out


def box_corners(
    x: np.ndarray, y: np.ndarray, h: np.ndarray, half_l: np.ndarray, half_w: np.ndarray
) -> np.ndarray:
    """Corners (..., 4, 2) of oriented boxes in the order FL, RL, RR, FR (nuPlan's ego-box order)."""
    c, s = np.cos(h), np.sin(h)
    lon = np.array([1.0, -1.0, -1.0, 1.0])
    lat = np.array([1.0, 1.0, -1.0, -1.0])
    hl = np.asarray(half_l)[..., None] * lon
    hw = np.asarray(half_w)[..., None] * lat
    cx = np.asarray(x)[..., None] + c[..., None] * hl - s[..., None] * hw
    cy = np.asarray(y)[..., None] + s[..., None] * hl + c[..., None] * hw
    return np.stack([cx, cy], axis=-1)


def ego_centers(states: np.ndarray, vehicle: VehicleParameters) -> np.ndarray:
    """Box centres (..., 2) of rear-axle states (..., >=3)."""
    d = vehicle.rear_axle_to_center
    return np.stack(
        [states[..., 0] + d * np.cos(states[..., 2]), states[..., 1] + d * np.sin(states[..., 2])], axis=-1
    )


def ego_corners(states: np.ndarray, vehicle: VehicleParameters) -> np.ndarray:
    """Ego box corners (..., 4, 2), order FL, RL, RR, FR, from rear-axle states (..., >=3)."""
    c = ego_centers(states, vehicle)
    shape = states.shape[:-1]
    return box_corners(
        c[..., 0],
        c[..., 1],
        states[..., 2],
        np.full(shape, vehicle.half_length),
        np.full(shape, vehicle.half_width),
    )


def _axes(corners: np.ndarray) -> np.ndarray:
    """The two edge normals (..., 2, 2) of rectangles given by their 4 corners (..., 4, 2)."""
    e0 = corners[..., 1, :] - corners[..., 0, :]
    e1 = corners[..., 2, :] - corners[..., 1, :]
    return np.stack([e0, e1], axis=-2)


def rectangles_intersect(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Whether rectangles a (..., 4, 2) and b (..., 4, 2) (broadcast) overlap or touch.

    Separating-axis test on the four edge directions: two convex polygons are disjoint exactly when
    their projections on one of these axes are disjoint, so this equals shapely's `intersects` for
    rectangles (touching counts), without building GEOS geometries.
    """
    a, b = np.broadcast_arrays(a, b)
    axes = np.concatenate([_axes(a), _axes(b)], axis=-2)  # (..., 4, 2)
    pa = np.einsum("...kd,...jd->...kj", axes, a)  # (..., 4 axes, 4 corners)
    pb = np.einsum("...kd,...jd->...kj", axes, b)
    # Relative slack so that rounding on exactly touching boxes does not flip the answer.
    eps = 1e-9 * (1.0 + np.abs(pa).max(axis=-1))
    separated = (pa.max(axis=-1) < pb.min(axis=-1) - eps) | (pb.max(axis=-1) < pa.min(axis=-1) - eps)
    return ~separated.any(axis=-1)


def relative_angle(
    heading: np.ndarray, origin_xy: np.ndarray, target_xy: np.ndarray, mode: EvalMode = EvalMode.SPEC
) -> np.ndarray:
    """Angle in [0, pi] between the heading unit vector at origin and the direction origin -> target.

    NAVSIM (nuPlan `get_agent_relative_angle`): the direction is normalised first, dotted with the
    heading vector and passed to an unclipped `arccos`, so a dot product that rounds past +-1 (a target
    exactly on the heading line) gives NaN, which is neither ahead (< 30 deg) nor behind (> 150 deg).
    SPEC clips the cosine to [-1, 1]. Both give NaN for a target exactly at the origin (no direction).
    """
    if mode == EvalMode.NAVSIM:
        return _nuplan_relative_angle(heading, origin_xy, target_xy)
    d = np.asarray(target_xy, dtype=np.float64) - origin_xy
    norm = np.hypot(d[..., 0], d[..., 1])
    with np.errstate(invalid="ignore", divide="ignore"):
        cosang = (np.cos(heading) * d[..., 0] + np.sin(heading) * d[..., 1]) / norm
    return np.arccos(np.clip(cosang, -1.0, 1.0))


def _nuplan_relative_angle(heading: np.ndarray, origin_xy: np.ndarray, target_xy: np.ndarray) -> np.ndarray:
    """nuPlan's operations per element (`np.linalg.norm` and `np.dot` on 2-vectors go through BLAS,
    whose rounding differs from elementwise numpy), so NaNs fall exactly where nuPlan's do. The
    scorer calls this only on actual contacts, so the loop is cheap."""
    h = np.asarray(heading, dtype=np.float64)
    o = np.asarray(origin_xy, dtype=np.float64)
    t = np.asarray(target_xy, dtype=np.float64)
    shape = np.broadcast_shapes(h.shape, o.shape[:-1], t.shape[:-1])
    h = np.broadcast_to(h, shape).reshape(-1)
    o = np.broadcast_to(o, (*shape, 2)).reshape(-1, 2)
    t = np.broadcast_to(t, (*shape, 2)).reshape(-1, 2)
    out = np.empty(len(h))
    with np.errstate(invalid="ignore", divide="ignore"):
        for i in range(len(h)):
            agent = np.array([t[i, 0] - o[i, 0], t[i, 1] - o[i, 1]])
            ego = np.array([np.cos(h[i]), np.sin(h[i])])
            out[i] = np.arccos(np.dot(ego, agent / np.linalg.norm(agent)))
    return out.reshape(shape)
