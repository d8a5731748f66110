"""Comfort metrics: v2 history comfort (HC), v1 comfort (C) and v2 two-frame extended comfort (EC).

All use `scipy.signal.savgol_filter` with NAVSIM's exact windows (including the even window 8 and the
yaw window 5 that ignores the configured 15), `mode='interp'`, and round every extracted signal to
8 decimals before comparing (spec §5.8, §5.9). States are (P, n, 11) arrays, columns STATE_FIELDS.

Leading axes before P batch independent calls: states (S, P, n, 11) give each s the floats of a call
with states[s] alone. The filters are matmuls, and a 3-D matmul runs one BLAS product per leading
index with that slice's shape, whereas one (S P, n) product may sum in another order (BLAS picks its
kernel by shape); every other step is elementwise or reduces along the last axis row by row.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache

import numpy as np
from scipy.signal import savgol_filter

from superad_eval.simulation import AX, AY, HEADING, OMEGA, OMEGA_DOT

DECIMALS = 8

#: Strict open bounds of the comfort checks (nuPlan / NAVSIM `pdm_comfort_metrics`).
LON_ACCEL = (-4.05, 2.40)
LAT_ACCEL = 4.89
JERK_MAGNITUDE = 8.37
LON_JERK = 4.13
YAW_ACCEL = 1.93
YAW_RATE = 0.95


@dataclass(frozen=True)
class ExtendedComfortThresholds:
    """EC limits on the RMS difference between two consecutive frames' overlapping plans."""

    acceleration: float = 0.7
    """RMS of |a| differences, m/s^2."""
    jerk: float = 0.5
    """RMS of jerk differences, m/s^3."""
    yaw_rate: float = 0.1
    """RMS of yaw-rate differences, rad/s."""
    yaw_accel: float = 0.1
    """RMS of yaw-acceleration differences, rad/s^2."""


@lru_cache(maxsize=64)
def savgol_operator(n: int, window: int, poly: int, deriv: int, delta: float) -> np.ndarray:
    """The (n, n) matrix M with savgol_filter(x) == M @ x for length-n signals (mode='interp').

    The filter, edge polynomial fits included, is linear in x, so applying scipy to the identity gives
    its exact matrix; a matmul then replaces scipy's per-call setup (~1 ms) and agrees with
    `savgol_filter` to ~1e-13 (tests/eval/test_comfort_operator.py).
    """
    w = min(window, n)
    m = savgol_filter(np.eye(n), window_length=w, polyorder=poly, deriv=deriv, delta=delta, axis=0)
    m.setflags(write=False)
    return m


def _sg(x: np.ndarray, window: int, poly: int, deriv: int = 0, delta: float = 1.0) -> np.ndarray:
    """savgol_filter along the last axis, rounded to 8 decimals as NAVSIM does after every extraction."""
    m = savgol_operator(x.shape[-1], window, poly, deriv, float(delta))
    return np.round(x @ m.T, DECIMALS)


def _within(x: np.ndarray, lo: float, hi: float) -> np.ndarray:
    return ((x > lo) & (x < hi)).all(axis=-1)


def _comfortable(*signals: np.ndarray) -> np.ndarray:
    """1.0 where all six signals (lon accel, lat accel, jerk magnitude, lon jerk, yaw accel, yaw rate;
    each (..., P, n)) stay strictly inside their bounds at every sample, else 0.0; shape (..., P)."""
    bounds = (
        LON_ACCEL,
        (-LAT_ACCEL, LAT_ACCEL),
        (-JERK_MAGNITUDE, JERK_MAGNITUDE),
        (-LON_JERK, LON_JERK),
        (-YAW_ACCEL, YAW_ACCEL),
        (-YAW_RATE, YAW_RATE),
    )
    ok = np.ones(signals[0].shape[:-1], dtype=bool)
    for sig, (lo, hi) in zip(signals, bounds, strict=True):
        ok &= _within(sig, lo, hi)
    return ok.astype(np.float64)


def _center_ax(states: np.ndarray, rear_axle_to_center: float) -> np.ndarray:
    # NAVSIM's rear-axle -> centre conversion adds d (omega^2 + omega_dot) to the x component only.
    return states[..., AX] + rear_axle_to_center * (states[..., OMEGA] ** 2 + states[..., OMEGA_DOT])


def history_comfort(states: np.ndarray, dt: float, rear_axle_to_center: float) -> np.ndarray:
    """HC (..., P) in {0, 1} of padded states (..., P, n, 11): history then simulation, uniform time axis
    dt (leading axes: independent calls, see the module docstring)."""
    ax_c = _center_ax(states, rear_axle_to_center)
    ay = states[..., AY]
    lon_acc = _sg(ax_c, 8, 2)
    lat_acc = _sg(ay, 8, 2)
    mag = _sg(np.hypot(states[..., AX], ay), 8, 2)
    jerk_mag = _sg(mag, 15, 2, deriv=1, delta=dt)
    lon_jerk = _sg(lon_acc, 15, 2, deriv=1, delta=dt)
    yaw = np.unwrap(states[..., HEADING], axis=-1)
    yaw_acc = _sg(yaw, 5, 3, deriv=2, delta=dt)
    yaw_rate = _sg(yaw, 5, 2, deriv=1, delta=dt)
    return _comfortable(lon_acc, lat_acc, jerk_mag, lon_jerk, yaw_acc, yaw_rate)


def comfort_v1(states: np.ndarray, dt: float) -> np.ndarray:
    """v1 C (P,) in {0, 1} on the simulated states (P, n, 11), rear-axle accelerations, v1 windows."""
    n = states.shape[1]
    ax, ay = states[..., AX], states[..., AY]
    lon_acc = _sg(ax, n, 2)
    lat_acc = _sg(ay, n, 2)
    jerk_mag = _sg(_sg(np.hypot(ax, ay), 8, 2), n, 2, deriv=1, delta=dt)
    lon_jerk = _sg(_sg(ax, 8, 2), n, 2, deriv=1, delta=dt)
    yaw = np.unwrap(states[..., HEADING], axis=-1)
    yaw_acc = _sg(yaw, 5, 3, deriv=2, delta=dt)
    yaw_rate = _sg(yaw, 5, 2, deriv=1, delta=dt)
    return _comfortable(lon_acc, lat_acc, jerk_mag, lon_jerk, yaw_acc, yaw_rate)


def _ec_features(states: np.ndarray, dt: float) -> tuple[np.ndarray, ...]:
    acc = _sg(np.hypot(states[..., AX], states[..., AY]), 8, 2)
    jerk = _sg(acc, 15, 2, deriv=1, delta=dt)
    yaw = np.unwrap(states[..., HEADING], axis=-1)
    return acc, jerk, _sg(yaw, 5, 2, deriv=1, delta=dt), _sg(yaw, 5, 2, deriv=2, delta=dt)


def extended_comfort(
    current: np.ndarray,
    previous: np.ndarray,
    time_gap: float,
    dt: float = 0.1,
    thresholds: ExtendedComfortThresholds | None = None,
) -> float:
    """EC in {0, 1} between this frame's simulated states (n, 11) and the previous frame's (n, 11).

    The previous plan started `time_gap` s earlier (0 < gap < 0.55); the overlap is current[: n - s]
    against previous[s:], s = round(gap / dt) (36 samples for the usual 0.5 s).
    """
    th = thresholds or ExtendedComfortThresholds()
    rms = extended_comfort_rms(current, previous, time_gap, dt)
    ok = rms[0] <= th.acceleration and rms[1] <= th.jerk and rms[2] <= th.yaw_rate and rms[3] <= th.yaw_accel
    return 1.0 if ok else 0.0


def extended_comfort_rms(
    current: np.ndarray, previous: np.ndarray, time_gap: float, dt: float = 0.1
) -> tuple[float, float, float, float]:
    """The four RMS differences EC thresholds (acceleration m/s^2, jerk m/s^3, yaw rate rad/s, yaw
    acceleration rad/s^2) over the overlap of two frames' simulated states (n, 11); see
    `extended_comfort`. Diagnostics read them to say which term fails."""
    rms = extended_comfort_rms_batch(current[None], previous[None], np.array([time_gap]), dt)[0]
    acc, jerk, yaw_rate, yaw_acc = (float(v) for v in rms)
    return acc, jerk, yaw_rate, yaw_acc


def extended_comfort_rms_batch(
    current: np.ndarray, previous: np.ndarray, time_gaps: np.ndarray, dt: float = 0.1
) -> np.ndarray:
    """`extended_comfort_rms` of E frame pairs: states current (E, n, 11), previous (E, n, 11) and the
    gaps (E,) s; returns (E, 4). Pairs with the same overlap are filtered together, each pair's two
    overlaps as one (2, n - s) call (a slice of an (E_s, 2, n - s) matmul), and each mean runs along its
    own row, so every pair gets the floats of a call of its own."""
    gaps = np.asarray(time_gaps, dtype=np.float64)
    bad = ~((gaps > 0.0) & (gaps < 0.55))
    if bad.any():
        raise ValueError(f"extended_comfort: time gap {gaps[bad][0]} s between frames is outside (0, 0.55)")
    shift = np.array([int(round(g / dt)) for g in gaps.tolist()], dtype=np.int64)
    n = current.shape[1]
    out = np.empty((len(gaps), 4))
    for s in np.unique(shift).tolist():
        rows = np.flatnonzero(shift == s)
        pair = np.stack([current[rows, : n - s], previous[rows, s:]], axis=1)  # (E_s, 2, n - s, 11)
        feats = _ec_features(pair, dt)
        out[rows] = np.stack([np.sqrt(np.mean((f[:, 0] - f[:, 1]) ** 2, axis=-1)) for f in feats], axis=-1)
    return out


def extended_comfort_batch(
    current: np.ndarray,
    previous: np.ndarray,
    time_gaps: np.ndarray,
    dt: float = 0.1,
    thresholds: ExtendedComfortThresholds | None = None,
) -> np.ndarray:
    """`extended_comfort` (E,) of E frame pairs (states (E, n, 11) each, gaps (E,) s)."""
    th = thresholds or ExtendedComfortThresholds()
    rms = extended_comfort_rms_batch(current, previous, time_gaps, dt)
    ok = (
        (rms[:, 0] <= th.acceleration)
        & (rms[:, 1] <= th.jerk)
        & (rms[:, 2] <= th.yaw_rate)
        & (rms[:, 3] <= th.yaw_accel)
    )
    return ok.astype(np.float64)
