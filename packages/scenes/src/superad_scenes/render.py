"""OpenCV camera rendering: a textured top-down ground (road, walkways, markings) sampled per camera
through the precomputed ray-ground grids, sky and horizon, and shaded 3D boxes in painter's order.

Returns linear-ish RGB float images plus per-pixel depth, which the degradations need.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import lru_cache

import cv2
import numpy as np

from superad_scenes.ambiguity import CRISP, Ambiguity
from superad_scenes.camera import CameraModel, camera_rig
from superad_scenes.config import SceneConfig
from superad_scenes.geometry import offset_polyline, to_local, vertex_normals
from superad_scenes.ragged import arc_lengths_many, resample_step_many
from superad_scenes.ragged import local_many as _local_many
from superad_scenes.ragged import split_like as _split
from superad_scenes.roadmap import RoadMap
from superad_scenes.rows import put_rows
from superad_scenes.softblur import blurred_at
from superad_scenes.traffic import STOP_LINE_BACK


@dataclass(frozen=True)
class TextureGrid:
    """Top-down raster in the ego frame that the cameras sample (rows along x, columns along y)."""

    x_min: float
    """Rear edge (m)."""
    y_min: float
    """Right edge (m)."""
    resolution: float
    """Metres per texel."""
    rows: int
    """Texels along x."""
    cols: int
    """Texels along y."""

    def to_cv(self, xy: np.ndarray) -> np.ndarray:
        """cv2 (col, row) coordinates of ego points."""
        return np.stack(
            [
                (xy[..., 1] - self.y_min) / self.resolution - 0.5,
                (xy[..., 0] - self.x_min) / self.resolution - 0.5,
            ],
            axis=-1,
        )


@dataclass(frozen=True)
class RigLookup:
    """Per-camera cv2.remap grids into the texture, with depth and ground masks (cached per config)."""

    grid: TextureGrid
    """The texture raster the grids index."""
    maps: tuple[tuple[np.ndarray, np.ndarray], ...]
    """(map_x, map_y) float32 ``(H, W)`` per camera."""
    cameras: tuple[CameraModel, ...]
    """The camera models."""
    texels: np.ndarray
    """int64 ``(K,)``: flat indices (row * cols + col), sorted, of every texel the grids read: the 2 x 2
    bilinear neighbourhood of each ground pixel's sample point. The rest of the texture never reaches an
    image, so the renderer paints these texels only."""


@lru_cache(maxsize=4)
def _lookup(cfg: SceneConfig) -> RigLookup:
    cams = camera_rig(cfg)
    xy = np.concatenate([c.ground_xy[c.ground] for c in cams])
    res = cfg.texture_resolution
    x_min, x_max = float(np.floor(xy[:, 0].min())) - 1, float(np.ceil(xy[:, 0].max())) + 1
    y_min, y_max = float(np.floor(xy[:, 1].min())) - 1, float(np.ceil(xy[:, 1].max())) + 1
    grid = TextureGrid(x_min, y_min, res, int((x_max - x_min) / res), int((y_max - y_min) / res))
    maps, read = [], []
    for c in cams:
        g = np.where(c.ground[..., None], c.ground_xy, -1e6)
        cv = grid.to_cv(g.astype(np.float64)).astype(np.float32)
        maps.append((np.ascontiguousarray(cv[..., 0]), np.ascontiguousarray(cv[..., 1])))
        col = np.floor(cv[..., 0][c.ground].astype(np.float64)).astype(np.int64)
        row = np.floor(cv[..., 1][c.ground].astype(np.float64)).astype(np.int64)
        for dr in (0, 1):
            for dc in (0, 1):
                r, k = row + dr, col + dc
                ok = (r >= 0) & (r < grid.rows) & (k >= 0) & (k < grid.cols)
                read.append(r[ok] * grid.cols + k[ok])
    return RigLookup(grid, tuple(maps), cams, np.unique(np.concatenate(read)))


def rig_lookup(cfg: SceneConfig) -> RigLookup:
    """The cached remap grids of a config."""
    return _lookup(cfg)


@lru_cache(maxsize=4)
def _noise_tile(size: int) -> np.ndarray:
    """Fixed multi-scale value noise in [-1, 1] ``(size, size)``; seeded, as it is part of the renderer."""
    rng = np.random.default_rng(12345)
    out = np.zeros((size, size), np.float32)
    for cells, weight in ((8, 0.5), (32, 0.3), (size // 2, 0.2)):
        small = rng.uniform(-1, 1, (cells, cells)).astype(np.float32)
        out += weight * cv2.resize(small, (size, size), interpolation=cv2.INTER_CUBIC)
    return np.clip(out, -1, 1)


@lru_cache(maxsize=4)
def _noise_lookup(cfg: SceneConfig) -> tuple[np.ndarray, tuple[tuple[np.ndarray, np.ndarray], ...]]:
    """The noise tile repeated 4 x 4 ``(1024, 1024)`` and per camera the remap grids with the non-ground
    pixels moved to (0, 0) (cached per config).

    ``render_cameras`` samples the 256-periodic tile with BORDER_WRAP at the ground coordinates plus an
    offset below 256. On the repeated tile those coordinates (< 1024) are inside the image, where cv2
    interpolates the same four texels with the same weights without its slower border path, and wrapping
    by a multiple of 256 finds the same texels wherever it still applies. The non-ground pixels (at
    -1e6 in ``RigLookup.maps``) are dropped by the renderer, so they may read anything."""
    look = rig_lookup(cfg)
    tile = _noise_tile(256)
    big = np.tile(tile, (4, 4))
    if max(look.grid.rows, look.grid.cols) + 256 > big.shape[0]:
        big = tile  # a texture too large for the repeated tile: sample the tile itself
    maps = tuple(
        (np.where(cam.ground, mx, np.float32(0)), np.where(cam.ground, my, np.float32(0)))
        for cam, (mx, my) in zip(look.cameras, look.maps)
    )
    return big, maps


def _fixed_point(grid: TextureGrid, polylines: list[np.ndarray]) -> list[np.ndarray]:
    """cv2 fixed-point (shift=3) int32 coordinates of many ego polylines.

    One ``to_cv`` over the concatenation instead of one per polyline: the arithmetic is elementwise, so
    the values are identical, but the per-call numpy overhead (thousands of short dash segments per
    scene) goes away."""
    if not polylines:
        return []
    if len(polylines) == 1:
        return [np.round(grid.to_cv(polylines[0]) * 8).astype(np.int32)]
    flat = np.round(grid.to_cv(np.concatenate(polylines)) * 8).astype(np.int32)
    return _split(flat, polylines)


def _poly(img: np.ndarray, rings: list[np.ndarray], grid: TextureGrid, color) -> None:
    pts = _fixed_point(grid, [r for r in rings if len(r) >= 3])
    if pts:
        cv2.fillPoly(img, pts, color, lineType=cv2.LINE_8, shift=3)


def _dashes(lines: list[np.ndarray], dash: float, grid: TextureGrid) -> list[np.ndarray]:
    """Polylines cut into ``dash``-long pieces with ``dash``-long gaps (dashed lane lines), each piece in
    cv2 fixed-point texture coordinates: the pieces of each line in order, line after line.

    All lines at once, with each line's own floats: resampled every 0.5 m (``resample_step_many``), a
    point is "on" where its arc position ``k * (length / (n - 1))`` (``length``: the resampled line's arc
    length) lies in the first half of a ``2 dash`` period, and the runs of "on" points within a line are
    the dashes; the fixed-point conversion is elementwise."""
    if not lines:
        return []
    pts, bounds = resample_step_many(lines, 0.5)
    counts = np.diff(bounds)
    length = arc_lengths_many(pts, bounds)[bounds[1:] - 1]
    line = np.repeat(np.arange(len(lines)), counts)
    k = np.arange(len(pts)) - bounds[:-1][line]
    on = (k * (length / np.maximum(counts - 1, 1))[line] % (2 * dash)) < dash
    # A run starts at an "on" point that begins its line or follows an "off" one, and ends after an "on"
    # point that ends its line or precedes an "off" one.
    first, last = np.zeros(len(pts), bool), np.zeros(len(pts), bool)
    first[bounds[:-1]] = True
    last[bounds[1:] - 1] = True
    starts = np.flatnonzero(on & (first | ~np.concatenate([[False], on[:-1]]))).tolist()
    ends = (np.flatnonzero(on & (last | ~np.concatenate([on[1:], [False]]))) + 1).tolist()
    fixed = np.round(grid.to_cv(pts) * 8).astype(np.int32)
    return [fixed[a:b] for a, b in zip(starts, ends) if b - a >= 2]


def _gradient_rows(pts: np.ndarray, bounds: np.ndarray) -> np.ndarray:
    """``np.gradient(pts[a:b], axis=0)`` of every polyline ``a, b = bounds[i], bounds[i + 1]`` (at least 2
    points each) of the concatenation ``pts`` ``(N, 2)``, bit for bit: central differences over 2.0
    inside, one-sided differences over 1.0 (numpy's unit spacing) at each polyline's two ends."""
    out = np.empty_like(pts)
    out[1:-1] = (pts[2:] - pts[:-2]) / 2.0
    a, b = bounds[:-1], bounds[1:] - 1
    out[a] = (pts[a + 1] - pts[a]) / 1.0
    out[b] = (pts[b] - pts[b - 1]) / 1.0
    return out


def _lines(img: np.ndarray, lines: list[np.ndarray], grid: TextureGrid, color, width_m: float) -> None:
    """Draw many polylines in one cv2 call."""
    if not lines:
        return
    pts = _fixed_point(grid, [p for p in lines if len(p) >= 2])
    cv2.polylines(img, pts, False, color, _thickness(grid, width_m), cv2.LINE_8, shift=3)


def _segment_lines(img: np.ndarray, segments: np.ndarray, grid: TextureGrid, color, width_m: float) -> None:
    """Draw straight segments ``(K, 2, 2)`` (ego start, end) in one cv2 call, converted in one array op."""
    if len(segments) == 0:
        return
    pts = np.round(grid.to_cv(segments) * 8).astype(np.int32)
    cv2.polylines(img, pts, False, color, _thickness(grid, width_m), cv2.LINE_8, shift=3)


def _quads(img: np.ndarray, quads: np.ndarray, grid: TextureGrid, color) -> None:
    """Fill quadrilaterals ``(K, 4, 2)`` (ego) in one cv2.fillPoly call, converted in one array op."""
    if len(quads):
        cv2.fillPoly(
            img, np.round(grid.to_cv(quads) * 8).astype(np.int32), color, lineType=cv2.LINE_8, shift=3
        )


def _thickness(grid: TextureGrid, width_m: float) -> int:
    return max(1, int(round(width_m / grid.resolution)))


@dataclass(frozen=True)
class Palette:
    """Per-scene surface colours (RGB 0..255), drawn so classes overlap in colour."""

    road: tuple[float, float, float]
    """Asphalt base colour."""
    walkway: tuple[float, float, float]
    """Pavement base colour."""
    terrain: tuple[float, float, float]
    """Off-road ground colour."""
    marking: tuple[float, float, float]
    """White paint (worn)."""
    yellow: tuple[float, float, float]
    """Yellow centre-line paint."""
    sky_top: tuple[float, float, float]
    """Sky colour at the top of the image."""
    sky_horizon: tuple[float, float, float]
    """Sky colour at the horizon."""
    noise: float
    """Texture noise amplitude (grey levels)."""


def draw_palette(rng: np.random.Generator) -> Palette:
    """Random surface colours; road and walkway greys overlap on purpose."""
    g_road = rng.uniform(65, 135)
    g_walk = rng.uniform(85, 160)
    tint = rng.uniform(-8, 8, 3)
    ter = np.array([rng.uniform(60, 120), rng.uniform(80, 130), rng.uniform(45, 90)])
    paint = rng.uniform(170, 235)
    sky = np.array([rng.uniform(90, 150), rng.uniform(140, 190), rng.uniform(190, 240)])
    return Palette(
        tuple(np.clip(g_road + tint * 0.5, 0, 255)),
        tuple(np.clip(g_walk + tint + np.array([6, 2, -4]), 0, 255)),
        tuple(ter),
        (paint, paint, paint * 0.97),
        (paint * 0.95, paint * 0.8, 40.0),
        tuple(sky),
        tuple(np.clip(sky * 0.5 + 110, 0, 255)),
        float(rng.uniform(10, 26)),
    )


def _faded(paint: tuple[float, ...], asphalt: tuple[float, ...], wear: float) -> tuple[float, ...]:
    """Paint colour worn ``wear`` of the way towards the asphalt under it."""
    if wear == 0.0:
        return paint
    return tuple(float(p + (a - p) * wear) for p, a in zip(paint, asphalt))


#: Paint indices of ``paint_layer``; 0 is no paint.
JOINT, MARKING, YELLOW = 1, 2, 3


#: Surface indices of ``surface_layer``, in the order they are drawn (later covers earlier).
TERRAIN, WALKWAY, ROAD = 0, 1, 2
SURFACES = (TERRAIN, WALKWAY, ROAD)


def surface_layer(rmap: RoadMap, pose: np.ndarray, grid: TextureGrid) -> np.ndarray:
    """uint8 ``(rows, cols)``: the surface index of each texel in the ego frame of ``pose`` (terrain, then
    walkways, then roads, carparks and intersections over them).

    Drawn as indices for the reason ``paint_layer`` is: every polygon writes one flat colour, so a texel's
    colour is that of its index, and OpenCV fills one byte per texel many times faster than float RGB."""
    img = np.zeros((grid.rows, grid.cols), np.uint8)
    carparks = _local_many([a.outline for a in rmap.areas if a.kind == "carpark"], pose)
    _poly(img, _local_many([a.outline for a in rmap.areas if a.kind == "walkway"], pose), grid, WALKWAY)
    blocks = _local_many([rb.outline for rb in rmap.roadblocks.values()], pose)
    _poly(img, blocks + carparks, grid, ROAD)
    _poly(img, _local_many([a.outline for a in rmap.areas if a.kind == "intersection"], pose), grid, ROAD)
    return img


def _surface_colours(pal: Palette) -> np.ndarray:
    """float32 RGB ``(3, 3)`` of the surface indices; float32 from the float64 palette rounds each
    component once, as cv2 does with a drawing colour (and as assigning the tuple to a float32 row does)."""
    return np.array([pal.terrain, pal.walkway, pal.road], np.float32)


def _surfaces(labels: np.ndarray, pal: Palette) -> np.ndarray:
    """float32 RGB ``(rows, cols, 3)`` of a ``surface_layer``: each texel its index's colour (cv2.LUT over
    the index replicated per channel: several times faster than numpy's fancy indexing, same values)."""
    lut = np.zeros((1, 256, 3), np.float32)
    lut[0, :3] = _surface_colours(pal)
    return cv2.LUT(cv2.merge([labels, labels, labels]), lut)


def paint_layer(
    rmap: RoadMap, pose: np.ndarray, grid: TextureGrid, ambiguity: Ambiguity = CRISP
) -> np.ndarray:
    """uint8 ``(rows, cols)``: the paint index of each texel in the ego frame of ``pose`` (walkway joints,
    lane markings, stop lines and zebra stripes, drawn in that order, so later paint covers earlier).

    Paint is drawn as indices, one byte per texel: OpenCV draws 1-byte lines and polygons many times
    faster than float RGB ones, and the colours are the same, as every primitive writes one flat colour
    (a texel's colour is that of the last primitive over it)."""
    near = _near_box(grid)
    paint = np.zeros((grid.rows, grid.cols), np.uint8)
    # Paving joints on walkways: short dark lines across them, so walkways differ in texture, not colour.
    axes = _local_many([a.axis for a in rmap.areas if a.kind == "walkway" and a.axis is not None], pose)
    axes = [axis for axis, overlaps in zip(axes, _overlapping(axes, near)) if overlaps]
    if axes:
        # The joints of all walkways at once: each axis resampled and differentiated as on its own
        # (resample_step_many, _gradient_rows), then row-wise arithmetic (a norm over 2 columns), so each
        # joint gets the floats it got one walkway at a time.
        pts, bounds = resample_step_many(axes, 1.5)
        d = _gradient_rows(pts, bounds)
        n = np.stack([-d[:, 1], d[:, 0]], 1) / np.maximum(np.linalg.norm(d, axis=1, keepdims=True), 1e-6)
        keep = _inside_box(pts, near)
        joints = np.stack([pts[keep] - n[keep] * 1.6, pts[keep] + n[keep] * 1.6], axis=1)
        _segment_lines(paint, joints, grid, JOINT, 0.12)
    # Global polylines go to the ego frame in one ``_local_many`` each (elementwise: the same floats);
    # ``solid`` holds local lines and, as ints, the rows of ``solid_global`` in their place.
    dashed_lines, solid, solid_global, yellow, stops = [], [], [], [], []
    lanes = [lane for lane in rmap.lanes.values() if not lane.is_connector]
    lefts = _local_many([lane.left_boundary for lane in lanes], pose)
    for lane, left, overlaps in zip(lanes, lefts, _overlapping(lefts, near)):
        if not overlaps:
            continue
        if lane.left_marking == "dashed":
            dashed_lines.append(left)
        elif lane.left_marking == "double" and lane.direction == "forward":
            normals = vertex_normals(lane.left_boundary)  # shared by both lines (offset_polyline's own)
            yellow += [offset_polyline(lane.left_boundary, off, normals) for off in (-0.12, 0.12)]
        elif lane.left_marking == "solid":
            solid.append(left)
        if lane.right_marking == "solid":
            solid.append(len(solid_global))
            solid_global.append(lane.right_boundary)
        if any(s in rmap.lights for s in lane.successors):
            # Stop line across the lane before the crosswalk.
            p = lane.path.pose1(lane.length - STOP_LINE_BACK + 0.6)
            n = np.array([-math.sin(p[2]), math.cos(p[2])]) * lane.width / 2
            stops.append(np.stack([np.array(p[:2]) + n, np.array(p[:2]) - n]))
    dashed = _dashes(dashed_lines, 3.0, grid)
    yellow, stops = _local_many(yellow, pose), _local_many(stops, pose)
    solid_local = _local_many(solid_global, pose)
    solid = [solid_local[k] if isinstance(k, int) else k for k in solid]
    wear = ambiguity.marking_wear
    if wear > 0.0 and dashed:
        # Worn away: each dash is missing with probability ``wear`` (its own seeded draw).
        keep = np.random.default_rng(ambiguity.seed).random(len(dashed)) >= wear
        dashed = [d for d, k in zip(dashed, keep) if k]
    if dashed:
        cv2.polylines(paint, dashed, False, MARKING, _thickness(grid, 0.15), cv2.LINE_8, shift=3)
    _lines(paint, solid, grid, MARKING, 0.15)
    _lines(paint, yellow, grid, YELLOW, 0.12)
    _lines(paint, stops, grid, MARKING, 0.4)
    stripes = []
    crossings = [a for a in rmap.areas if a.kind == "crosswalk" and a.axis is not None]
    rings = _local_many([a.outline for a in crossings], pose)
    axes = _local_many([a.axis for a in crossings], pose)
    kept = [i for i, overlaps in enumerate(_overlapping(rings, near)) if overlaps]
    along, bounds = resample_step_many([axes[i] for i in kept], 0.5)
    for i, a, b in zip(kept, bounds[:-1].tolist(), bounds[1:].tolist()):
        # Zebra stripes along the crossing line, only where it runs over the crosswalk (the road).
        ring, axis, pts = rings[i], axes[i], along[a:b]
        d = axis[-1] - axis[0]
        d = d / max(np.linalg.norm(d), 1e-6)
        across = np.array([-d[1], d[0]]) * 1.8
        ring32 = ring.astype(np.float32)
        inside = np.array([cv2.pointPolygonTest(ring32, (float(p[0]), float(p[1])), True) > 0.3 for p in pts])
        k = np.arange(0, len(pts) - 1, 2)
        k = k[inside[k] & inside[k + 1]]
        a0, a1 = pts[k], pts[k + 1]
        stripes.append(np.stack([a0 - across, a0 + across, a1 + across, a1 - across], axis=1))
    if stripes:
        _quads(paint, np.concatenate(stripes), grid, MARKING)
    return paint


def _paint_colours(pal: Palette, ambiguity: Ambiguity) -> np.ndarray:
    """float32 RGB ``(4, 3)`` of the paint indices (row 0 unused); float32 from the float64 palette
    rounds each component once, as cv2 does with a drawing colour."""
    wear = ambiguity.marking_wear
    return np.array(
        [(0.0, 0.0, 0.0), tuple(c * 0.8 for c in pal.walkway), _faded(pal.marking, pal.road, wear),
         _faded(pal.yellow, pal.road, wear)], np.float32,
    )  # fmt: skip


def _ground_values(
    rmap: RoadMap, pose: np.ndarray, grid: TextureGrid, pal: Palette, ambiguity: Ambiguity, texels: np.ndarray
) -> np.ndarray:
    """float32 RGB ``(K, 3)``: ``ground_texture`` at the flat indices ``texels`` ``(K,)`` only (soft edges
    are blurred around those texels only, see ``blurred_at``)."""
    labels = surface_layer(rmap, pose, grid)
    painted = np.take(paint_layer(rmap, pose, grid, ambiguity).reshape(-1), texels)
    sigma = ambiguity.edge_softness_m / grid.resolution
    if sigma > 0.0:
        values = blurred_at(labels, _surface_colours(pal), sigma, texels)
        on = np.flatnonzero(painted)
        put_rows(values, on, np.take(_paint_colours(pal, ambiguity), painted[on], axis=0))
        return values
    # One gather from the surface colours followed by the paint colours (rows 3 + paint index): a texel
    # takes its paint's row where painted, its surface's row elsewhere, as the two-step assignment did.
    colours = np.concatenate([_surface_colours(pal), _paint_colours(pal, ambiguity)])
    surface = np.take(labels.reshape(-1), texels)
    return np.take(colours, np.where(painted > 0, painted + len(SURFACES), surface), axis=0)


def ground_texture(
    rmap: RoadMap,
    pose: np.ndarray,
    grid: TextureGrid,
    pal: Palette,
    ambiguity: Ambiguity = CRISP,
    texels: np.ndarray | None = None,
) -> np.ndarray:
    """The ground as seen from above in the ego frame of ``pose``: float32 RGB ``(rows, cols, 3)``.

    ``ambiguity`` softens the surfaces' edges (a blur before any paint goes on) and wears the markings
    (dashes missing, paint faded). ``texels`` (flat indices row * cols + col, e.g. ``RigLookup.texels``)
    limits the texture to those texels (the others are 0); None draws every texel."""
    if texels is not None:
        img = np.zeros((grid.rows, grid.cols, 3), np.float32)
        img.reshape(-1, 3)[texels] = _ground_values(rmap, pose, grid, pal, ambiguity, texels)
        return img
    img = _surfaces(surface_layer(rmap, pose, grid), pal)
    if ambiguity.edge_softness_m > 0.0:
        img = cv2.GaussianBlur(img, (0, 0), ambiguity.edge_softness_m / grid.resolution)
    paint = paint_layer(rmap, pose, grid, ambiguity).reshape(-1)
    where = np.flatnonzero(paint)
    img.reshape(-1, 3)[where] = _paint_colours(pal, ambiguity)[paint[where]]
    return img


@lru_cache(maxsize=4)
def _scratch_texture(cfg: SceneConfig) -> np.ndarray:
    """A per-process float32 texture ``(rows, cols, 3)`` of the config's grid that ``render_cameras``
    reuses: every scene writes all of ``RigLookup.texels`` and the remap reads nothing else, so no value
    of an earlier scene is ever sampled, and the 3 MB are not allocated (and page-faulted) per scene.
    Not for concurrent use from threads (scene generation runs in processes)."""
    grid = rig_lookup(cfg).grid
    return np.zeros((grid.rows, grid.cols, 3), np.float32)


def _near_box(grid: TextureGrid) -> tuple[float, float, float, float]:
    """The texture's extent in the ego frame (x0, x1, y0, y1)."""
    return (
        grid.x_min,
        grid.x_min + grid.rows * grid.resolution,
        grid.y_min,
        grid.y_min + grid.cols * grid.resolution,
    )


def _inside_box(pts: np.ndarray, box) -> np.ndarray:
    x0, x1, y0, y1 = box
    return (pts[:, 0] >= x0) & (pts[:, 0] <= x1) & (pts[:, 1] >= y0) & (pts[:, 1] <= y1)


def _overlapping(polylines: list[np.ndarray], box) -> list[bool]:
    """Per polyline: does its bounding box meet ``box`` (x0, x1, y0, y1)? The bounds of all of them come
    from two reductions over their concatenation instead of four per polyline."""
    if not polylines:
        return []
    starts = np.cumsum([0] + [len(p) for p in polylines[:-1]])
    flat = np.concatenate(polylines)
    hi, lo = np.maximum.reduceat(flat, starts, axis=0), np.minimum.reduceat(flat, starts, axis=0)
    x0, x1, y0, y1 = box
    return ((hi[:, 0] >= x0) & (lo[:, 0] <= x1) & (hi[:, 1] >= y0) & (lo[:, 1] <= y1)).tolist()


#: Faces of a box as corner indices (bottom 0-3, top 4-7).
FACES = np.array([(0, 1, 2, 3), (4, 5, 6, 7), (0, 1, 5, 4), (1, 2, 6, 5), (2, 3, 7, 6), (3, 0, 4, 7)])


def _clip_near(poly: np.ndarray, near: float = 0.2) -> np.ndarray:
    """Clip a camera-frame polygon ``(k, 3)`` to z >= near (Sutherland-Hodgman, one plane)."""
    if np.all(poly[:, 2] >= near):
        return poly  # nothing to clip (the common case); the loop below would copy it unchanged
    out = []
    n = len(poly)
    for i in range(n):
        a, b = poly[i], poly[(i + 1) % n]
        ina, inb = a[2] >= near, b[2] >= near
        if ina:
            out.append(a)
        if ina != inb:
            t = (near - a[2]) / (b[2] - a[2])
            out.append(a + t * (b - a))
    return np.array(out)


OBJECT_COLORS = {
    "pedestrian": ((60, 40, 40), (40, 50, 90), (120, 40, 40), (30, 30, 30), (150, 120, 90)),
    "traffic_cone": ((235, 110, 20),),
    "barrier": ((200, 40, 40), (230, 230, 230)),
}


def object_color(kind: str, token: str) -> tuple[float, float, float]:
    """Stable colour per object (hash of its token), varied enough that vehicles are not one colour."""
    h = sum(ord(c) * (i + 7) for i, c in enumerate(token))
    if kind in OBJECT_COLORS:
        opts = OBJECT_COLORS[kind]
        return opts[h % len(opts)]
    base = (
        (200, 200, 205),
        (30, 30, 35),
        (150, 20, 25),
        (20, 40, 120),
        (120, 125, 130),
        (230, 230, 230),
        (60, 90, 60),
        (170, 140, 60),
    )
    return base[h % len(base)]


#: Margin (m, rad) of the batched frustum pre-test, far above the rounding differences between a batched
#: and a per-box matrix product, so it only decides boxes that the exact per-box test decides the same way.
_CULL_MARGIN = 1e-6


def _cull(corners: np.ndarray, cams: tuple[CameraModel, ...], half_fovs: list[float]) -> np.ndarray:
    """int8 ``(N, B)``: per camera, 1 for boxes certainly culled by ``_exact_cull`` (behind the camera or
    left / right of its view), 0 for boxes it certainly keeps, -1 where only the exact per-box test can
    tell.

    ``corners``: ego-frame box corners ``(B, 8, 3)``; ``half_fovs``: each camera's half horizontal field
    of view. Most boxes lie in another camera's view; testing all boxes in all cameras in one product (one
    2-D matmul of all corners with the stacked rotations) avoids the per-box and per-camera numpy
    overhead. Both answers hold with ``_CULL_MARGIN`` to spare, so the drawn pixels are unchanged."""
    n, b = len(cams), len(corners)
    if not b:
        return np.zeros((n, 0), np.int8)
    rot = np.concatenate([c.ego_to_cam[:3, :3].T for c in cams], axis=1)  # (3, 3 N)
    shift = np.concatenate([c.ego_to_cam[:3, 3] for c in cams])
    pc = (corners.reshape(-1, 3) @ rot + shift).reshape(b, 8, n, 3).transpose(2, 0, 1, 3)  # (N, B, 8, 3)
    z = pc[..., 2]
    m = _CULL_MARGIN
    fov = np.asarray(half_fovs, np.float64)[:, None, None]
    ang = np.arctan2(pc[..., 0], np.maximum(z, 1e-3))
    aside = np.all(ang > fov + m, axis=-1) | np.all(ang < -fov - m, axis=-1)
    culled = np.all(z < 0.2 - m, axis=-1) | (np.all(z > 0.2 + m, axis=-1) & aside)
    inside = np.any(ang <= fov - m, axis=-1) & np.any(ang >= -fov + m, axis=-1)
    kept = np.any(z >= 0.2 + m, axis=-1) & (np.any(z <= 0.2 - m, axis=-1) | inside)
    return np.where(culled, 1, np.where(kept, 0, -1)).astype(np.int8)


def _half_fov(cam: CameraModel, width: int) -> float:
    return math.atan2(width / 2, float(cam.K[0, 0]))


def _exact_cull(pc: np.ndarray, half_fov: float) -> bool:
    """The box with camera-frame corners ``pc`` ``(8, 3)`` is behind the camera or beside its view."""
    if np.all(pc[:, 2] < 0.2):
        return True
    # Horizontal frustum test on the corners: all left of the left edge or all right of the right.
    ang = np.arctan2(pc[:, 0], np.maximum(pc[:, 2], 1e-3))
    return bool(np.all(pc[:, 2] > 0.2) and (np.all(ang > half_fov) or np.all(ang < -half_fov)))


def _sun() -> np.ndarray:
    light = np.array([0.4, 0.3, 0.85])
    light /= np.linalg.norm(light)
    return light


#: Unit sun direction (ego frame) the box faces are shaded against.
_SUN = _sun()


def draw_boxes(
    img: np.ndarray,
    depth: np.ndarray,
    cam: CameraModel,
    boxes: list[tuple[np.ndarray, float, tuple, float]],
    cull: np.ndarray | None = None,
) -> None:
    """Draw 3D boxes far to near. ``boxes``: (corners ego (8, 3), distance, colour, sun shading gain);
    ``cull``: optional int8 ``(B,)`` pre-test of this camera's row of ``_cull`` (the caller's, if it tests
    the boxes for all its cameras at once)."""
    if cull is None:
        corners = np.stack([b[0] for b in boxes]) if boxes else np.zeros((0, 8, 3))
        cull = _cull(corners, (cam,), [_half_fov(cam, depth.shape[1])])[0]
    draw_boxes_rig([img], [depth], (cam,), boxes, cull[None])


def draw_boxes_rig(
    images: list[np.ndarray],
    depths: list[np.ndarray],
    cams: tuple[CameraModel, ...],
    boxes: list[tuple[np.ndarray, float, tuple, float]],
    culls: np.ndarray,
) -> None:
    """``draw_boxes`` into each camera's image and depth ``(H, W)`` (one size for all), with ``culls`` the
    ``_cull`` rows ``(N, B)`` of the cameras.

    The face geometry of the boxes drawn in all cameras is computed at once: elementwise, and reductions
    over the same axes of the same lengths as one box at a time, so the values are those of the per-box
    formulation (each camera's focal length and centre broadcast per face instead of once)."""
    h, w = depths[0].shape
    light = _SUN
    order = sorted(range(len(boxes)), key=lambda i: -boxes[i][1])  # stable: same order as sorting boxes
    drawn, pcs, owner = [], [], []
    for c, (cam, cull) in enumerate(zip(cams, culls.tolist())):
        half_fov = _half_fov(cam, w)
        for idx in order:
            if cull[idx] == 1:
                continue
            pc = boxes[idx][0] @ cam.ego_to_cam[:3, :3].T + cam.ego_to_cam[:3, 3]
            if cull[idx] == -1 and _exact_cull(pc, half_fov):
                continue
            drawn.append(idx)
            pcs.append(pc)
            owner.append(c)
    if not drawn:
        return
    pc = np.stack(pcs)  # (D, 8, 3), the boxes of camera 0, then of camera 1, ...
    centre = pc.mean(axis=1)
    quads = pc[:, FACES]  # (D, 6, 4, 3)
    e1, e2 = quads[:, :, 1] - quads[:, :, 0], quads[:, :, 2] - quads[:, :, 0]
    normals = np.stack(
        [e1[..., 1] * e2[..., 2] - e1[..., 2] * e2[..., 1], e1[..., 2] * e2[..., 0] - e1[..., 0] * e2[..., 2],
         e1[..., 0] * e2[..., 1] - e1[..., 1] * e2[..., 0]], axis=-1,
    )  # fmt: skip
    fcs = quads.mean(axis=2)
    normals *= np.sign(((fcs - centre[:, None]) * normals).sum(-1))[..., None]  # point outwards
    visible = (normals * fcs).sum(-1) < 0  # faces pointing away from the camera are hidden
    # float32 like the intrinsics they come from (the products are float64 either way).
    focal = np.array([(cam.K[0, 0], cam.K[1, 1]) for cam in cams], np.float32)
    centres = np.stack([cam.K[:2, 2] for cam in cams])
    # Faces entirely in front of the near plane (the common case) need no clipping: their projection, image
    # bounds test and fixed-point corners are computed for all of them at once.
    front = visible & np.all(quads[..., 2] >= 0.2, axis=-1)
    face_cam = np.repeat(np.asarray(owner), 6).reshape(-1, 6)[front]
    uv_front = (quads[front][..., :2] / quads[front][..., 2:3]) * focal[face_cam][:, None] + centres[
        face_cam
    ][:, None]
    off_front = (
        np.all(uv_front[..., 0] < 0, axis=-1) | np.all(uv_front[..., 0] > w, axis=-1)
        | np.all(uv_front[..., 1] < 0, axis=-1) | np.all(uv_front[..., 1] > h, axis=-1)
    )  # fmt: skip
    pts_front = np.round((uv_front - 0.5) * 8).astype(np.int32)
    slot = (np.cumsum(front.reshape(-1)).reshape(front.shape) - 1).tolist()  # face -> its *_front row
    front_l, off_l = front.tolist(), off_front.tolist()
    shades = _face_shades(normals, owner, cams, light).tolist()
    for d, f in zip(*(i.tolist() for i in np.nonzero(visible))):
        c = owner[d]
        if front_l[d][f]:
            if off_l[slot[d][f]]:
                continue
            pts = pts_front[slot[d][f]]
        else:
            clipped = _clip_near(quads[d, f])
            if len(clipped) < 3:
                continue
            uv = (clipped[:, :2] / clipped[:, 2:3]) * focal[c] + centres[c]
            if np.all(uv[:, 0] < 0) or np.all(uv[:, 0] > w) or np.all(uv[:, 1] < 0) or np.all(uv[:, 1] > h):
                continue
            pts = np.round((uv - 0.5) * 8).astype(np.int32)
        col = tuple(float(v) * shades[d][f] for v in boxes[drawn[d]][2])
        cv2.fillConvexPoly(images[c], pts, col, cv2.LINE_8, shift=3)
        cv2.fillConvexPoly(depths[c], pts, float(boxes[drawn[d]][1]), cv2.LINE_8, shift=3)


def _face_shades(
    normals: np.ndarray, owner: list[int], cams: tuple[CameraModel, ...], light: np.ndarray
) -> np.ndarray:
    """float64 ``(D, 6)``: each face's sun shading ``0.55 + 0.45 max(0, n_ego . light)``, with ``n_ego`` the
    unit face normal ``normals`` ``(D, 6, 3)`` (camera frame of box ``d``'s camera ``owner[d]``, rows grouped
    by camera) rotated to the ego frame.

    One face at a time this was ``rot @ (n / max(np.linalg.norm(n), 1e-9))`` and ``(...) @ light``: BLAS
    dot products and a matrix-vector product per face. ``np.matmul`` over a stack of the same (1, 3) @
    (3, 1) and (3, 3) @ (3, 1) products makes those same BLAS calls item by item (the norm is the square
    root of the dot product, numpy's own formula), so every face gets the same floats."""
    flat = np.ascontiguousarray(normals.reshape(-1, 3))
    norm = np.sqrt(np.matmul(flat[:, None, :], flat[:, :, None])[:, 0, 0])
    unit = flat / np.maximum(norm, 1e-9)[:, None]
    n_ego = np.empty_like(unit)
    faces = np.repeat(np.asarray(owner), normals.shape[1])
    for c, cam in enumerate(cams):
        rows = np.flatnonzero(faces == c)
        if len(rows):
            rot = cam.cam_to_ego[:3, :3].astype(np.float64)
            n_ego[rows] = np.matmul(rot, unit[rows][:, :, None])[:, :, 0]
    lit = np.matmul(n_ego[:, None, :], np.ascontiguousarray(light)[:, None])[:, 0, 0]
    return (0.55 + 0.45 * np.maximum(0.0, lit)).reshape(normals.shape[:2])


def _object_corners(
    objects: list[tuple[str, str, np.ndarray, float, float, float]], pose: np.ndarray, render_range: float
) -> tuple[list, np.ndarray, list[float]]:
    """(objects kept, ego-frame box corners ``(K, 8, 3)`` bottom then top, distances) of the objects
    within ``render_range``; all objects at once, with the same elementwise arithmetic as one at a time
    (headings go through math.cos / math.sin per object, as before)."""
    if not objects:
        return [], np.zeros((0, 8, 3)), []
    p = np.array([o[2] for o in objects], dtype=np.float64)  # (n, 3) global (x, y, heading)
    centres = to_local(p[:, :2], pose)
    dists = np.hypot(centres[:, 0], centres[:, 1])
    keep = [i for i in range(len(objects)) if not dists[i] > render_range]
    dh = p[keep, 2] - pose[2]
    c = np.array([math.cos(v) for v in dh])[:, None]
    s = np.array([math.sin(v) for v in dh])[:, None]
    lon = np.array([1, 1, -1, -1]) * np.array([objects[i][3] for i in keep])[:, None] / 2
    lat = np.array([1, -1, -1, 1]) * np.array([objects[i][4] for i in keep])[:, None] / 2
    corners = np.zeros((len(keep), 8, 3))
    corners[:, :4, 0] = corners[:, 4:, 0] = centres[keep, 0][:, None] + c * lon - s * lat
    corners[:, :4, 1] = corners[:, 4:, 1] = centres[keep, 1][:, None] + s * lon + c * lat
    corners[:, 4:, 2] = np.array([float(objects[i][5]) for i in keep])[:, None]
    return [objects[i] for i in keep], corners, [float(dists[i]) for i in keep]


@dataclass(frozen=True)
class _Compositing:
    """Where each pixel of one camera's clean image comes from (fixed per config, cached)."""

    u: np.ndarray
    """float64 ``(H, 1)``: per image row, the sky gradient's weight of the top colour."""
    ground: np.ndarray
    """int64 ``(G,)``: flat indices (row * W + col) of the pixels that see the ground in range."""
    source: np.ndarray
    """int64 ``(H * W,)``: each pixel's row in [ground values ``(G, 3)``; sky rows ``(H, 3)``; haze]: its
    ground value, the horizon haze (ground beyond the render range) or its row's sky colour."""


@lru_cache(maxsize=4)
def _compositing(cfg: SceneConfig) -> tuple[_Compositing, ...]:
    out = []
    hh, ww = cfg.image_height, cfg.image_width
    rows = (np.arange(hh) + 0.5)[:, None]
    for spec, cam in zip(cfg.cameras, rig_lookup(cfg).cameras):
        # float32 horizon from the float32 intrinsics, as the renderer always computed it.
        horizon = cam.K[1, 2] - cam.K[1, 1] * math.tan(math.radians(spec.pitch_deg))
        u = np.clip((horizon - rows) / max(horizon, 1.0), 0.0, 1.0)
        ground = np.flatnonzero(cam.ground)
        far = (~cam.ground & (rows > horizon)).reshape(-1)
        source = len(ground) + np.repeat(np.arange(hh), ww)
        source[far] = len(ground) + hh
        source[ground] = np.arange(len(ground))
        out.append(_Compositing(u, ground, source))
    return tuple(out)


def render_cameras(
    cfg: SceneConfig,
    rmap: RoadMap,
    pose: np.ndarray,
    objects: list[tuple[str, str, np.ndarray, float, float, float]],
    rng: np.random.Generator,
    palette: Palette | None = None,
    ambiguity: Ambiguity = CRISP,
) -> tuple[np.ndarray, np.ndarray, Palette]:
    """Clean images float32 ``(N, H, W, 3)`` in 0..255 and depth ``(N, H, W)`` (inf = sky) for the ego at
    global rear-axle ``pose``. ``objects``: (token, kind, global (x, y, heading), length, width, height).
    ``palette`` replaces the random surface colours (tests render label colours this way);
    ``ambiguity`` softens the ground's edges and wears its markings (``ground_texture``)."""
    look = rig_lookup(cfg)
    pal = draw_palette(rng) if palette is None else palette
    # Colour only the texels the remap grids read: the rest would never reach an image.
    tex = _scratch_texture(cfg)
    values = _ground_values(rmap, pose, look.grid, pal, ambiguity, look.texels)
    put_rows(tex.reshape(-1, 3), look.texels, values)
    # Texture noise is looked up at the same ground coordinates (a wrapped fixed tile at a random offset),
    # so it stays attached to the ground but costs only the image pixels.
    tile, noise_maps = _noise_lookup(cfg)
    ox, oy = (float(v) for v in rng.integers(0, 256, 2))
    kept, corners, dists = _object_corners(objects, pose, cfg.render_range)
    boxes = [
        (c, dist, object_color(kind, token), 1.0) for (token, kind, *_), c, dist in zip(kept, corners, dists)
    ]
    n, hh, ww = len(look.cameras), cfg.image_height, cfg.image_width
    images = np.empty((n, hh, ww, 3), np.float32)
    depths = np.empty((n, hh, ww), np.float32)
    culls = _cull(corners, look.cameras, [_half_fov(c, ww) for c in look.cameras])
    # Beyond the render range the ground fades into the horizon haze.
    haze = 0.5 * np.array(pal.terrain, np.float32) + 0.5 * np.array(pal.sky_horizon, np.float32)
    for i, (cam, (mx, my), (nx, ny), comp) in enumerate(
        zip(look.cameras, look.maps, noise_maps, _compositing(cfg))
    ):
        ground = cv2.remap(
            tex, mx, my, cv2.INTER_LINEAR, borderMode=cv2.BORDER_CONSTANT, borderValue=pal.terrain
        )
        noise = cv2.remap(tile, nx + ox, ny + oy, cv2.INTER_LINEAR, borderMode=cv2.BORDER_WRAP)
        # Only the ground pixels keep the ground (the same float32 product and sum per pixel as adding
        # the noise over the whole image).
        # (np.take and the noise repeated per channel: the same float32 sums, without numpy's slow
        # fancy-index row gather and (G, 1) broadcast.)
        values = np.take(ground.reshape(-1, 3), comp.ground, axis=0)
        grain = np.take(noise.reshape(-1), comp.ground) * pal.noise
        values += np.repeat(grain, 3).reshape(-1, 3)
        # Sky: vertical gradient towards the horizon row of this camera.
        sky = (np.array(pal.sky_horizon) * (1 - comp.u) + np.array(pal.sky_top) * comp.u).astype(np.float32)
        np.take(np.concatenate([values, sky, haze[None]]), comp.source, axis=0, out=images[i].reshape(-1, 3))
        depths[i] = cam.depth
    draw_boxes_rig(list(images), list(depths), look.cameras, boxes, culls)
    return images, depths, pal
