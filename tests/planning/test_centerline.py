"""centerline_distance_map against a brute-force nearest-centerline-pixel distance."""

from __future__ import annotations

import numpy as np
import pytest

from superad_planning import CENTERLINE_CLASS, centerline_distance_map


def test_matches_brute_force_euclidean_distance() -> None:
    rng = np.random.default_rng(0)
    sem = rng.integers(0, 3, size=(24, 30)).astype(np.int64)
    sem[rng.random(sem.shape) < 0.03] = CENTERLINE_CLASS
    sem[5, 3:20] = CENTERLINE_CLASS
    res = 0.25
    dist = centerline_distance_map(sem, res)
    assert dist.dtype == np.float32 and dist.shape == sem.shape
    lines = np.argwhere(sem == CENTERLINE_CLASS)
    rows, cols = np.indices(sem.shape)
    ref = np.sqrt(((rows[..., None] - lines[:, 0]) ** 2 + (cols[..., None] - lines[:, 1]) ** 2).min(-1)) * res
    np.testing.assert_allclose(dist, ref, atol=1e-4)
    assert (dist[sem == CENTERLINE_CLASS] == 0).all()


def test_no_centerline_gives_nan_and_bad_input_is_rejected() -> None:
    assert np.isnan(centerline_distance_map(np.zeros((4, 4), np.int64), 1.0)).all()
    with pytest.raises(ValueError, match="resolution"):
        centerline_distance_map(np.zeros((4, 4), np.int64), 0.0)
    with pytest.raises(TypeError, match="integer"):
        centerline_distance_map(np.zeros((4, 4), np.float32), 1.0)
    with pytest.raises(ValueError, match=r"\(H, W\)"):
        centerline_distance_map(np.zeros((2, 4, 4), np.int64), 1.0)
