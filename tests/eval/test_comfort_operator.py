"""The cached Savitzky-Golay matrices reproduce scipy.signal.savgol_filter with NAVSIM's settings."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.signal import savgol_filter

from superad_eval.comfort import savgol_operator


@pytest.mark.parametrize(
    ("n", "window", "poly", "deriv"),
    [
        (55, 8, 2, 0),
        (55, 15, 2, 1),
        (55, 5, 3, 2),
        (55, 5, 2, 1),
        (36, 8, 2, 0),
        (36, 5, 2, 2),
        (41, 41, 2, 0),
        (4, 8, 2, 0),
    ],
)
def test_operator_matches_scipy(n: int, window: int, poly: int, deriv: int) -> None:
    x = np.random.default_rng(n + window).normal(size=(3, n)) * 5
    w = min(window, n)
    if poly >= w:
        pytest.skip("scipy needs polyorder < window")
    ref = savgol_filter(x, window_length=w, polyorder=poly, deriv=deriv, delta=0.1, axis=-1)
    got = x @ savgol_operator(n, window, poly, deriv, 0.1).T
    np.testing.assert_allclose(got, ref, rtol=0, atol=1e-10 * max(1.0, np.abs(ref).max()))


def test_even_window_half_sample_shift() -> None:
    # The spec's check: smoothing t^2 with the even window 8 returns 0.45^2 at t = 0.4 (interior sample).
    t = np.arange(20) * 0.1
    out = t**2 @ savgol_operator(20, 8, 2, 0, 0.1).T
    assert out[4] == pytest.approx(0.45**2)
