"""The renderer's and degradations' in-place and row-moving rewrites equal their original expressions.

``put_rows`` against fancy-index assignment; degrade's transmission, haze and sensor noise against the
one-line numpy expressions they replace, on random images, depths (sky included) and seeds.
"""

from __future__ import annotations

import numpy as np
import pytest

from superad_scenes.degrade import _haze, _sensor_noise, _transmission
from superad_scenes.rows import put_rows


def test_put_rows_matches_fancy_assignment() -> None:
    rng = np.random.default_rng(5)
    dst = rng.random((500, 3)).astype(np.float32)
    idx = rng.integers(0, 500, 300)  # repeated indices: the last row written wins in both
    rows = rng.random((300, 3)).astype(np.float32)
    ref = dst.copy()
    ref[idx] = rows
    put_rows(dst, idx, rows)
    assert dst.tobytes() == ref.tobytes()


def test_put_rows_rejects_mismatched_rows() -> None:
    with pytest.raises(ValueError):
        put_rows(np.zeros((4, 3), np.float32), np.arange(2), np.zeros((2, 3)))


@pytest.mark.parametrize("seed", range(3))
def test_degrade_kernels_match_their_expressions(seed: int) -> None:
    rng = np.random.default_rng(seed)
    depth = rng.uniform(0.5, 120.0, (64, 128)).astype(np.float32)
    depth[:20] = np.inf  # sky
    img = rng.uniform(0, 255, (64, 128, 3)).astype(np.float32)
    air = np.array([200.0, 205.0, 215.0], np.float32)
    for beta in (0.004, 0.0123, 0.075):
        t = _transmission(depth, beta)
        ref_t = np.exp(-beta * np.minimum(depth, 1e4)).astype(np.float32)
        assert t.dtype == np.float32 and t.tobytes() == ref_t.tobytes()
        t3 = np.repeat(ref_t[..., None], 3, axis=2)
        before = img.copy()
        assert _haze(img, t, air).tobytes() == (img * t3 + air * (1.0 - t3)).tobytes()
        assert img.tobytes() == before.tobytes()  # the caller's image is left as it was
    for sigma in (2.0, 5.3, 16.0):
        a, b = np.random.default_rng(seed), np.random.default_rng(seed)
        got = _sensor_noise(a, sigma, img.shape)
        assert got.tobytes() == b.normal(0.0, sigma, img.shape).astype(np.float32).tobytes()
        assert a.random() == b.random()  # the stream goes on from the same state


def test_face_shades_match_the_per_face_formula() -> None:
    """The stacked np.matmul shading of draw_boxes_rig against the former per-face BLAS products."""
    from superad_scenes import profile
    from superad_scenes.render import _SUN, _face_shades, rig_lookup

    cams = rig_lookup(profile("cpu")).cameras
    rng = np.random.default_rng(2)
    normals = rng.normal(0, 1, (600, 6, 3)) * rng.uniform(1e-4, 40, (600, 6, 1))
    normals[0, 0] = 0.0  # a degenerate face: the 1e-9 floor
    owner = sorted(rng.integers(0, len(cams), 600).tolist())
    got = _face_shades(normals, owner, cams, _SUN)
    for d in range(600):
        rot = cams[owner[d]].cam_to_ego[:3, :3].astype(np.float64)
        for f in range(6):
            n = normals[d, f]
            n_ego = rot @ (n / max(np.linalg.norm(n), 1e-9))
            assert got[d, f] == 0.55 + 0.45 * max(0.0, float(n_ego @ _SUN))
