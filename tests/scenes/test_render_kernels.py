"""The optimised camera renderer equals its original formulation bit for bit.

``ref_ground_texture`` is the ground texture as the renderer drew it before the performance work: every
line and polygon in float RGB straight onto the full texture. The renderer now draws paint as one-byte
indices and colours only the texels the cameras read; these tests pin that both give the same bytes, on
more worlds and ambiguities than the golden scenes of test_golden_bytes.py.
"""

from __future__ import annotations

import math

import cv2
import numpy as np
import pytest

from superad_scenes import profile
from superad_scenes.ambiguity import CRISP, Ambiguity
from superad_scenes.generate import simulate_scene
from superad_scenes.geometry import arc_lengths, offset_polyline, resample_step, to_local
from superad_scenes.render import (
    FACES,
    _cull,
    _exact_cull,
    _faded,
    _half_fov,
    _inside_box,
    _lines,
    _near_box,
    _noise_tile,
    _object_corners,
    _overlapping,
    _poly,
    draw_boxes,
    draw_palette,
    ground_texture,
    object_color,
    render_cameras,
    rig_lookup,
)
from superad_scenes.traffic import STOP_LINE_BACK

CFG = profile("cpu")


def _overlaps(pts, box) -> bool:
    x0, x1, y0, y1 = box
    return bool(
        pts[:, 0].max() >= x0 and pts[:, 0].min() <= x1 and pts[:, 1].max() >= y0 and pts[:, 1].min() <= y1
    )


def ref_segments(line: np.ndarray, dash: float) -> list[np.ndarray]:
    pts = resample_step(line, 0.5)
    s = np.arange(len(pts)) * (arc_lengths(pts)[-1] / max(len(pts) - 1, 1))
    on = (s % (2 * dash)) < dash
    edges = np.flatnonzero(np.diff(np.concatenate([[0], on.astype(np.int8), [0]])))
    return [pts[a:b] for a, b in zip(edges[::2], edges[1::2]) if b - a >= 2]


def ref_ground_texture(rmap, pose, grid, pal, ambiguity=CRISP) -> np.ndarray:
    img = np.empty((grid.rows, grid.cols, 3), np.float32)
    img[:] = pal.terrain
    loc = lambda ring: to_local(ring, pose)  # noqa: E731
    carparks = [loc(a.outline) for a in rmap.areas if a.kind == "carpark"]
    _poly(img, [loc(a.outline) for a in rmap.areas if a.kind == "walkway"], grid, pal.walkway)
    _poly(img, [loc(rb.outline) for rb in rmap.roadblocks.values()] + carparks, grid, pal.road)
    _poly(img, [loc(a.outline) for a in rmap.areas if a.kind == "intersection"], grid, pal.road)
    if ambiguity.edge_softness_m > 0.0:
        img = cv2.GaussianBlur(img, (0, 0), ambiguity.edge_softness_m / grid.resolution)
    wear = ambiguity.marking_wear
    marking, yellow_paint = _faded(pal.marking, pal.road, wear), _faded(pal.yellow, pal.road, wear)
    near = _near_box(grid)
    joints = []
    for a in rmap.areas:
        if a.kind == "walkway" and a.axis is not None:
            axis = loc(a.axis)
            if not _overlaps(axis, near):
                continue
            pts = resample_step(axis, 1.5)
            d = np.gradient(pts, axis=0)
            n = np.stack([-d[:, 1], d[:, 0]], 1) / np.maximum(np.linalg.norm(d, axis=1, keepdims=True), 1e-6)
            keep = _inside_box(pts, near)
            joints += list(np.stack([pts[keep] - n[keep] * 1.6, pts[keep] + n[keep] * 1.6], axis=1))
    _lines(img, joints, grid, tuple(c * 0.8 for c in pal.walkway), 0.12)
    dashed, solid, yellow, stops = [], [], [], []
    for lane in (lane for lane in rmap.lanes.values() if not lane.is_connector):
        left = loc(lane.left_boundary)
        if not _overlaps(left, near):
            continue
        if lane.left_marking == "dashed":
            dashed += ref_segments(left, 3.0)
        elif lane.left_marking == "double" and lane.direction == "forward":
            yellow += [loc(offset_polyline(lane.left_boundary, off)) for off in (-0.12, 0.12)]
        elif lane.left_marking == "solid":
            solid.append(left)
        if lane.right_marking == "solid":
            solid.append(loc(lane.right_boundary))
        if any(s in rmap.lights for s in lane.successors):
            p = lane.path.pose1(lane.length - STOP_LINE_BACK + 0.6)
            n = np.array([-math.sin(p[2]), math.cos(p[2])]) * lane.width / 2
            stops.append(loc(np.stack([np.array(p[:2]) + n, np.array(p[:2]) - n])))
    if wear > 0.0 and dashed:
        keep = np.random.default_rng(ambiguity.seed).random(len(dashed)) >= wear
        dashed = [d for d, k in zip(dashed, keep) if k]
    _lines(img, dashed, grid, marking, 0.15)
    _lines(img, solid, grid, marking, 0.15)
    _lines(img, yellow, grid, yellow_paint, 0.12)
    _lines(img, stops, grid, marking, 0.4)
    stripes = []
    for a in rmap.areas:
        if a.kind == "crosswalk" and a.axis is not None:
            ring = loc(a.outline)
            if not _overlaps(ring, near):
                continue
            axis = loc(a.axis)
            pts = resample_step(axis, 0.5)
            d = axis[-1] - axis[0]
            d = d / max(np.linalg.norm(d), 1e-6)
            across = np.array([-d[1], d[0]]) * 1.8
            ring32 = ring.astype(np.float32)
            inside = [cv2.pointPolygonTest(ring32, (float(p[0]), float(p[1])), True) > 0.3 for p in pts]
            for k in range(0, len(pts) - 1, 2):
                if inside[k] and inside[k + 1]:
                    stripes.append(
                        np.stack([pts[k] - across, pts[k] + across, pts[k + 1] + across, pts[k + 1] - across])
                    )
    _poly(img, stripes, grid, marking)
    return img


#: (split, index, ambiguity): junctions, roads with every marking kind, worn and soft.
CASES = [
    ("navtest", 0, CRISP),
    ("navtest", 3, Ambiguity(0.6, 0.0, 11)),
    ("navtest", 5, Ambiguity(0.0, 1.2, 12)),
    ("navhard", 1, Ambiguity(0.4, 0.7, 13)),
    ("navsafe", 2, CRISP),
    ("navtrain", 7, Ambiguity(0.9, 0.35, 14)),
]


@pytest.mark.parametrize(("split", "index", "ambiguity"), CASES)
def test_ground_texture_matches_reference(split: str, index: int, ambiguity: Ambiguity) -> None:
    sim = simulate_scene(split, index, 3, CFG)
    pose = sim.frames.ego[3, :3]
    look = rig_lookup(CFG)
    pal = draw_palette(np.random.default_rng(index))
    want = ref_ground_texture(sim.episode.map, pose, look.grid, pal, ambiguity)
    got = ground_texture(sim.episode.map, pose, look.grid, pal, ambiguity)
    assert got.dtype == want.dtype and got.tobytes() == want.tobytes()
    painted = (np.abs(want - np.array(pal.marking, np.float32)).max(-1) < 1e-3).sum()
    assert painted > 50 or ambiguity.marking_wear > 0  # the case draws markings, so paint is compared
    # Painted only where the cameras read: those texels are the reference's.
    sparse = ground_texture(sim.episode.map, pose, look.grid, pal, ambiguity, look.texels).reshape(-1, 3)
    assert sparse[look.texels].tobytes() == want.reshape(-1, 3)[look.texels].tobytes()


def test_lookup_texels_hold_every_texel_the_cameras_read() -> None:
    """A texture that is NaN off ``RigLookup.texels`` samples to the same ground pixels as the full one:
    the remap reads nothing else (a NaN read with any weight, even 0, would show)."""
    look = rig_lookup(CFG)
    rng = np.random.default_rng(0)
    full = rng.uniform(0, 255, (look.grid.rows, look.grid.cols, 3)).astype(np.float32)
    holes = np.full_like(full, np.nan)
    holes.reshape(-1, 3)[look.texels] = full.reshape(-1, 3)[look.texels]
    for cam, (mx, my) in zip(look.cameras, look.maps):
        kw = dict(borderMode=cv2.BORDER_CONSTANT, borderValue=(1.0, 2.0, 3.0))
        a = cv2.remap(full, mx, my, cv2.INTER_LINEAR, **kw)[cam.ground]
        b = cv2.remap(holes, mx, my, cv2.INTER_LINEAR, **kw)[cam.ground]
        assert not np.isnan(b).any() and a.tobytes() == b.tobytes()
    assert len(look.texels) < 0.2 * look.grid.rows * look.grid.cols  # the point: few texels are read


def ref_draw_boxes(img, depth, cam, boxes) -> None:
    h, w = depth.shape
    light = np.array([0.4, 0.3, 0.85])
    light /= np.linalg.norm(light)
    half_fov = math.atan2(w / 2, float(cam.K[0, 0]))
    rot = cam.cam_to_ego[:3, :3].astype(np.float64)
    for corners, dist, color, _ in sorted(boxes, key=lambda b: -b[1]):
        pc = corners @ cam.ego_to_cam[:3, :3].T + cam.ego_to_cam[:3, 3]
        if np.all(pc[:, 2] < 0.2):
            continue
        ang = np.arctan2(pc[:, 0], np.maximum(pc[:, 2], 1e-3))
        if np.all(pc[:, 2] > 0.2) and (np.all(ang > half_fov) or np.all(ang < -half_fov)):
            continue
        centre = pc.mean(axis=0)
        quads = pc[FACES]
        e1, e2 = quads[:, 1] - quads[:, 0], quads[:, 2] - quads[:, 0]
        normals = np.cross(e1, e2)
        fcs = quads.mean(axis=1)
        normals *= np.sign(((fcs - centre) * normals).sum(1))[:, None]
        visible = (normals * fcs).sum(1) < 0
        for quad, normal in zip(quads[visible], normals[visible]):
            clipped = ref_clip_near(quad)
            if len(clipped) < 3:
                continue
            uv = (clipped[:, :2] / clipped[:, 2:3]) * np.array([cam.K[0, 0], cam.K[1, 1]]) + cam.K[:2, 2]
            if np.all(uv[:, 0] < 0) or np.all(uv[:, 0] > w) or np.all(uv[:, 1] < 0) or np.all(uv[:, 1] > h):
                continue
            n_ego = rot @ (normal / max(np.linalg.norm(normal), 1e-9))
            shade = 0.55 + 0.45 * max(0.0, float(n_ego @ light))
            pts = np.round((uv - 0.5) * 8).astype(np.int32)
            cv2.fillConvexPoly(img, pts, tuple(float(c) * shade for c in color), cv2.LINE_8, shift=3)
            cv2.fillConvexPoly(depth, pts, float(dist), cv2.LINE_8, shift=3)


def ref_clip_near(poly, near=0.2):
    out = []
    for i in range(len(poly)):
        a, b = poly[i], poly[(i + 1) % len(poly)]
        if a[2] >= near:
            out.append(a)
        if (a[2] >= near) != (b[2] >= near):
            out.append(a + (near - a[2]) / (b[2] - a[2]) * (b - a))
    return np.array(out)


@pytest.mark.parametrize("seed", range(4))
def test_draw_boxes_matches_per_box_reference(seed: int) -> None:
    """Random boxes all around the rig (behind, beside, straddling the near plane and the frustum edges,
    overlapping one another) draw the same image and depth bytes as one box at a time."""
    rng = np.random.default_rng(seed)
    pose = np.zeros(3)
    objects = []
    for i in range(60):
        r, a = rng.uniform(0.5, 60.0), rng.uniform(-np.pi, np.pi)
        xy = (r * math.cos(a), r * math.sin(a), rng.uniform(-np.pi, np.pi))
        objects.append(
            (
                f"o{i}",
                "vehicle",
                np.array(xy),
                rng.uniform(0.5, 6),
                rng.uniform(0.5, 2.5),
                rng.uniform(0.5, 3),
            )
        )
    kept, corners, dists = _object_corners(objects, pose, 90.0)
    boxes = [(c, d, object_color(k, t), 1.0) for (t, k, *_), c, d in zip(kept, corners, dists)]
    boxes.append((corners[0], dists[0], (10.0, 20.0, 30.0), 1.0))  # a tie in distance: order must be stable
    drawn = 0
    for cam in rig_lookup(CFG).cameras:
        img = rng.uniform(0, 255, (*cam.depth.shape, 3)).astype(np.float32)
        depth = cam.depth.copy()
        want_img, want_depth = img.copy(), depth.copy()
        draw_boxes(img, depth, cam, boxes)
        ref_draw_boxes(want_img, want_depth, cam, boxes)
        assert img.tobytes() == want_img.tobytes() and depth.tobytes() == want_depth.tobytes()
        drawn += int((depth != cam.depth).sum())
    assert drawn > 1000


def test_batched_overlap_test_matches_per_polyline_test() -> None:
    rng = np.random.default_rng(7)
    box = (-6.0, 89.0, -88.0, 88.0)
    lines = [rng.uniform(-150, 150, 2) + rng.uniform(-30, 30, (int(n), 2)) for n in rng.integers(2, 40, 200)]
    got = _overlapping(lines, box)
    assert got == [_overlaps(p, box) for p in lines] and 0 < sum(got) < len(got)


def ref_render_cameras(cfg, rmap, pose, objects, rng, ambiguity):
    """``render_cameras`` as it was before the performance work: the full reference texture, the noise
    tile wrapped at the grids' own coordinates, and sky, ground and haze written per camera with masks."""
    look = rig_lookup(cfg)
    pal = draw_palette(rng)
    tex = ref_ground_texture(rmap, pose, look.grid, pal, ambiguity)
    tile = _noise_tile(256)
    ox, oy = (float(v) for v in rng.integers(0, 256, 2))
    kept, corners, dists = _object_corners(objects, pose, cfg.render_range)
    boxes = [(c, d, object_color(k, t), 1.0) for (t, k, *_), c, d in zip(kept, corners, dists)]
    n, hh, ww = len(look.cameras), cfg.image_height, cfg.image_width
    images = np.empty((n, hh, ww, 3), np.float32)
    depths = np.empty((n, hh, ww), np.float32)
    rows = (np.arange(hh) + 0.5)[:, None]
    for i, (cam, (mx, my)) in enumerate(zip(look.cameras, look.maps)):
        img = images[i]
        horizon = cam.K[1, 2] - cam.K[1, 1] * math.tan(math.radians(cfg.cameras[i].pitch_deg))
        u = np.clip((horizon - rows) / max(horizon, 1.0), 0.0, 1.0)[..., None]
        img[:] = (np.array(pal.sky_horizon) * (1 - u) + np.array(pal.sky_top) * u).astype(np.float32)
        kw = dict(borderMode=cv2.BORDER_CONSTANT, borderValue=pal.terrain)
        ground = cv2.remap(tex, mx, my, cv2.INTER_LINEAR, **kw)
        noise = cv2.remap(tile, mx + ox, my + oy, cv2.INTER_LINEAR, borderMode=cv2.BORDER_WRAP)
        ground += (noise * pal.noise)[..., None]
        img[cam.ground] = ground[cam.ground]
        haze = 0.5 * np.array(pal.terrain, np.float32) + 0.5 * np.array(pal.sky_horizon, np.float32)
        img[~cam.ground & (rows > horizon)] = haze
        depths[i] = cam.depth
        ref_draw_boxes(img, depths[i], cam, boxes)
    return images, depths


@pytest.mark.parametrize("profile_name", ["smoke", "cpu"])
@pytest.mark.parametrize(("split", "index", "ambiguity"), CASES)
def test_render_cameras_matches_reference(profile_name: str, split: str, index: int, ambiguity) -> None:
    """Whole clean images and depth (ground values at the read texels only, soft edges blurred in crops,
    the repeated noise tile, the cached composition, boxes) equal the reference renderer's bytes."""
    cfg = profile(profile_name)
    sim = simulate_scene(split, index, 3, cfg)
    pose = sim.frames.ego[3, :3]
    fr = sim.frames
    objects = [
        (
            fr.ids[i],
            fr.types[i],
            fr.boxes[3, i, :3],
            fr.boxes[3, i, 3],
            fr.boxes[3, i, 4],
            float(fr.heights[i]),
        )
        for i in range(len(fr.ids))
    ]
    want = ref_render_cameras(cfg, sim.episode.map, pose, objects, np.random.default_rng(index), ambiguity)
    got = render_cameras(
        cfg, sim.episode.map, pose, objects, np.random.default_rng(index), ambiguity=ambiguity
    )
    assert got[0].tobytes() == want[0].tobytes() and got[1].tobytes() == want[1].tobytes()
    assert (got[1] < np.inf).mean() > 0.3  # the images do show ground


def test_rig_cull_agrees_with_the_exact_per_box_test() -> None:
    """The all-camera pre-test never contradicts ``_exact_cull`` and leaves few boxes undecided."""
    rng = np.random.default_rng(5)
    cams = rig_lookup(CFG).cameras
    centres = rng.uniform(-60, 60, (300, 1, 3)) * np.array([1.0, 1.0, 0.0])
    corners = centres + rng.uniform(-3, 3, (300, 8, 3))
    fovs = [_half_fov(c, CFG.image_width) for c in cams]
    culls = _cull(corners, cams, fovs)
    assert culls.shape == (len(cams), len(corners))
    for cam, fov, row in zip(cams, fovs, culls):
        for box, decided in zip(corners, row.tolist()):
            pc = box @ cam.ego_to_cam[:3, :3].T + cam.ego_to_cam[:3, 3]
            if decided != -1:
                assert _exact_cull(pc, fov) == (decided == 1)
    assert (culls == -1).mean() < 0.05 and (culls == 1).any() and (culls == 0).any()
