"""The BEV visibility target: how well the cameras show each BEV cell, in [0, 1] (a label, never an input).

Three factors, multiplied:

- **line of sight** (0 or 1 per camera): the cell's ground point projects into the camera's image, onto a
  pixel that sees the ground within the render range, and the ray from the camera to it passes through
  no object box (vehicles, pedestrians, cones, barriers: every box the renderer draws). A box never hides
  its own footprint, so a car's cells stay visible while the road behind it does not.
- **clarity** of that pixel (``degrade.degrade``): what fog, rain, night, glare and lens dirt
  leave of the scene's contrast; it falls with severity and with range.
- **boundary ambiguity** (``ambiguity.Ambiguity``): cells within a soft road edge's blur of the edge are
  at most half visible at the edge itself, and centerline cells lose half the markings' wear.

A cell's visibility is the best camera's line of sight times clarity, times its boundary factor. Class
labels never depend on it: an occluded cell keeps its true class and gets visibility 0.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from superad_contracts import BEVGrid
from superad_scenes.ambiguity import CRISP, Ambiguity
from superad_scenes.camera import CameraModel

#: A ray must clear a box by this much of its length to count as passing it (rounding at box faces).
_EPS = 1e-6


def _slab_hits(
    cam_xyz: np.ndarray, px: np.ndarray, py: np.ndarray, box: tuple[np.ndarray, ...]
) -> np.ndarray:
    """bool, the broadcast shape of the inputs: the segment from ``cam_xyz`` (3,) to the ground point
    (``px``, ``py``) (z = 0) crosses the box ``box`` = (x, y, cos heading, sin heading, half length, half
    width, height) and the point is not inside it. Slab test in the box's own frame; every step is
    elementwise, so a (box, point) pair gets the same bits whether the pairs come as a (K, P) grid or
    as a list."""
    bx, by, c, s, hl, hw, height = box

    def local(x, y) -> tuple[np.ndarray, np.ndarray]:
        dx, dy = x - bx, y - by
        return c * dx + s * dy, -s * dx + c * dy

    sx, sy = local(cam_xyz[0], cam_xyz[1])
    ex, ey = local(px, py)
    inside = (np.abs(ex) <= hl) & (np.abs(ey) <= hw)
    t_in = np.zeros(ex.shape)
    t_out = np.ones(ex.shape)
    for start, end, half in ((sx, ex, hl), (sy, ey, hw)):
        d = end - start
        d = np.where(np.abs(d) < 1e-12, 1e-12, d)
        t1, t2 = (-half - start) / d, (half - start) / d
        t_in = np.maximum(t_in, np.minimum(t1, t2))
        t_out = np.minimum(t_out, np.maximum(t1, t2))
    # Height slab: the ray descends from the camera height to z = 0 at t = 1, so it is below the box top
    # from t = 1 - height / z_cam on.
    t_in = np.maximum(t_in, 1.0 - height / cam_xyz[2])
    return (t_in < t_out - _EPS) & (t_in < 1.0 - _EPS) & ~inside


def _box_params(boxes: np.ndarray) -> tuple[np.ndarray, ...]:
    """``_slab_hits``'s box tuple of ``boxes`` ``(K, 6)`` (x, y, heading, length, width, height), each
    ``(K,)``."""
    return (boxes[:, 0], boxes[:, 1], np.cos(boxes[:, 2]), np.sin(boxes[:, 2]), boxes[:, 3] / 2,
            boxes[:, 4] / 2, boxes[:, 5])  # fmt: skip


def _blocked(cam_xyz: np.ndarray, points: np.ndarray, boxes: np.ndarray) -> np.ndarray:
    """bool ``(P,)``: the segment from ``cam_xyz`` (3,) to each ground point ``points`` ``(P, 2)`` (z = 0)
    crosses a box of ``boxes`` ``(K, 6)`` (x, y, heading, length, width, height; ego frame) that does not
    contain the point. All boxes against all points ``(K, P)``: the reference of ``_Fan.hidden``."""
    if len(boxes) == 0 or len(points) == 0:
        return np.zeros(len(points), bool)
    box = tuple(v[:, None] for v in _box_params(boxes))
    return np.any(_slab_hits(cam_xyz, points[None, :, 0], points[None, :, 1], box), axis=0)


#: Angle (rad) added to each box's bearing span: far above the rounding of the bearings, so the span
#: holds every ray that the slab test could find crossing the box.
_BEARING_MARGIN = 1e-6


@dataclass(frozen=True)
class _Fan:
    """Ground points seen from one camera position, sorted by bearing, so that the points a box can hide
    are found by two binary searches instead of a slab test against every point."""

    cam_xyz: np.ndarray
    """float64 (3,): the camera position (ego frame)."""
    xy: np.ndarray
    """float64 ``(M, 2)``: the points (ego frame)."""
    yaw: float
    """Bearings are measured from this heading (the camera's), so that a camera's field of view does not
    straddle the -pi / pi cut."""
    order: np.ndarray
    """int64 ``(M,)``: the points by increasing bearing."""
    bearing: np.ndarray
    """float64 ``(M,)``: their bearings in that order."""

    @staticmethod
    def build(cam_xyz: np.ndarray, xy: np.ndarray, yaw: float) -> _Fan:
        bearing = _bearings(xy - cam_xyz[:2], yaw)
        order = np.argsort(bearing, kind="stable")
        return _Fan(cam_xyz, xy, yaw, order, bearing[order])

    def hidden(self, boxes: np.ndarray, live: np.ndarray) -> np.ndarray:
        """bool ``(M,)``: ``_blocked(cam_xyz, xy, boxes)`` at the points where ``live`` (bool ``(M,)``),
        False elsewhere, bit for bit.

        A ray can cross a box only if its bearing lies within the box's bounding circle's span as seen
        from the camera (plus ``_BEARING_MARGIN``): the slab test runs on those (box, point) pairs only,
        with the same elementwise arithmetic (``_slab_hits``). Boxes around the camera, or whose span
        crosses the -pi / pi cut, are tested against every point."""
        out = np.zeros(len(self.xy), bool)
        if len(boxes) == 0 or not live.any():
            return out
        rel = boxes[:, :2] - self.cam_xyz[:2]
        dist = np.hypot(rel[:, 0], rel[:, 1])
        radius = np.hypot(boxes[:, 3], boxes[:, 4]) / 2 + 1e-3
        centre = _bearings(rel, self.yaw)
        with np.errstate(invalid="ignore", divide="ignore"):
            half = np.arcsin(np.minimum(radius / dist, 1.0)) + _BEARING_MARGIN
        lo, hi = centre - half, centre + half
        everywhere = (dist <= radius) | (lo < -np.pi) | (hi > np.pi) | ~np.isfinite(half)
        first = np.where(everywhere, 0, np.searchsorted(self.bearing, lo, side="left"))
        last = np.where(everywhere, len(self.xy), np.searchsorted(self.bearing, hi, side="right"))
        counts = np.maximum(last - first, 0)
        total = int(counts.sum())
        if total == 0:
            return out
        k = np.repeat(np.arange(len(boxes)), counts)
        pos = first[k] + np.arange(total) - np.repeat(np.cumsum(counts) - counts, counts)
        m = self.order[pos]
        keep = live[m]
        k, m = k[keep], m[keep]
        box = tuple(v[k] for v in _box_params(boxes))
        out[m[_slab_hits(self.cam_xyz, self.xy[m, 0], self.xy[m, 1], box)]] = True
        return out


def _bearings(d: np.ndarray, yaw: float) -> np.ndarray:
    """float64 ``(n,)``: the bearing of each vector ``d`` ``(n, 2)`` from heading ``yaw``, in [-pi, pi]."""
    c, s = np.cos(yaw), np.sin(yaw)
    return np.arctan2(-s * d[:, 0] + c * d[:, 1], c * d[:, 0] + s * d[:, 1])


@dataclass(frozen=True)
class _CellRays:
    """Where one camera's image sees each BEV cell: fixed per (grid, camera), so built once per process."""

    cam: CameraModel
    """The camera it was built for (held so that its ``id`` stays unique while cached)."""
    centres: np.ndarray
    """float64 ``(H * W, 2)`` ego (x, y) of every cell centre."""
    idx: np.ndarray
    """int64 ``(M,)``: the cells whose centre projects into the image (in front, inside the frame)."""
    rows: np.ndarray
    """int64 ``(M,)``: image row of each of those cells."""
    cols: np.ndarray
    """int64 ``(M,)``: image column of each of those cells."""
    pixels: np.ndarray
    """int64 ``(M,)``: their flat image indices, ``rows * W + cols``."""
    seen: np.ndarray
    """bool ``(M,)``: that pixel sees the ground within the render range."""
    fan: _Fan
    """Those cells' centres as seen from the camera (``_Fan``), for the occlusion test."""


#: (grid, id(camera), image shape) -> its _CellRays. The rig is cached per config (camera.camera_rig), so
#: a few entries serve a whole run; the entry holds its camera, so the id cannot be reused while stored.
_CELL_RAYS: dict[tuple[BEVGrid, int, tuple[int, int]], _CellRays] = {}
_CELL_RAYS_MAX = 16


def _cell_rays(grid: BEVGrid, cam: CameraModel, image_shape: tuple[int, int]) -> _CellRays:
    key = (grid, id(cam), image_shape)
    hit = _CELL_RAYS.get(key)
    if hit is not None and hit.cam is cam:
        return hit
    centres = grid.pixel_centers().reshape(-1, 2)
    p = np.concatenate([centres, np.zeros((len(centres), 1))], axis=1)
    pc = p @ cam.ego_to_cam[:3, :3].T + cam.ego_to_cam[:3, 3]
    z = pc[:, 2]
    h, w = image_shape
    with np.errstate(divide="ignore", invalid="ignore"):
        u = pc[:, 0] / z * float(cam.K[0, 0]) + float(cam.K[0, 2])
        v = pc[:, 1] / z * float(cam.K[1, 1]) + float(cam.K[1, 2])
    ok = (z > 0.2) & (u >= 0) & (u < w) & (v >= 0) & (v < h)
    cols, rows = u[ok].astype(np.int64), v[ok].astype(np.int64)
    # The pixel must see the ground (not sky, not past the render range, where the image is haze).
    idx = np.flatnonzero(ok)
    cam_xyz = cam.cam_to_ego[:3, 3].astype(np.float64)
    forward = cam.cam_to_ego[:3, :3].astype(np.float64)[:, 2]  # the optical axis in the ego frame
    fan = _Fan.build(cam_xyz, centres[idx], float(np.arctan2(forward[1], forward[0])))
    rays = _CellRays(cam, centres, idx, rows, cols, rows * w + cols, cam.ground[rows, cols], fan)
    if len(_CELL_RAYS) >= _CELL_RAYS_MAX:
        _CELL_RAYS.clear()
    _CELL_RAYS[key] = rays
    return rays


def camera_visibility(grid: BEVGrid, cam: CameraModel, clarity: np.ndarray, boxes: np.ndarray) -> np.ndarray:
    """float32 ``(H, W)``: line of sight times clarity of each BEV cell in one camera (module docstring).

    ``clarity``: float32 ``(H_img, W_img)`` of this camera; ``boxes``: ``(K, 6)`` (x, y, heading, length,
    width, height) in the ego frame."""
    rays = _cell_rays(grid, cam, clarity.shape)
    out = np.zeros(len(rays.centres), np.float32)
    if not len(rays.idx):
        return out.reshape(grid.shape)
    # (One flat np.take: the pixels rows[i] * W + cols[i] that clarity[rows, cols] reads.)
    value = np.where(rays.seen, np.take(clarity.reshape(-1), rays.pixels), np.float32(0.0))
    # Only cells that would be seen can be hidden: the slab test is per (box, cell), so testing fewer
    # cells or boxes leaves every other cell's answer bit-identical.
    if len(boxes):
        value[rays.fan.hidden(np.asarray(boxes, np.float64), value > 0.0)] = 0.0
    out[rays.idx] = value
    return out.reshape(grid.shape)


def boundary_factor(
    grid: BEVGrid, road: np.ndarray, centerline: np.ndarray, ambiguity: Ambiguity
) -> np.ndarray:
    """float32 ``(H, W)`` in [0.5, 1]: the boundary-ambiguity factor (module docstring).

    ``road``: bool ``(H, W)`` drivable surface (the edge whose softness counts); ``centerline``: bool
    ``(H, W)`` centerline-class cells."""
    out = np.ones(grid.shape, np.float32)
    soft = ambiguity.edge_softness_m
    if soft > 0.0 and road.any() and not road.all():
        # Metres from each cell centre to the edge: the distance to the nearest cell of the other side,
        # less half a cell.
        mask = road.astype(np.uint8)
        inner = cv2.distanceTransform(mask, cv2.DIST_L2, 5)
        outer = cv2.distanceTransform(1 - mask, cv2.DIST_L2, 5)
        edge_m = (np.where(road, inner, outer) - 0.5) * grid.resolution
        out *= np.clip(0.5 + 0.5 * edge_m / soft, 0.5, 1.0)
    if ambiguity.marking_wear > 0.0:
        out[centerline] *= 1.0 - 0.5 * ambiguity.marking_wear
    return out


def bev_visibility(
    grid: BEVGrid,
    cams: tuple[CameraModel, ...],
    clarity: np.ndarray,
    boxes: np.ndarray,
    road: np.ndarray,
    centerline: np.ndarray,
    ambiguity: Ambiguity = CRISP,
) -> np.ndarray:
    """float32 ``(H, W)`` in [0, 1]: the visibility target of one scene (module docstring).

    ``clarity``: float32 ``(N, H_img, W_img)``, one map per camera of ``cams``; ``boxes``: ``(K, 6)``
    every rendered object (x, y, heading, length, width, height) in the ego frame; ``road`` and
    ``centerline``: bool ``(H, W)`` masks of the BEV target (``boundary_factor``)."""
    if clarity.shape[0] != len(cams):
        raise ValueError(f"bev_visibility: {clarity.shape[0]} clarity maps for {len(cams)} cameras")
    boxes = np.asarray(boxes, np.float64).reshape(-1, 6)
    best = np.zeros(grid.shape, np.float32)
    for cam, cl in zip(cams, clarity):
        np.maximum(best, camera_visibility(grid, cam, cl, boxes), out=best)
    return (best * boundary_factor(grid, road, centerline, ambiguity)).astype(np.float32)
