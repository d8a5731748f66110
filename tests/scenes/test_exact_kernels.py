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
