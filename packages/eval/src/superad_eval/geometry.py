"""Vectorised planar geometry: angle wrapping, frame changes, oriented boxes and their overlap tests."""

from __future__ import annotations

from dataclasses import dataclass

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
    """Corners (..., 4, 2) of oriented boxes in the order FL, RL, RR, FR (nuPlan's ego-box order).

    Corner k is (x + c lon_k L - s lat_k W, y + s lon_k L + c lat_k W) with lon = (1, -1, -1, 1),
    lat = (1, 1, -1, -1), evaluated left to right. A product with -L or -W is the negated product and
    x + (-a) is x - a in IEEE arithmetic, so the four products c L, s W, s L, c W and the two partial
    sums x +- c L, y +- s L give every corner with the same roundings as the per-corner formula,
    in a third of the work.
    """
    h = np.asarray(h, dtype=np.float64)
    return box_corners_cs(x, y, *cos_sin(h), half_l, half_w)


def box_corners_cs(
    x: np.ndarray, y: np.ndarray, c: np.ndarray, s: np.ndarray, half_l: np.ndarray, half_w: np.ndarray
) -> np.ndarray:
    """`box_corners` of headings given by their cosines c = cos(h) and sines s = sin(h)."""
    x, y, c, s, half_l, half_w = (np.asarray(v, dtype=np.float64) for v in (x, y, c, s, half_l, half_w))
    shape = np.broadcast_shapes(x.shape, y.shape, c.shape, s.shape, half_l.shape, half_w.shape)
    out = np.empty(shape + (4, 2))
    if out.size <= 8 * _CORNER_CHUNK:
        _box_corners_into(out, x, y, c, s, half_l, half_w)
        return out
    rows = shape[0]
    step = max(1, _CORNER_CHUNK // (out.size // (8 * rows)))
    # Large inputs go in row blocks: each temporary then stays small (a fresh large array costs a page
    # fault per 4 KiB, more than the arithmetic); every element gets the same operations.
    args = [np.broadcast_to(v, shape) for v in (x, y, c, s, half_l, half_w)]
    for lo in range(0, rows, step):
        _box_corners_into(out[lo : lo + step], *(v[lo : lo + step] for v in args))
    return out


def cos_sin(h: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """`np.cos(h), np.sin(h)` of float64 headings h. Where every row along axis 0 repeats row 0 bit for
    bit (objects holding their heading through all frames), they are evaluated on row 0 alone and
    broadcast (read-only): the same functions of the same values along the same strides."""
    if h.ndim >= 2 and h.shape[0] > 1:
        bits = h.view(np.int64)
        if (bits == bits[0]).all():
            return np.broadcast_to(np.cos(h[0]), h.shape), np.broadcast_to(np.sin(h[0]), h.shape)
    return np.cos(h), np.sin(h)


#: Boxes per block of `box_corners` on large inputs.
_CORNER_CHUNK = 4096


def _box_corners_into(
    out: np.ndarray,
    x: np.ndarray,
    y: np.ndarray,
    c: np.ndarray,
    s: np.ndarray,
    half_l: np.ndarray,
    half_w: np.ndarray,
) -> None:
    """`box_corners_cs` of broadcastable inputs written into `out` (..., 4, 2) of their broadcast shape."""
    cl, sw, sl, cw = c * half_l, s * half_w, s * half_l, c * half_w
    x_front, x_rear = x + cl, x - cl
    y_front, y_rear = y + sl, y - sl
    np.subtract(x_front, sw, out=out[..., 0, 0])  # FL
    np.subtract(x_rear, sw, out=out[..., 1, 0])  # RL
    np.add(x_rear, sw, out=out[..., 2, 0])  # RR
    np.add(x_front, sw, out=out[..., 3, 0])  # FR
    np.add(y_front, cw, out=out[..., 0, 1])
    np.add(y_rear, cw, out=out[..., 1, 1])
    np.subtract(y_rear, cw, out=out[..., 2, 1])
    np.subtract(y_front, cw, out=out[..., 3, 1])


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


def _max4(v: np.ndarray) -> np.ndarray:
    """Maximum over a last axis of length 4 (elementwise ufuncs: small-axis reductions are slow)."""
    return np.maximum(np.maximum(v[..., 0], v[..., 1]), np.maximum(v[..., 2], v[..., 3]))


def _min4(v: np.ndarray) -> np.ndarray:
    """Minimum over a last axis of length 4."""
    return np.minimum(np.minimum(v[..., 0], v[..., 1]), np.minimum(v[..., 2], v[..., 3]))


def box_bounds(corners: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Axis-aligned bounds (lo, hi), each (..., 2), of boxes given by their 4 corners (..., 4, 2)."""
    # x and y apart, each a (..., 4) view: the same four-way min and max per coordinate, but numpy's
    # loops run along the boxes rather than over a trailing axis of 2.
    cx, cy = corners[..., 0], corners[..., 1]
    return np.stack([_min4(cx), _min4(cy)], axis=-1), np.stack([_max4(cx), _max4(cy)], axis=-1)


def rectangles_intersect(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Whether rectangles a (..., 4, 2) and b (..., 4, 2) (broadcast) overlap or touch.

    Separating-axis test on the four edge directions: two convex polygons are disjoint exactly when
    their projections on one of these axes are disjoint, so this equals shapely's `intersects` for
    rectangles (touching counts), without building GEOS geometries. Each projection is x * ax + y * ay,
    written out (no einsum, no small-axis reductions) for speed.
    """
    a, b = np.broadcast_arrays(a, b)
    # The two edge directions of each rectangle: (..., 4 axes, 1, 2), against its 4 corners (..., 1, 4, 2).
    axes = np.stack([a[..., 1, :] - a[..., 0, :], a[..., 2, :] - a[..., 1, :],
                     b[..., 1, :] - b[..., 0, :], b[..., 2, :] - b[..., 1, :]], axis=-2)  # fmt: skip
    ax, ay = axes[..., :, None, 0], axes[..., :, None, 1]
    pa = ax * a[..., None, :, 0] + ay * a[..., None, :, 1]  # (..., 4 axes, 4 corners)
    pb = ax * b[..., None, :, 0] + ay * b[..., None, :, 1]
    pa_lo, pa_hi, pb_lo, pb_hi = _min4(pa), _max4(pa), _min4(pb), _max4(pb)
    # Relative slack so that rounding on exactly touching boxes does not flip the answer.
    eps = 1e-9 * (1.0 + np.maximum(np.abs(pa_lo), np.abs(pa_hi)))
    separated = (pa_hi < pb_lo - eps) | (pb_hi < pa_lo - eps)  # (..., 4 axes)
    return ~(separated[..., 0] | separated[..., 1] | separated[..., 2] | separated[..., 3])


#: Half extents below this (m) leave a rectangle to the exact test: the separating-axis slack of
#: `rectangles_intersect`, in metres along an edge axis, grows as 1e-9 / (edge length).
_MIN_HALF_EXTENT = 1e-3
#: Relative tolerance within which four corners count as a rectangle for `rect_frames`.
_RECT_TOL = 1e-9
#: Width of the undecided band of `clear_gap` relative to 1 + the largest coordinate magnitude.
_GAP_MARGIN = 1e-6


@dataclass(frozen=True)
class RectFrames:
    """Rectangles (...) given by their corners (..., 4, 2) FL RL RR FR, as centre, unit long axis
    (FL - RL) and half extents, for `clear_gap`."""

    cx: np.ndarray
    """float64 (...): centre x, the midpoint of the FL-RR diagonal."""
    cy: np.ndarray
    """float64 (...): centre y."""
    ux: np.ndarray
    """float64 (...): x of the unit vector along FL - RL."""
    uy: np.ndarray
    """float64 (...): y of that vector."""
    hl: np.ndarray
    """float64 (...): half length, |FL - RL| / 2."""
    hw: np.ndarray
    """float64 (...): half width, |FL - FR| / 2."""
    ok: np.ndarray
    """bool (...): finite corners forming a rectangle up to `_RECT_TOL`, both half extents at least
    `_MIN_HALF_EXTENT`; `clear_gap` is meaningful only where this holds."""
    scale: float
    """max |coordinate| over all corners (NaN or inf if any is): sizes the undecided band."""


def rect_frames(corners: np.ndarray) -> RectFrames:
    """`RectFrames` of rectangles with corners (..., 4, 2) in the order FL, RL, RR, FR."""
    c = np.asarray(corners, dtype=np.float64)
    c0x, c0y, c1x, c1y = c[..., 0, 0], c[..., 0, 1], c[..., 1, 0], c[..., 1, 1]
    c2x, c2y, c3x, c3y = c[..., 2, 0], c[..., 2, 1], c[..., 3, 0], c[..., 3, 1]
    lon_x, lon_y = c0x - c1x, c0y - c1y
    lat_x, lat_y = c0x - c3x, c0y - c3y
    len_lon, len_lat = np.hypot(lon_x, lon_y), np.hypot(lat_x, lat_y)
    with np.errstate(invalid="ignore", divide="ignore"):
        ux, uy = lon_x / len_lon, lon_y / len_lon
    size = 1.0 + np.abs(c0x) + np.abs(c0y) + len_lon + len_lat
    # RL - RR must repeat FL - FR (a parallelogram) and the two edges must be perpendicular.
    closure = np.abs(c1x - c2x - lat_x) + np.abs(c1y - c2y - lat_y)
    ok = (len_lon >= 2.0 * _MIN_HALF_EXTENT) & (len_lat >= 2.0 * _MIN_HALF_EXTENT)
    ok &= closure <= _RECT_TOL * size
    ok &= np.abs(lon_x * lat_x + lon_y * lat_y) <= _RECT_TOL * len_lon * len_lat
    scale = float(np.abs(c).max()) if c.size else 0.0
    return RectFrames(0.5 * (c0x + c2x), 0.5 * (c0y + c2y), ux, uy, 0.5 * len_lon, 0.5 * len_lat, ok, scale)


def box_frames(
    cx: np.ndarray,
    cy: np.ndarray,
    c: np.ndarray,
    s: np.ndarray,
    half_l: np.ndarray,
    half_w: np.ndarray,
    corners: np.ndarray,
) -> RectFrames:
    """`RectFrames` of boxes built by `box_corners_cs(cx, cy, c, s, half_l, half_w)` = `corners`, from
    those inputs: the corners are their rectangle to within a few roundings (far inside `_RECT_TOL`)."""
    ok = np.isfinite(cx) & np.isfinite(cy) & np.isfinite(c) & np.isfinite(s)
    ok &= (half_l >= _MIN_HALF_EXTENT) & (half_w >= _MIN_HALF_EXTENT)
    scale = float(np.abs(corners).max()) if corners.size else 0.0
    return RectFrames(cx, cy, c, s, half_l, half_w, ok, scale)


def gap_margin(scale: float) -> float:
    """Half width of the band around 0 where `clear_gap` decides nothing, for rectangles whose corner
    coordinates are at most `scale` in magnitude (NaN for a NaN or infinite scale: nothing decided)."""
    return _GAP_MARGIN * (1.0 + scale)


def clear_gap(
    dx: np.ndarray,
    dy: np.ndarray,
    a: tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray],
    b: tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray],
) -> np.ndarray:
    """The largest gap (m) between rectangles a and b along their four edge axes (negative: overlap
    on all four), all broadcast; dx, dy is b's centre minus a's, a and b are (ux, uy, hl, hw).

    Why it can stand in for `rectangles_intersect(a, b)` outside the band |gap| <= m = `gap_margin`
    (both rectangles `RectFrames.ok`, every corner coordinate at most R in magnitude): along a unit
    edge axis that test's slack 1e-9 (1 + |projection|) / |edge| is below 1e-9 (500 + 1.5 R) m for
    edges of at least 2e-3 m, and the rounding of either computation and the corners' departure
    from the rectangles modelled here (at most `_RECT_TOL` relative) are far smaller still, all
    below m = 1e-6 (1 + R). So a gap > m is a separating axis that test finds too (False), and a
    gap < -m is an overlap by more than its slack on each of its four axes (True).
    """
    aux, auy, ahl, ahw = a
    bux, buy, bhl, bhw = b
    cos_d = np.abs(aux * bux + auy * buy)  # |cos| and |sin| of the angle between the long axes
    sin_d = np.abs(aux * buy - auy * bux)
    # Each axis: |d . axis| minus both half widths projected on it.
    g = np.abs(dx * aux + dy * auy) - (ahl + bhl * cos_d + bhw * sin_d)
    np.maximum(g, np.abs(dy * aux - dx * auy) - (ahw + bhl * sin_d + bhw * cos_d), out=g)
    np.maximum(g, np.abs(dx * bux + dy * buy) - (bhl + ahl * cos_d + ahw * sin_d), out=g)
    np.maximum(g, np.abs(dy * bux - dx * buy) - (bhw + ahl * sin_d + ahw * cos_d), out=g)
    return g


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
    if h.ndim == 0 and o.shape == t.shape == (2,):  # one contact (the scorer's calls): no broadcasting
        with np.errstate(invalid="ignore", divide="ignore"):
            return np.asarray(_nuplan_angle(h[()], o[0], o[1], t[0], t[1]))
    shape = np.broadcast_shapes(h.shape, o.shape[:-1], t.shape[:-1])
    h = np.broadcast_to(h, shape).reshape(-1)
    o = np.broadcast_to(o, (*shape, 2)).reshape(-1, 2)
    t = np.broadcast_to(t, (*shape, 2)).reshape(-1, 2)
    out = np.empty(len(h))
    with np.errstate(invalid="ignore", divide="ignore"):
        for i in range(len(h)):
            out[i] = _nuplan_angle(h[i], o[i, 0], o[i, 1], t[i, 0], t[i, 1])
    return out.reshape(shape)


def _nuplan_angle(
    h: np.float64, ox: np.float64, oy: np.float64, tx: np.float64, ty: np.float64
) -> np.float64:
    """nuPlan's angle of one target (float64 scalars), its numpy calls as nuPlan makes them."""
    agent = np.array([tx - ox, ty - oy])
    ego = np.array([np.cos(h), np.sin(h)])
    return np.arccos(np.dot(ego, agent / np.linalg.norm(agent)))
