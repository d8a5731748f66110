"""Cameras agree with the BEV, and degradations cost more contrast far away than near."""

from __future__ import annotations

import math

import numpy as np
import pytest

from superad_scenes import profile
from superad_scenes.camera import camera_rig, project
from superad_scenes.degrade import contrast_by_distance, degrade
from superad_scenes.generate import simulate_scene
from superad_scenes.render import Palette, render_cameras
from superad_scenes.targets import ROAD, WALKWAY, bev_semantic

CFG = profile("cpu")


#: Label colours: one pure colour per surface and no texture noise, so a pixel's surface is unambiguous.
LABELS = Palette(
    road=(255.0, 0.0, 0.0), walkway=(0.0, 255.0, 0.0), terrain=(0.0, 0.0, 255.0),
    marking=(255.0, 255.0, 255.0), yellow=(255.0, 255.0, 0.0), sky_top=(0.0, 0.0, 0.0),
    sky_horizon=(0.0, 0.0, 0.0), noise=0.0,
)  # fmt: skip


def _clean_world(index: int, split: str = "navtest", palette: Palette | None = None):
    sim = simulate_scene(split, index, 21, CFG)
    pose = sim.frames.ego[3, :3]
    rng = np.random.default_rng(0)
    images, depth, pal = render_cameras(CFG, sim.episode.map, pose, [], rng, palette)
    return sim, pose, images, depth, pal


def test_camera_projection_inverts_the_ground_lookup() -> None:
    """Forward projection (K [R|t]) of each pixel's ground point lands back on that pixel."""
    for cam in camera_rig(CFG):
        xy = cam.ground_xy[cam.ground]
        uv, z = project(np.column_stack([xy, np.zeros(len(xy))]), cam)
        v, u = np.nonzero(cam.ground)
        assert np.all(z > 0)
        assert np.allclose(uv, np.column_stack([u + 0.5, v + 0.5]), atol=1e-2)


@pytest.mark.parametrize("index", [0, 2, 4, 9])
def test_bev_road_pixels_land_on_rendered_road(index: int) -> None:
    """Project BEV road / walkway pixel centres into every camera (forward projection, independent of the
    renderer's inverse ray lookup); rendered in label colours, at least 90% must show that surface (lane
    paint counts as road)."""
    sim, pose, images, depth, pal = _clean_world(index, palette=LABELS)
    grid = CFG.bev
    raster = bev_semantic(sim.episode.map, pose, grid, np.zeros((0, 5)), [])
    centres = grid.pixel_centers()
    colours = np.array([pal.road, pal.walkway, pal.terrain, pal.marking, pal.yellow], np.float32)
    checked = 0
    for cls, want in ((ROAD, 0), (WALKWAY, 1)):
        # Interior pixels only: the class of all 8 neighbours agrees (edges are split between classes).
        mask = raster == cls
        core = mask.copy()
        core[1:-1, 1:-1] &= mask[:-2, 1:-1] & mask[2:, 1:-1] & mask[1:-1, :-2] & mask[1:-1, 2:]
        core[[0, -1], :] = core[:, [0, -1]] = False
        pts = centres[core]
        hits, total = 0, 0
        for i, cam in enumerate(camera_rig(CFG)):
            uv, z = project(np.column_stack([pts, np.zeros(len(pts))]), cam)
            ok = (z > 1.0) & (uv[:, 0] >= 0) & (uv[:, 0] < CFG.image_width) & (uv[:, 1] >= 0)
            ok &= uv[:, 1] < CFG.image_height
            # Beyond ~25 m one camera pixel covers more than a 1 m BEV pixel; compare where both resolve.
            ok &= np.hypot(pts[:, 0], pts[:, 1]) < 25.0
            px = images[i][uv[ok, 1].astype(int), uv[ok, 0].astype(int)]
            nearest = np.argmin(((px[:, None, :] - colours[None]) ** 2).sum(-1), axis=1)
            painted = nearest >= 3  # lane paint and crosswalk stripes sit on the road
            hits += int(((nearest == want) | painted).sum()) if want == 0 else int((nearest == want).sum())
            total += int(ok.sum())
        if total > 30:
            checked += 1
            assert hits / total > 0.9, f"class {cls}: only {hits}/{total} projected pixels look right"
    assert checked >= 1


def test_mirrored_bev_would_not_agree() -> None:
    """The agreement above is not automatic: a left-right flipped BEV disagrees on an asymmetric scene."""
    for index in range(30):
        sim, pose, images, depth, pal = _clean_world(index, palette=LABELS)
        raster = bev_semantic(sim.episode.map, pose, CFG.bev, np.zeros((0, 5)), [])
        flipped = raster[:, ::-1]
        differ = (raster == ROAD) != (flipped == ROAD)
        if differ.mean() > 0.15:
            break
    else:
        pytest.skip("no asymmetric scene found")
    centres = CFG.bev.pixel_centers()
    colours = np.array([pal.road, pal.walkway, pal.terrain], np.float32)
    scores = []
    for r in (raster, flipped):
        pts = centres[(r == ROAD) & (raster != flipped)]
        cam = camera_rig(CFG)[1]
        uv, z = project(np.column_stack([pts, np.zeros(len(pts))]), cam)
        ok = (z > 1.0) & (uv[:, 0] >= 0) & (uv[:, 0] < CFG.image_width) & (uv[:, 1] >= 0)
        ok &= uv[:, 1] < CFG.image_height
        px = images[1][uv[ok, 1].astype(int), uv[ok, 0].astype(int)]
        nearest = np.argmin(((px[:, None, :] - colours[None]) ** 2).sum(-1), axis=1)
        scores.append(float((nearest == 0).mean()) if ok.sum() else math.nan)
    assert scores[0] > scores[1] + 0.3, scores


def test_boxes_occlude_the_ground_with_their_depth() -> None:
    sim = simulate_scene("navsafe", 0, 3, CFG)  # lead vehicle scenes have something ahead
    f = sim.frames
    objects = [
        (f.ids[i], f.types[i], f.boxes[3, i, :3], f.boxes[3, i, 3], f.boxes[3, i, 4], float(f.heights[i]))
        for i in range(len(f.ids))
    ]
    _, d_empty, _ = render_cameras(CFG, sim.episode.map, f.ego[3, :3], [], np.random.default_rng(0))
    _, d_boxes, _ = render_cameras(CFG, sim.episode.map, f.ego[3, :3], objects, np.random.default_rng(0))
    changed = d_boxes != d_empty
    assert changed.any(), "some object must be drawn"
    # Objects stand in front of what they hide: their depth is never beyond the ground they cover, by
    # more than a box length (depth is the box-centre distance).
    assert np.all(d_boxes[changed] <= d_empty[changed] + 12.0)


@pytest.mark.parametrize("weather", ["fog", "rain", "night", "glare"])
def test_severity_lowers_contrast_more_with_distance(weather: str) -> None:
    """Detail transfer (degraded vs clean) per distance band falls with severity, and most at long range."""
    sim, pose, images, depth, pal = _clean_world(4)
    bands = (0.0, 12.0, 25.0, 90.0)

    def transfer(sev: float) -> np.ndarray:
        out, _ = degrade(images, depth, weather, sev, 0.0, np.random.default_rng(1))
        return np.nanmean(
            [contrast_by_distance(images[i], out[i], depth[i], bands) for i in range(len(out))], 0
        )

    clear, mild, strong = transfer(0.0), transfer(0.4), transfer(0.9)
    assert np.all(np.isfinite(strong))
    assert np.all(strong < clear), (
        f"{weather}: severity 0.9 keeps as much detail as clear ({strong} vs {clear})"
    )
    # Only where the mild setting left detail to lose: a band it already emptied (transfer about 0, which
    # scene noise makes slightly negative either way) cannot fall further.
    kept = mild > 0.1
    assert kept[0] and np.all(strong[kept] <= mild[kept] + 0.02), (
        f"{weather}: more severity, more detail ({strong} vs {mild})"
    )
    if weather in ("fog", "rain", "night"):
        assert strong[-1] < strong[0] - 0.1, f"{weather}: far range should lose more than near ({strong})"
    # Clear weather keeps most near detail, and even clear air loses a little far away.
    assert clear[0] > 0.8 and clear[-1] < clear[0]


def test_severity_outside_unit_interval_is_rejected() -> None:
    with pytest.raises(ValueError, match="severity"):
        degrade(np.zeros((1, 8, 8, 3), np.float32), np.ones((1, 8, 8), np.float32), "fog", 1.5, 0.0,
                np.random.default_rng(0))  # fmt: skip
    with pytest.raises(ValueError, match="weather"):
        degrade(np.zeros((1, 8, 8, 3), np.float32), np.ones((1, 8, 8), np.float32), "snow", 0.5, 0.0,
                np.random.default_rng(0))  # fmt: skip
