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


def _blocked(cam_xyz: np.ndarray, points: np.ndarray, boxes: np.ndarray) -> np.ndarray:
    """bool ``(P,)``: the segment from ``cam_xyz`` (3,) to each ground point ``points`` ``(P, 2)`` (z = 0)
    crosses a box of ``boxes`` ``(K, 6)`` (x, y, heading, length, width, height; ego frame) that does not
    contain the point. Slab test in each box's own frame, all boxes at once ``(K, P)``."""
    if len(boxes) == 0 or len(points) == 0:
        return np.zeros(len(points), bool)
    c, s = np.cos(boxes[:, 2])[:, None], np.sin(boxes[:, 2])[:, None]  # (K, 1)

    def local(xy: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        dx, dy = xy[..., 0] - boxes[:, :1], xy[..., 1] - boxes[:, 1:2]
        return c * dx + s * dy, -s * dx + c * dy

    sx, sy = local(cam_xyz[None, :2])  # (K, 1)
    ex, ey = local(points[None])  # (K, P)
    hl, hw = boxes[:, 3:4] / 2, boxes[:, 4:5] / 2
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
    t_in = np.maximum(t_in, 1.0 - boxes[:, 5:6] / cam_xyz[2])
    hit = (t_in < t_out - _EPS) & (t_in < 1.0 - _EPS)
    return np.any(hit & ~inside, axis=0)


def _boxes_near_rays(cam_xy: np.ndarray, points: np.ndarray, boxes: np.ndarray) -> np.ndarray:
    """The rows of ``boxes`` ``(K, 6)`` whose bounding circle overlaps the bounding box of the rays from
    ``cam_xy`` (2,) to ``points`` ``(P, 2)`` (ego frame): the only boxes that can hide any of them. A box
    left out could not have hit any ray, so ``_blocked`` gives the same answer on the rows kept."""
    lo = np.minimum(points.min(axis=0), cam_xy)
    hi = np.maximum(points.max(axis=0), cam_xy)
    # The margin only keeps more boxes than needed (never fewer), whatever the rounding.
    r = np.hypot(boxes[:, 3], boxes[:, 4])[:, None] / 2 + 1e-3
    near = np.all((boxes[:, :2] + r >= lo) & (boxes[:, :2] - r <= hi), axis=1)
    return boxes[near]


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
    seen: np.ndarray
    """bool ``(M,)``: that pixel sees the ground within the render range."""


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
    rays = _CellRays(cam, centres, np.flatnonzero(ok), rows, cols, cam.ground[rows, cols])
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
    value = np.where(rays.seen, clarity[rays.rows, rays.cols], 0.0).astype(np.float32)
    # Only cells that would be seen can be hidden: the slab test is per (box, cell), so testing fewer
    # cells or boxes leaves every other cell's answer bit-identical.
    live = np.flatnonzero(value > 0.0)
    if len(boxes) and len(live):
        cam_xyz = cam.cam_to_ego[:3, 3].astype(np.float64)
        pts = rays.centres[rays.idx[live]]
        boxes = _boxes_near_rays(cam_xyz[:2], pts, np.asarray(boxes, np.float64))
        value[live[_blocked(cam_xyz, pts, boxes)]] = 0.0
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
