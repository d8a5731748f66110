"""``softblur.blurred_at`` equals the full ``cv2.GaussianBlur`` of the surface colours, bit for bit.

The renderer used to blur the whole float texture of an ambiguous scene; it now blurs crops around the
texels the cameras read near surface edges and gives the others the blur of a uniform patch. These tests
pin that the two agree on generated label rasters (random polygons, texels everywhere including the
image's borders and its last columns, widths with and without a scalar tail) and on real scenes' grounds.
"""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from superad_scenes import profile
from superad_scenes.generate import simulate_scene
from superad_scenes.render import _surface_colours, _surfaces, draw_palette, rig_lookup, surface_layer
from superad_scenes.softblur import blurred_at


def _full(labels: np.ndarray, colours: np.ndarray, sigma: float) -> np.ndarray:
    lut = np.zeros((1, 256, 3), np.float32)
    lut[0, : len(colours)] = colours
    return cv2.GaussianBlur(cv2.LUT(cv2.merge([labels] * 3), lut), (0, 0), sigma).reshape(-1, 3)


def _random_labels(rng: np.random.Generator, h: int, w: int) -> np.ndarray:
    labels = np.zeros((h, w), np.uint8)
    for _ in range(int(rng.integers(2, 9))):
        centre = rng.uniform([0, 0], [w, h])
        pts = centre + rng.normal(0, rng.uniform(5, 0.4 * min(h, w)), (int(rng.integers(3, 7)), 2))
        cv2.fillPoly(labels, [np.round(pts).astype(np.int32)], int(rng.integers(1, 3)))
    return labels


@pytest.mark.parametrize("seed", range(6))
@pytest.mark.parametrize(("h", "w"), [(380, 704), (273, 546), (150, 301)])
def test_matches_full_blur_on_generated_labels(seed: int, h: int, w: int) -> None:
    rng = np.random.default_rng(seed)
    labels = _random_labels(rng, h, w)
    colours = rng.uniform(0, 255, (3, 3)).astype(np.float32)
    # Texels all over, plus the border rows and columns (where the blur reflects and the scalar tail
    # runs), sorted and unique as RigLookup.texels is.
    cols, rows = np.arange(w), np.arange(h)
    edge = np.concatenate([cols, (h - 1) * w + cols, rows * w, rows * w + w - 1])
    texels = np.unique(np.concatenate([rng.choice(h * w, h * w // 20, replace=False), edge]))
    for sigma in (1.2, rng.uniform(1.2, 6.0), 6.0):
        want = _full(labels, colours, sigma)[texels]
        assert blurred_at(labels, colours, sigma, texels).tobytes() == want.tobytes()


def test_uniform_labels_take_the_uniform_patch_value() -> None:
    labels = np.full((120, 200), 2, np.uint8)
    colours = np.array([[1.0, 2.0, 3.0], [4.0, 5.0, 6.0], [93.7, 101.3, 77.1]], np.float32)
    texels = np.arange(0, 120 * 200, 7)
    want = _full(labels, colours, 4.3)[texels]
    assert blurred_at(labels, colours, 4.3, texels).tobytes() == want.tobytes()


@pytest.mark.parametrize("profile_name", ["smoke", "cpu"])
def test_matches_full_blur_on_scene_grounds(profile_name: str) -> None:
    cfg = profile(profile_name)
    look = rig_lookup(cfg)
    rng = np.random.default_rng(3)
    for index in range(3):
        sim = simulate_scene("navtest", index, 0, cfg)
        labels = surface_layer(sim.episode.map, sim.frames.ego[3, :3], look.grid)
        pal = draw_palette(rng)
        for soft in (0.3, 0.9, 1.5):
            sigma = soft / look.grid.resolution
            want = cv2.GaussianBlur(_surfaces(labels, pal), (0, 0), sigma).reshape(-1, 3)[look.texels]
            got = blurred_at(labels, _surface_colours(pal), sigma, look.texels)
            assert got.tobytes() == want.tobytes()
