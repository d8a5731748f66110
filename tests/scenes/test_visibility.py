"""The BEV visibility target: occluded cells keep their labels but are unseen, visibility falls with
weather severity and range, glare blanks pixels, boundary ambiguity is labelled where it is drawn."""

from __future__ import annotations

import numpy as np
import pytest

from superad_contracts import BEVGrid
from superad_scenes import generate_sample, profile
from superad_scenes.ambiguity import CRISP, Ambiguity
from superad_scenes.camera import camera_rig
from superad_scenes.degrade import degrade
from superad_scenes.generate import simulate_scene
from superad_scenes.render import ground_texture, render_cameras, rig_lookup
from superad_scenes.targets import ROAD, VEHICLE, bev_semantic, road_surface
from superad_scenes.visibility import bev_visibility, boundary_factor

CFG = profile("cpu")
CAMS = camera_rig(CFG)
#: One car straight ahead of the ego: (x, y, heading, length, width, height), ego frame.
CAR = np.array([[12.0, 0.0, 0.0, 4.6, 2.0, 1.6]])


def _world(index: int = 0):
    sim = simulate_scene("navtest", index, 5, CFG)
    return sim, sim.frames.ego[3, :3]


def _brute_force_blocked(cell_xy: np.ndarray, cam_xyz: np.ndarray, box: np.ndarray) -> np.ndarray:
    """Reference occlusion: 2000 points along each camera -> cell segment, any inside the 3D box (cells
    inside the box's own footprint excluded)."""
    x, y, h, length, width, height = box
    t = np.linspace(0.0, 1.0, 2000)[None, :, None]
    ground = np.concatenate([cell_xy, np.zeros((len(cell_xy), 1))], axis=1)[:, None, :]
    pts = cam_xyz[None, None, :] + t * (ground - cam_xyz[None, None, :])  # (P, T, 3)
    c, s = np.cos(h), np.sin(h)
    lx = (pts[..., 0] - x) * c + (pts[..., 1] - y) * s
    ly = -(pts[..., 0] - x) * s + (pts[..., 1] - y) * c
    inside = (np.abs(lx) < length / 2) & (np.abs(ly) < width / 2) & (pts[..., 2] < height)
    own = (np.abs(lx[:, -1]) <= length / 2) & (np.abs(ly[:, -1]) <= width / 2)
    return inside.any(axis=1) & ~own


def test_cells_behind_a_car_keep_their_labels_but_are_unseen() -> None:
    sim, pose = _world()
    grid = CFG.bev
    ones = np.ones((len(CAMS), CFG.image_height, CFG.image_width), np.float32)
    road = road_surface(sim.episode.map, pose, grid)
    no_lines = np.zeros(grid.shape, bool)
    open_view = bev_visibility(grid, CAMS, ones, np.zeros((0, 6)), road, no_lines)
    with_car = bev_visibility(grid, CAMS, ones, CAR, road, no_lines)
    labels_free = bev_semantic(sim.episode.map, pose, grid, np.zeros((0, 5)), [])
    labels_car = bev_semantic(sim.episode.map, pose, grid, CAR[:, :5], ["vehicle"])

    # Reference: a cell is hidden when every camera that sees it without the car is blocked by the car.
    centres = grid.pixel_centers().reshape(-1, 2)
    seen_by = [
        bev_visibility(grid, (cam,), ones[:1], np.zeros((0, 6)), road, no_lines).reshape(-1) > 0
        for cam in CAMS
    ]
    blocked = [_brute_force_blocked(centres, cam.cam_to_ego[:3, 3].astype(float), CAR[0]) for cam in CAMS]
    hidden = np.any(seen_by, axis=0) & np.all([~s | b for s, b in zip(seen_by, blocked)], axis=0)
    hidden = hidden.reshape(grid.shape)
    assert hidden.sum() > 40, "the car should hide a wedge of the grid"
    agree = (with_car == 0) == (hidden | (open_view == 0))
    assert agree.mean() > 0.995, (
        f"occlusion disagrees with the brute-force reference on {(~agree).sum()} cells"
    )
    assert np.all(with_car[(open_view > 0) & ~hidden & agree] == open_view[(open_view > 0) & ~hidden & agree])

    # The truth is still there: hidden cells have the labels they have without the car (road among them),
    # and only the car's own footprint changed class.
    # (the raster paints cells the box edge merely touches; those are the car's, not behind it)
    behind = hidden & agree & (labels_car != VEHICLE)
    assert np.array_equal(labels_car[behind], labels_free[behind])
    assert (labels_car[behind] == ROAD).sum() > 10
    changed = labels_car != labels_free
    assert np.all(labels_car[changed] == VEHICLE)
    # The car's own footprint (cells whose centre lies in it) is seen: its top and near faces are in view.
    x, y = grid.pixel_centers()[..., 0], grid.pixel_centers()[..., 1]
    own = (np.abs(x - CAR[0, 0]) < CAR[0, 3] / 2) & (np.abs(y - CAR[0, 1]) < CAR[0, 4] / 2)
    assert own.any() and with_car[own].min() > 0
    # Straight behind it, 10-30 m further on, nothing is seen.
    (r0, col), (r1, _) = grid.ego_to_pixel(np.array([[20.0, 0.3], [40.0, 0.3]])).astype(int)
    assert np.all(with_car[r0:r1, col] == 0) and np.all(open_view[r0:r1, col] > 0)


def _clean_render():
    sim, pose = _world(2)
    images, depth, _ = render_cameras(CFG, sim.episode.map, pose, [], np.random.default_rng(0))
    road = road_surface(sim.episode.map, pose, CFG.bev)
    return images, depth, road


@pytest.mark.parametrize("weather", ["fog", "night"])
def test_visibility_falls_with_severity_and_with_range(weather: str) -> None:
    images, depth, road = _clean_render()
    none = np.zeros(CFG.bev.shape, bool)
    maps = []
    for sev in (0.0, 0.25, 0.5, 0.75, 1.0):
        _, clarity = degrade(images, depth, weather, sev, 0.0, np.random.default_rng(3))
        maps.append(bev_visibility(CFG.bev, CAMS, clarity, np.zeros((0, 6)), road, none))
    maps = np.stack(maps)
    seen = maps[0] > 0
    assert seen.mean() > 0.3
    # Cell by cell never more visible at a higher severity, and on average strictly less.
    assert np.all(np.diff(maps, axis=0) <= 1e-6)
    means = maps[:, seen].mean(axis=1)
    assert np.all(np.diff(means) < 0), means
    # Along the forward axis, visibility falls with range (to within 1e-3: where two cameras overlap the
    # better one wins, and their pixel depths differ by rounding).
    grid = CFG.bev
    col = int(grid.ego_to_pixel(np.array([0.0, 0.0]))[1])
    for m in maps[1:]:
        line = m[:, col]
        start = int(np.flatnonzero(line > 0)[0])
        assert np.all(np.diff(line[start:]) <= 1e-3), f"{weather}: not monotone in range: {line[start:]}"
        assert line[-1] < line[start] * 0.9


def test_glare_blanks_the_pixels_under_its_veil() -> None:
    images, depth, _ = _clean_render()
    out, clarity = degrade(images, depth, "glare", 1.0, 0.0, np.random.default_rng(4))
    blank = clarity < 0.05
    assert blank.any(), "a full-severity glare must blank part of the image"
    # Blank means washed out: those pixels are near white whatever the scene under them.
    assert out[blank].mean() > 200
    _, calm = degrade(images, depth, "glare", 0.2, 0.0, np.random.default_rng(4))
    assert calm[np.isfinite(depth)].min() > 0.25  # a mild glare dims the ground but blanks none of it


def test_generated_samples_carry_visibility_and_their_ambiguity_tags() -> None:
    s = generate_sample("navtest", 1, 0, CFG)
    v = s.bev_visibility
    assert v.dtype == np.float32 and v.shape == s.bev_semantic.shape
    assert 0.0 <= v.min() and v.max() <= 1.0
    # The 190 degree front rig cannot see straight behind the ego, and sees most of the road ahead.
    behind = CFG.bev.ego_to_pixel(np.array([-10.0, 0.0])).astype(int)
    ahead = CFG.bev.ego_to_pixel(np.array([10.0, 0.0])).astype(int)
    assert v[tuple(behind)] == 0.0 and v[tuple(ahead)] > 0.5
    assert {"marking_wear", "edge_softness_m"} <= set(s.metadata)


def test_boundary_factor_against_the_edge_distance() -> None:
    grid = BEVGrid(0.0, 16.0, 0.0, 16.0, 1.0)
    road = np.zeros(grid.shape, bool)
    road[:, :8] = True  # the edge is the line y = 8 m
    lines = np.zeros(grid.shape, bool)
    lines[:, 3] = True
    amb = Ambiguity(marking_wear=0.6, edge_softness_m=2.0)
    f = boundary_factor(grid, road, lines, amb)
    y = grid.pixel_centers()[..., 1]
    ref = np.clip(0.5 + 0.5 * np.abs(y - 8.0) / 2.0, 0.5, 1.0)
    ref[lines] *= 1.0 - 0.5 * 0.6
    np.testing.assert_allclose(f, ref, atol=1e-5)
    assert np.all(boundary_factor(grid, road, lines, CRISP) == 1.0)


def test_worn_markings_lose_paint_and_soft_edges_blur_the_kerb() -> None:
    sim, pose = _world(1)
    look = rig_lookup(CFG)
    from superad_scenes.render import draw_palette

    pal = draw_palette(np.random.default_rng(0))
    crisp = ground_texture(sim.episode.map, pose, look.grid, pal)
    worn = ground_texture(sim.episode.map, pose, look.grid, pal, Ambiguity(0.9, 0.0, 7))
    soft = ground_texture(sim.episode.map, pose, look.grid, pal, Ambiguity(0.0, 1.5, 7))
    paint = lambda tex: (np.abs(tex - np.array(pal.marking)).max(-1) < 1.0).sum()  # noqa: E731
    assert paint(crisp) > 100 and paint(worn) == 0
    # Blurred edges: many texels lie between the surface colours, which a crisp texture never has.
    mixed = lambda tex: np.abs(tex - np.array(pal.road)).max(-1) > 2.0  # noqa: E731
    between = lambda tex: (mixed(tex) & (np.abs(tex - np.array(pal.terrain)).max(-1) > 2.0)  # noqa: E731
                           & (np.abs(tex - np.array(pal.walkway)).max(-1) > 2.0)).mean()  # fmt: skip
    assert between(soft) > between(crisp) + 0.01


def test_bearing_search_hides_exactly_what_the_full_slab_test_hides() -> None:
    """``_Fan.hidden`` (the slab test on the (box, point) pairs whose bearings can meet) equals
    ``_blocked`` (every box against every point) bit for bit at the live points, and hides nothing
    elsewhere: random boxes around random fans of points in every direction, with boxes on rays, boxes
    around the camera and boxes straddling the bearings' -pi / pi cut."""
    from superad_scenes.visibility import _blocked, _Fan

    rng = np.random.default_rng(3)
    cam = np.array([1.5, 0.0, 1.6])
    hidden_total = 0
    for trial in range(40):
        yaw = float(rng.uniform(-np.pi, np.pi))
        pts = cam[:2] + rng.uniform(-40.0, 40.0, size=(int(rng.integers(1, 400)), 2))
        boxes = np.column_stack(
            [rng.uniform(-60, 60, (40, 2)), rng.uniform(-np.pi, np.pi, 40), rng.uniform(0.4, 12, (40, 2)),
             rng.uniform(0.3, 3.0, 40)]
        )  # fmt: skip
        on_ray = np.r_[(cam[:2] + pts[0]) / 2, 0.3, 1.0, 1.0, 1.5]  # halfway to the first point: hides it
        around = np.r_[cam[:2] + 0.2, 0.7, 4.0, 2.0, 1.0]  # the camera inside the box's footprint
        behind = np.r_[cam[0] - 10.0 * np.cos(yaw), cam[1] - 10.0 * np.sin(yaw), 0.0, 2.0, 6.0, 1.5]
        boxes = np.vstack([boxes, on_ray, around, behind])
        fan = _Fan.build(cam, pts, yaw)
        live = rng.random(len(pts)) < (0.5 if trial % 2 else 1.0)
        got = fan.hidden(boxes, live)
        want = _blocked(cam, pts, boxes) & live
        np.testing.assert_array_equal(got, want)
        hidden_total += int(want.sum())
    assert hidden_total > 0  # the boxes do hide points


def test_stored_cell_rays_serve_only_their_own_grid_and_camera() -> None:
    """camera_visibility keeps each (grid, camera)'s cell-to-pixel lookup between calls: interleaved calls
    over two grids and every camera, each with its own clarity map, equal the same calls made with the
    store emptied before each one."""
    from superad_scenes import visibility as vis

    grids = (CFG.bev, profile("smoke").bev)
    smoke_like = BEVGrid(-8.0, 24.0, -16.0, 16.0, 0.5)
    rng = np.random.default_rng(5)
    calls = [(g, cam, rng.uniform(0.1, 1.0, (CFG.image_height, CFG.image_width)).astype(np.float32))
             for _ in range(2) for g in (*grids, smoke_like) for cam in CAMS]  # fmt: skip
    stored = [vis.camera_visibility(g, cam, cl, CAR) for g, cam, cl in calls]
    for (g, cam, cl), got in zip(calls, stored):
        vis._CELL_RAYS.clear()
        np.testing.assert_array_equal(got, vis.camera_visibility(g, cam, cl, CAR))
    assert any(v.any() for v in stored)
