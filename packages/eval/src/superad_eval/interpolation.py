"""Resampling to the 10 Hz scoring grid: planned poses, logged objects and the ego history."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from superad_eval.geometry import relative_to_global
from superad_eval.types import FRAME_INTERVAL_S, TRAJECTORY_INTERVAL_S, ScoringScene, Trajectory


def interpolate_poses(times: np.ndarray, poses: np.ndarray, query: np.ndarray) -> np.ndarray:
    """Linear interpolation of poses (K, 3) at `times` (K,) to `query` (Q,), headings unwrapped first.

    Query times are clipped to [times[0], times[-1]] as nuPlan's InterpolatedTrajectory does.
    """
    q = np.clip(query, times[0], times[-1])
    heading = np.unwrap(poses[:, 2])
    return np.stack(
        [np.interp(q, times, poses[:, 0]), np.interp(q, times, poses[:, 1]), np.interp(q, times, heading)],
        axis=-1,
    )


def scoring_times(num_steps: int, dt: float) -> np.ndarray:
    """The num_steps + 1 scoring times 0, dt, ..., num_steps * dt (s, relative to t = 0)."""
    return np.arange(num_steps + 1) * dt


def reference_from_trajectory(
    scene: ScoringScene, trajectory: Trajectory, num_steps: int = 40, dt: float = 0.1
) -> np.ndarray:
    """Global rear-axle poses (num_steps + 1, 3) of a planned trajectory on the scoring grid.

    The t = 0 ego pose is prepended to the 8 planned poses (which become global via the t = 0 rear
    axle) and the sequence is interpolated linearly, heading on the unwrapped angle (NAVSIM §8).
    """
    ego = scene.ego_state
    poses = np.concatenate([ego[None, :3], relative_to_global(ego[:3], trajectory.poses)], axis=0)
    times = np.arange(len(poses)) * TRAJECTORY_INTERVAL_S
    return interpolate_poses(times, poses, scoring_times(num_steps, dt))


def references_from_trajectories(
    scenes: Sequence[ScoringScene], trajectories: Sequence[Trajectory], num_steps: int = 40, dt: float = 0.1
) -> np.ndarray:
    """`reference_from_trajectory` of scene i and trajectory i for every i, (S, num_steps + 1, 3), with
    one set of numpy calls: the frame change and the unwrap are elementwise (the unwrap's cumulative sum
    runs along each row in order), and `np.interp` is restated for rows sharing one abscissa
    (`_interp_rows`), so every row holds the floats of its own call."""
    if not scenes:
        return np.zeros((0, num_steps + 1, 3))
    ego = np.stack([sc.ego_state[:3] for sc in scenes])  # (S, 3)
    planned = np.stack([tr.poses for tr in trajectories])  # (S, 8, 3)
    c, s = np.cos(ego[:, 2])[:, None], np.sin(ego[:, 2])[:, None]
    glob = np.empty_like(planned)
    glob[..., 0] = ego[:, 0, None] + c * planned[..., 0] - s * planned[..., 1]  # `relative_to_global`
    glob[..., 1] = ego[:, 1, None] + s * planned[..., 0] + c * planned[..., 1]
    glob[..., 2] = ego[:, 2, None] + planned[..., 2]
    poses = np.concatenate([ego[:, None], glob], axis=1)  # (S, 9, 3)
    times = np.arange(poses.shape[1]) * TRAJECTORY_INTERVAL_S
    query = scoring_times(num_steps, dt)
    q = np.clip(query, times[0], times[-1])
    heading = np.unwrap(poses[..., 2], axis=1)
    return np.stack(
        [
            _interp_rows(q, times, poses[..., 0]),
            _interp_rows(q, times, poses[..., 1]),
            _interp_rows(q, times, heading),
        ],
        axis=-1,
    )


def _interp_rows(x: np.ndarray, xp: np.ndarray, fp: np.ndarray) -> np.ndarray:
    """`np.interp(x, xp, fp[r])` for every row r of fp (R, K): (R, Q), for x (Q,) within [xp[0], xp[-1]]
    and increasing xp (K,).

    NumPy's loop: j = #(xp <= x) - 1; fp[j] when j is the last index or xp[j] == x, else
    slope * (x - xp[j]) + fp[j] with slope = (fp[j + 1] - fp[j]) / (xp[j + 1] - xp[j]). Rows with
    values that are not finite (where NumPy retries other formulas) take `np.interp` itself."""
    k = len(xp)
    j = np.searchsorted(xp, x, side="right") - 1
    jj = np.minimum(j, k - 2)
    slope = (fp[:, 1:] - fp[:, :-1]) / (xp[1:] - xp[:-1])
    lin = slope[:, jj] * (x - xp[jj]) + fp[:, jj]
    out = np.where((j == k - 1) | (xp[j] == x), fp[:, j], lin)
    for r in np.flatnonzero(~np.isfinite(fp).all(axis=1)):
        out[r] = np.interp(x, xp, fp[r])
    return out


@dataclass(frozen=True)
class Observation:
    """Objects on the 10 Hz grid (NAVSIM's interpolated GT observation), N objects, T frames."""

    boxes: np.ndarray
    """float64 (T, N, 5): (x, y, heading, length, width), global frame; undefined where absent."""
    velocities: np.ndarray
    """float64 (T, N, 2): global (vx, vy), m/s."""
    present: np.ndarray
    """bool (T, N): whether the object exists in that frame."""
    first_velocity: np.ndarray
    """float64 (N, 2): velocity at the object's first present frame (NAVSIM types collisions with it)."""
    is_agent: np.ndarray
    """bool (N,): vehicle / pedestrian / bicycle (these cost NC 0; static objects 0.5)."""
    ids: tuple[str, ...]
    """(N,) track tokens."""


def interpolate_objects(scene: ScoringScene, num_steps: int = 40, dt: float = 0.1) -> Observation:
    """Objects linearly interpolated from the 2 Hz frames to num_steps + 1 frames at dt.

    Replicates `_interpolate_gt_observation`: (x, y, unwrapped heading, vx, vy) are interpolated over
    the frames in which the object exists; outside [first, last] seen it is absent; an object seen in
    exactly one frame is kept unchanged in every frame; length and width come from the first sighting.
    """
    return interpolate_objects_joint([scene], num_steps, dt)[0]


def interpolate_objects_joint(
    scenes: Sequence[ScoringScene], num_steps: int = 40, dt: float = 0.1
) -> tuple[Observation, np.ndarray]:
    """`interpolate_objects` of several scenes at once: one Observation whose N = sum N_i objects are
    scene 0's, then scene 1's, ..., and the int offsets (S + 1,) (scene i owns objects
    offsets[i]:offsets[i + 1]). Every object is interpolated on its own (column by column), so side
    by side they get the same floats as one scene at a time, for one set of numpy calls."""
    q = scoring_times(num_steps, dt)
    needed = int(np.ceil(q[-1] / FRAME_INTERVAL_S - 1e-9)) + 1
    for scene in scenes:
        f_avail = scene.object_present.shape[0]
        if f_avail < needed:
            raise ValueError(
                f"ScoringScene {scene.token!r}: {num_steps * dt:.1f} s of scoring needs {needed} object "
                f"frames, the scene has {f_avail} (field 'object_present')"
            )
    offsets = np.concatenate([[0], np.cumsum([s.num_objects for s in scenes])]).astype(np.int64)

    def joined(field: str) -> np.ndarray:
        parts = [getattr(s, field)[:needed] for s in scenes]
        return parts[0] if len(parts) == 1 else np.concatenate(parts, axis=1)

    boxes, vel, present, first_vel = _interpolate_columns(
        joined("object_present"), joined("object_boxes"), joined("object_velocities"), q, needed
    )
    is_agent = agent_mask([t for s in scenes for t in s.object_types])
    ids = tuple(i for s in scenes for i in s.object_ids)
    return Observation(boxes, vel, present, first_vel, is_agent, ids), offsets


def agent_mask(types: Sequence[str]) -> np.ndarray:
    """bool (N,): which object types are agents (vehicle / pedestrian / bicycle; NC 0 on contact)."""
    return np.array([t in ("vehicle", "pedestrian", "bicycle") for t in types], dtype=bool)


def _frame_indices(q: np.ndarray, needed: int) -> tuple[np.ndarray, np.ndarray]:
    """The frame interval k (T,) of each query time q (T,) among `needed` 2 Hz frames, and the clipped
    position pos (T,) in frame units (interpolation weight pos - k)."""
    pos = np.clip(q / FRAME_INTERVAL_S, 0, needed - 1)
    return np.minimum(np.floor(pos + 1e-9).astype(np.int64), needed - 2), pos


def _frame_fractions(q: np.ndarray, needed: int) -> np.ndarray:
    """Weights (T,) of frame k + 1 for the query times q (see `_frame_indices`)."""
    k, pos = _frame_indices(q, needed)
    return pos - k


def _frame_blocks(q: np.ndarray, needed: int) -> list[tuple[int, int, int]]:
    """(lo, hi, k): the runs q[lo:hi] of increasing query times that share frame interval k."""
    k, _ = _frame_indices(q, needed)
    starts = np.flatnonzero(np.diff(k, prepend=-1)).tolist()
    return [(lo, hi, int(k[lo])) for lo, hi in zip(starts, [*starts[1:], len(k)])]


def interpolate_objects_scene_major(
    scenes: Sequence[ScoringScene], num_steps: int = 40, dt: float = 0.1
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray] | None:
    """`interpolate_objects_joint` of scenes that all have the same object count N >= 1, every object
    present in every frame the scoring horizon uses (the usual busy batch), laid out scene-major:
    positions (S, T, N, 2), unwrapped headings (S, T, N), velocities (S, T, N, 2), each C-contiguous,
    lengths and widths (S, 1, N, 2) (the first sighting's, as in every frame of `boxes`) and the first
    velocities (S, N, 2) (`first_velocity`). None for other scenes. Each value is src[k] + frac *
    step[k] of its own object column, as there, written into its final place without the (T, N, 5)
    boxes array."""
    q = scoring_times(num_steps, dt)
    needed = int(np.ceil(q[-1] / FRAME_INTERVAL_S - 1e-9)) + 1
    counts = {s.num_objects for s in scenes}
    if needed < 2 or len(counts) != 1 or counts == {0}:
        return None
    if any(s.object_present.shape[0] < needed or not s.object_present[:needed].all() for s in scenes):
        return None
    boxes2 = np.stack([s.object_boxes[:needed] for s in scenes])  # (S, F, N, 5)
    vel2 = np.stack([s.object_velocities[:needed] for s in scenes])  # (S, F, N, 2)
    frac = _frame_fractions(q, needed)[None, :, None]  # (1, T, 1)
    heading2 = np.unwrap(boxes2[..., 2], axis=1)
    sh, n = (len(scenes), len(q)), boxes2.shape[2]
    xy, heading, vel = np.empty(sh + (n, 2)), np.empty(sh + (n,)), np.empty(sh + (n, 2))
    blocks = _frame_blocks(q, needed)
    for out, src in ((xy, boxes2[..., :2]), (heading, heading2), (vel, vel2)):
        step = src[:, 1:] - src[:, :-1]
        f = frac if src.ndim == 3 else frac[..., None]
        for lo, hi, kk in blocks:
            np.add(src[:, kk, None], f[:, lo:hi] * step[:, kk, None], out=out[:, lo:hi])
    return xy, heading, vel, boxes2[:, :1, :, 3:5], vel2[:, 0]


def _interpolate_columns(
    present2: np.ndarray, boxes2: np.ndarray, vel2: np.ndarray, q: np.ndarray, needed: int
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Boxes (T, N, 5), velocities (T, N, 2), presence (T, N) and first velocities (N, 2) at times q
    (T,) of objects given at the 2 Hz frames (`needed` of them: present2 (F, N), boxes2 (F, N, 5),
    vel2 (F, N, 2)); each object column independently of the others."""
    frames_t = np.arange(needed) * FRAME_INTERVAL_S
    n = present2.shape[1]
    t_count = len(q)
    boxes = np.zeros((t_count, n, 5))
    vel = np.zeros((t_count, n, 2))
    present = np.zeros((t_count, n), dtype=bool)
    first_vel = np.zeros((n, 2))
    # Objects seen in every frame (the common case) are interpolated together; the rest one by one.
    full = present2.all(axis=0) if needed > 1 else np.zeros(n, dtype=bool)
    if full.any():
        # All objects full (the common case): slices instead of boolean-mask gathers and scatters.
        cols = slice(None) if full.all() else full
        frac = _frame_fractions(q, needed)[:, None]
        src = np.concatenate([boxes2[:, cols, :3], vel2[:, cols]], axis=-1)  # (F, n_full, 5)
        src[..., 2] = np.unwrap(src[..., 2], axis=0)
        # src[k + 1] - src[k] per frame interval once: the same differences for every time in it.
        step = src[1:] - src[:-1]
        # Times of one frame interval are consecutive (q increases): one block per interval, so no
        # (T, N, 5) gather or temporary is built; each value is src[k] + frac * step[k] as before.
        for lo, hi, kk in _frame_blocks(q, needed):
            interp = src[kk] + frac[lo:hi, :, None] * step[kk]  # (hi - lo, n_full, 5)
            boxes[lo:hi, cols, :3] = interp[..., :3]
            vel[lo:hi, cols] = interp[..., 3:]
        boxes[:, cols, 3:5] = boxes2[0, cols, 3:5]
        present[:, cols] = True
        first_vel[cols] = vel2[0, cols]
    for j in np.flatnonzero(~full):
        idx = np.flatnonzero(present2[:, j])
        if len(idx) == 0:
            continue
        first = idx[0]
        boxes[:, j, 3:5] = boxes2[first, j, 3:5]
        if len(idx) == 1:
            boxes[:, j, :3] = boxes2[first, j, :3]
            vel[:, j] = vel2[first, j]
            present[:, j] = True
            first_vel[j] = vel2[first, j]
            continue
        ft = frames_t[idx]
        inside = (q >= ft[0] - 1e-9) & (q <= ft[-1] + 1e-9)
        qq = q[inside]
        boxes[inside, j, 0] = np.interp(qq, ft, boxes2[idx, j, 0])
        boxes[inside, j, 1] = np.interp(qq, ft, boxes2[idx, j, 1])
        boxes[inside, j, 2] = np.interp(qq, ft, np.unwrap(boxes2[idx, j, 2]))
        vel[inside, j, 0] = np.interp(qq, ft, vel2[idx, j, 0])
        vel[inside, j, 1] = np.interp(qq, ft, vel2[idx, j, 1])
        present[inside, j] = True
        first_vel[j] = vel[np.flatnonzero(inside)[0], j]
    return boxes, vel, present, first_vel


def interpolate_history(scene: ScoringScene, dt: float = 0.1) -> np.ndarray:
    """Past ego states resampled to dt over [t_first, t_last) with the last sample dropped: (H, 7).

    This is NAVSIM's HC history: the interpolated states up to (not including) the final past state,
    i.e. t = -1.5 .. -0.2 s for the usual 4 states at -1.5 .. 0.0 s. Columns as EGO_STATE_FIELDS.
    """
    t = scene.past_times_s
    states = scene.past_ego_states
    if len(t) < 2:
        return np.zeros((0, 7))
    q = _history_times(t, dt)
    out = np.empty((len(q), 7))
    for k in (0, 1, 3, 4, 5, 6):
        out[:, k] = np.interp(q, t, states[:, k])
    out[:, 2] = np.interp(q, t, np.unwrap(states[:, 2]))
    return out[:-1] if len(out) else out


def _history_times(t: np.ndarray, dt: float) -> np.ndarray:
    """The query times of `interpolate_history` for past times t (K,), K >= 2."""
    q = np.arange(t[0], t[-1], dt)
    return q[q < t[-1] - 1e-9]


def interpolate_histories(scenes: Sequence[ScoringScene], dt: float = 0.1) -> list[np.ndarray]:
    """`interpolate_history` of every scene; scenes with the same past times (the usual case) in one
    set of numpy calls: the heading unwrap runs along each scene's row, and `_interp_rows` gives the
    floats of `np.interp` row by row."""
    out: list[np.ndarray | None] = [None] * len(scenes)
    groups: dict[bytes, list[int]] = {}
    for i, sc in enumerate(scenes):
        t = np.asarray(sc.past_times_s, dtype=np.float64)
        if len(t) < 2 or sc.past_ego_states.shape != (len(t), 7):
            out[i] = interpolate_history(sc, dt)
        else:
            groups.setdefault(t.tobytes(), []).append(i)
    for idx in groups.values():
        t = np.asarray(scenes[idx[0]].past_times_s, dtype=np.float64)
        q = _history_times(t, dt)
        states = np.stack([scenes[i].past_ego_states for i in idx])  # (G, K, 7)
        fp = np.moveaxis(states, 2, 1).copy()  # (G, 7, K)
        fp[:, 2] = np.unwrap(states[:, :, 2], axis=1)
        got = _interp_rows(q, t, fp.reshape(-1, len(t))).reshape(len(idx), 7, len(q))
        hist = np.moveaxis(got, 1, 2)[:, :-1]  # (G, H, 7)
        for r, i in enumerate(idx):
            out[i] = np.ascontiguousarray(hist[r])
    return out  # type: ignore[return-value]
