"""Closed-loop ego simulation: NAVSIM's LQR tracker driving a kinematic bicycle, batched over proposals.

A reference is a batch of global rear-axle poses (P, num_steps + 1, 3) at dt; the result is the batch
of simulated states (P, num_steps + 1, 11) with columns STATE_FIELDS. Only the reference poses drive
the tracker (planner velocities are ignored), as in nuPlan's BatchLQRTracker.
"""

from __future__ import annotations

from functools import lru_cache

import numpy as np

from superad_eval.config import EvalMode, SimulatorConfig, VehicleParameters
from superad_eval.geometry import wrap_angle

#: Columns of a simulated state (nuPlan StateIndex); pose, velocity and acceleration at the rear axle,
#: velocity and acceleration in the ego frame.
STATE_FIELDS = (
    "x",
    "y",
    "heading",
    "vx",
    "vy",
    "ax",
    "ay",
    "steering_angle",
    "steering_rate",
    "angular_velocity",
    "angular_acceleration",
)
X, Y, HEADING, VX, VY, AX, AY, STEER, STEER_RATE, OMEGA, OMEGA_DOT = range(11)


def initial_state(ego_state: np.ndarray) -> np.ndarray:
    """The 11-column state of a (7,) ego state: steering, steering rate, yaw rate and its rate all zero."""
    s = np.zeros(11)
    s[:7] = ego_state
    return s


@lru_cache(maxsize=8)
def _structure(n: int, dt: float) -> np.ndarray:
    """Rows r_k (n, n) mapping [x0, d_0 .. d_{n-2}] to x0 + sum_{j<k} d_j dt (the profile at step k)."""
    r = np.zeros((n, n))
    r[:, 0] = 1.0
    for k in range(n):
        r[k, 1 : k + 1] = dt
    return r


def _acceleration_regulariser(n: int, mode: EvalMode) -> np.ndarray:
    """The (n - 2, n) matrix R whose ||R [v0, a_0 .. a_{n-2}]||^2 the velocity fit penalises.

    SPEC: rows a_{k+1} - a_k (true first differences, the documented jerk penalty). NAVSIM:
    `_make_banded_difference_matrix` writes the +1 band, then assigns the -1 band over columns that
    overlap it, so only the last row keeps its +1: rows -a_k (k < n - 3) and a_{n-2} - a_{n-3}, an
    effective ridge penalty on all but the last acceleration.
    """
    rows = n - 2
    idx = np.arange(rows)
    band = np.zeros((rows, n - 1))
    band[idx, idx] = -1.0
    if mode == EvalMode.SPEC:
        band[idx, idx + 1] = 1.0
    elif rows:
        band[rows - 1, rows] = 1.0
    reg = np.zeros((rows, n))
    reg[:, 1:] = band
    return reg


@lru_cache(maxsize=8)
def _velocity_solver(n: int, dt: float, jerk_penalty: float, mode: EvalMode = EvalMode.SPEC) -> np.ndarray:
    """Matrix (n, n) mapping A^T y to [v0, a_0 .. a_{n-2}] for the regularised velocity fit.

    With rows dt * r_k * (cos, sin) the normal matrix A^T A = dt^2 sum r_k r_k^T does not depend on
    the headings, so the pseudo-inverse is shared by every proposal and scene.
    """
    r = _structure(n, dt)
    ata = dt * dt * r.T @ r
    reg = _acceleration_regulariser(n, mode)
    return np.linalg.pinv(ata + jerk_penalty * reg.T @ reg)


def fit_profiles(poses: np.ndarray, cfg: SimulatorConfig) -> tuple[np.ndarray, np.ndarray]:
    """Velocity and curvature profiles (P, N) fitted to reference poses (P, N + 1, 3).

    Regularised least squares of nuPlan's `get_velocity_curvature_profiles_with_derivatives_from_poses`:
    displacements are explained by a speed v_k = v0 + sum a_j dt along the start heading of each step
    (the penalty on a follows `cfg.mode`, see `_acceleration_regulariser`), heading increments by
    v_k dt kappa_k with kappa_k = kappa0 + sum kappa_dot_j dt (ridge penalties on kappa_dot, kappa0).
    """
    dt = cfg.dt
    n = poses.shape[1] - 1
    r = _structure(n, dt)
    dxy = np.diff(poses[:, :, :2], axis=1)  # (P, N, 2)
    h = poses[:, :-1, 2]
    along = dxy[..., 0] * np.cos(h) + dxy[..., 1] * np.sin(h)  # (P, N)
    aty = dt * along @ r  # (P, N)
    sol = aty @ _velocity_solver(n, dt, cfg.jerk_penalty, cfg.mode).T
    velocity = sol @ r.T  # (P, N): v_k = v0 + sum_{j<k} a_j dt

    dtheta = wrap_angle(np.diff(poses[:, :, 2], axis=1))  # (P, N)
    w = velocity * dt
    if np.isfinite(w).all() and np.isfinite(dtheta).all():
        ata, aty_k = _curvature_normal_equations(w, dtheta, dt)
    else:  # inf * 0 entries of the design make NaNs that only the dense products reproduce
        a = w[:, :, None] * r[None]  # (P, N, N)
        ata = np.einsum("pki,pkj->pij", a, a)
        aty_k = np.einsum("pki,pk->pi", a, dtheta)
    reg = np.full(n, cfg.curvature_rate_penalty)
    reg[0] = cfg.initial_curvature_penalty
    # In place: the same additions as `ata + diag(reg)`, without a fresh (P, N, N) array (its page
    # faults cost ten times the additions).
    np.add(ata, np.diag(reg)[None], out=ata)
    # The ridge terms make the normal matrix positive definite, so a solve equals NAVSIM's pseudo-inverse.
    sol_k = np.linalg.solve(ata, aty_k[..., None])[..., 0]
    curvature = sol_k @ r.T
    return velocity, curvature


def _curvature_normal_equations(
    w: np.ndarray, dtheta: np.ndarray, dt: float
) -> tuple[np.ndarray, np.ndarray]:
    """A^T A (P, N, N) and A^T dtheta (P, N) of the curvature fit's design A[p, k, i] = w[p, k] r[k, i]
    (w = v dt and dtheta (P, N), finite; r = `_structure`), bit for bit as
    `np.einsum("pki,pkj->pij", A, A)` and `np.einsum("pki,pk->pi", A, dtheta)` give them, in O(P N^2)
    without building A.

    Those einsums add their products one k at a time in ascending order from +0 (checked in
    tests/eval/test_exact_speedups.py). Row r_k is 1 in column 0, dt in columns 1..k and 0 beyond, so
    the nonzero products are w w (entry (0, 0)), w (w dt) (row and column 0, k >= j), (w dt)^2 (entry
    (i, j), k >= max(i, j)), w dtheta (entry 0) and (w dt) dtheta (entry i, k >= i). A sum that starts
    at +0 never becomes -0, so leaving out the zero products changes no partial sum: each entry is a
    suffix sum over k of one of these (P, N) terms, accumulated here in the same ascending order.
    """
    p, n = w.shape
    wd = w * dt  # A[k, i] for 1 <= i <= k (A[k, 0] = w * 1.0 = w)
    terms = np.stack([w * w, w * wd, wd * wd, w * dtheta, wd * dtheta], axis=1)  # (P, 5, N)
    suffix = np.zeros((p, 5, n))  # suffix[:, c, m]: sum over k >= m of terms[:, c, k], ascending k
    for k in range(n):
        suffix[:, :, : k + 1] += terms[:, :, k, None]
    idx = np.arange(n)
    ata = suffix[:, 2][:, np.maximum(idx[:, None], idx[None, :])]
    ata[:, 0, :] = suffix[:, 1]
    ata[:, :, 0] = suffix[:, 1]
    ata[:, 0, 0] = suffix[:, 0, 0]
    aty = suffix[:, 4].copy()
    aty[:, 0] = suffix[:, 3, 0]
    return ata, aty


@lru_cache(maxsize=8)
def _horizon_sums(h: int) -> dict[str, float]:
    """Sums over k = 0 .. h-1 of the polynomials in k that the composed lateral model needs."""
    k = np.arange(h, dtype=np.float64)
    tri = k * (k - 1) / 2  # sum_{m<k} m
    sq = (k - 1) * k * (2 * k - 1) / 6  # sum_{m<k} m^2
    return {
        "k1": float(k.sum()),
        "k2": float((k * k).sum()),
        "a1": float(tri.sum()),
        "a2": float((k * tri).sum()),
        "b2": float(sq.sum()),
        "b4": float((k * sq).sum()),
    }


def _curvature_window_sums(curvature: np.ndarray, h: int) -> tuple[np.ndarray, ...]:
    """Per step i, weighted sums (P, N) of the tracker's curvature window kappa[i : i + h] (padded with
    kappa[ref_idx], ref_idx = min(i + h, N - 1)): sum kappa, sum k kappa and the three weights that the
    curvature term of the composed lateral model contracts with."""
    n = curvature.shape[1]
    i = np.arange(n)[:, None]
    k = np.arange(h)[None, :]
    ref_idx = np.minimum(i + h, n - 1)
    window = curvature[:, np.minimum(i + k, ref_idx)]  # (P, N, H)
    kf = np.arange(h, dtype=np.float64)
    d = _horizon_sums(h)["k1"] - kf * (kf + 1) / 2  # sum_{k>m} k
    c1 = h - 1 - kf  # number of later steps
    weights = np.stack([np.ones(h), kf, c1, d + kf * c1, kf * d])  # (5, H)
    sums = np.einsum("pnh,wh->wpn", window, weights)
    return tuple(sums)


def _lateral_command(
    e0: np.ndarray,
    psi0: np.ndarray,
    delta0: np.ndarray,
    v: np.ndarray,
    accel: np.ndarray,
    kappa_sums: tuple[np.ndarray, ...],
    cfg: SimulatorConfig,
    wheel_base: float,
) -> np.ndarray:
    """Steering-rate command (P,) of the one-step lateral LQR over the tracking horizon.

    The H linearised steps e' = e + v_k dt psi, psi' = psi + v_k dt delta / L - v_k kappa_k dt,
    delta' = delta + dt u with v_k = v + accel dt k and u held constant compose into
    x_H = A x_0 + B u + g. Written out, every entry is a polynomial in (v, accel) whose coefficients are
    sums over k (and, for g, curvature-weighted sums), so it is evaluated in closed form here; the
    test suite checks it against the explicit product of the H matrices. Then
    u = -(B^T Q B + R)^-1 B^T Q (A x_0 + g) with the heading and steering entries angle-wrapped.
    """
    tau = cfg.dt
    h = cfg.tracking_horizon
    s = _horizon_sums(h)
    L = wheel_base
    sk0, sk1, c1, c2, c3 = kappa_sums
    at = accel * tau
    # Products that several sums share, each computed once (the same operands and operations).
    vv, vat, atat = v * v, v * at, at * at
    lin = h * v + at * s["k1"]
    sum_w = tau * lin
    sum_w_psi_d = tau * tau / L * (vv * s["k1"] + vat * (s["a1"] + s["k2"]) + atat * s["a2"])
    sum_w_psi_u = tau**3 / L * (vv * s["a1"] + vat * (s["b2"] + s["a2"]) + atat * s["b4"])
    sum_w_psi_g = -tau * tau * (vv * c1 + vat * c2 + atat * c3)
    sum_inc_d = tau / L * lin
    sum_inc_u = tau * tau / L * (v * s["k1"] + at * s["k2"])
    sum_inc_g = -tau * (v * sk0 + at * sk1)
    e_zero = e0 + sum_w * psi0 + sum_w_psi_d * delta0 + sum_w_psi_g
    psi_zero = wrap_angle(psi0 + sum_inc_d * delta0 + sum_inc_g)
    delta_zero = wrap_angle(delta0)
    e_b, psi_b, delta_b = sum_w_psi_u, sum_inc_u, h * tau
    q_e, q_psi, q_d = cfg.q_lateral
    num = q_e * e_b * e_zero + q_psi * psi_b * psi_zero + q_d * delta_b * delta_zero
    den = q_e * e_b**2 + q_psi * psi_b**2 + q_d * delta_b**2 + cfg.r_lateral
    return -num / den


def simulate(
    reference: np.ndarray,
    ego_state: np.ndarray,
    cfg: SimulatorConfig | None = None,
    vehicle: VehicleParameters | None = None,
) -> np.ndarray:
    """Simulated states (P, N + 1, 11) tracking reference poses (P, N + 1, 3) from the ego state(s):
    one (7,) state shared by all rows, or (P, 7) (one per row, so several scenes share a batch).

    State 0 is the initial ego state; each step runs the LQR tracker (stopping controller below
    0.2 m/s) and propagates the kinematic bicycle with first-order actuator lags (spec §9). Rows
    are independent: batching them changes no result.
    """
    cfg = cfg or SimulatorConfig()
    vehicle = vehicle or VehicleParameters()
    if reference.ndim != 3 or reference.shape[2] != 3:
        raise ValueError(f"simulate: reference must have shape (P, N + 1, 3), got {reference.shape}")
    p, n1, _ = reference.shape
    n = n1 - 1
    dt = cfg.dt
    L = vehicle.wheel_base
    velocity, curvature = fit_profiles(reference, cfg)
    ego = np.asarray(ego_state, dtype=np.float64)
    if ego.shape not in ((7,), (p, 7)):
        raise ValueError(f"simulate: ego_state must have shape (7,) or ({p}, 7), got {ego.shape}")
    # Column-major work buffer (11, N + 1, P): each step reads and writes contiguous (P,) rows, and the
    # per-step inputs below are transposed to (N + 1, P) once. Every value gets the operations of the
    # row-major formulation, in the same order; VY and AY stay 0.
    cols = np.zeros((11, n1, p))
    cols[:7, 0] = ego.T if ego.ndim == 2 else ego[:, None]
    b_lon = cfg.tracking_horizon * dt
    gain_lon = b_lon * cfg.q_longitudinal / (b_lon * b_lon * cfg.q_longitudinal + cfg.r_longitudinal)
    hzn = cfg.tracking_horizon
    ksums = [np.ascontiguousarray(k.T) for k in _curvature_window_sums(curvature, hzn)]
    ref_x, ref_y, ref_h = (np.ascontiguousarray(reference[:, :, c].T) for c in range(3))
    sin_ref, cos_ref = np.sin(ref_h), np.cos(ref_h)
    v_refs = np.ascontiguousarray(velocity.T)
    k_acc = dt / (dt + cfg.accel_time_constant)
    k_steer = dt / (dt + cfg.steering_time_constant)
    stop_v, max_steer = cfg.stopping_velocity, cfg.max_steering_angle
    x, y, hd, v, ax, steer, omega = (cols[c, 0] for c in (X, Y, HEADING, VX, AX, STEER, OMEGA))
    tan_steer = np.tan(steer)  # tan of this step's steering angle, carried over from the omega update
    for i in range(n):
        v_ref = v_refs[min(i + hzn, n - 1)]
        dx, dy = x - ref_x[i], y - ref_y[i]
        e = -dx * sin_ref[i] + dy * cos_ref[i]
        psi = wrap_angle(hd - ref_h[i])
        stop = (v_ref <= stop_v) & (v <= stop_v)
        dv = v - v_ref
        accel_cmd = np.where(stop, -cfg.stopping_gain * dv, -gain_lon * dv)
        kappa_i = tuple(k[i] for k in ksums)
        steer_rate_cmd = _lateral_command(e, psi, steer, v, accel_cmd, kappa_i, cfg, L)
        steer_rate_cmd = np.where(stop, 0.0, steer_rate_cmd)

        a_new = np.add(ax, k_acc * (accel_cmd - ax), out=cols[AX, i + 1])
        ideal = steer + dt * steer_rate_cmd
        delta_tmp = steer + k_steer * (ideal - steer)
        rate_new = np.divide(delta_tmp - steer, dt, out=cols[STEER_RATE, i + 1])
        dtv = dt * v
        x = np.add(x, dtv * np.cos(hd), out=cols[X, i + 1])
        y = np.add(y, dtv * np.sin(hd), out=cols[Y, i + 1])
        cols[HEADING, i + 1] = wrap_angle(hd + dtv * tan_steer / L)
        hd = cols[HEADING, i + 1]
        v = np.add(v, dt * a_new, out=cols[VX, i + 1])
        ax = a_new
        steer = np.clip(steer + dt * rate_new, -max_steer, max_steer, out=cols[STEER, i + 1])
        tan_steer = np.tan(steer)
        new_omega = np.divide(v * tan_steer, L, out=cols[OMEGA, i + 1])
        np.divide(new_omega - omega, dt, out=cols[OMEGA_DOT, i + 1])
        omega = new_omega
    return np.ascontiguousarray(cols.transpose(2, 1, 0))


def simulate_many(
    references: list[np.ndarray],
    ego_states: list[np.ndarray],
    cfg: SimulatorConfig | None = None,
    vehicle: VehicleParameters | None = None,
) -> list[np.ndarray]:
    """`simulate` for several scenes in one batch: references[i] (P_i, N + 1, 3) from ego_states[i] (7,).

    Returns the list of (P_i, N + 1, 11) states; one batch amortises the per-step numpy overhead.
    """
    if not references:
        return []
    counts = [len(r) for r in references]
    egos = np.concatenate([np.repeat(np.asarray(e)[None], c, axis=0) for e, c in zip(ego_states, counts)])
    states = simulate(np.concatenate(references, axis=0), egos, cfg, vehicle)
    return np.split(states, np.cumsum(counts)[:-1])
