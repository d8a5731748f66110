"""Turn simulation logs into 2 Hz frames: ego states, agent boxes, lane-follow flags and commands."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from superad_scenes.geometry import unwrap_angles
from superad_scenes.roadmap import RED, RoadMap
from superad_scenes.traffic import EGO_REAR_TO_CENTER, LANE_FOLLOW_TOL, Pedestrian, Vehicle, lateral_offset

FRAME_DT = 0.5
"""Spacing of the logged frames (s), OpenScene's 2 Hz."""
COMMAND_LOOKAHEAD = 40.0
"""Distance (m) ahead within which an upcoming turn sets the driving command."""


@dataclass
class Frames:
    """2 Hz frames of one simulated world at global ``times``; everything global unless stated."""

    times: np.ndarray
    """float64 ``(F,)`` global times (s)."""
    ego: np.ndarray
    """float64 ``(F, 7)``: rear-axle (x, y, heading), velocity (vx, vy) and acceleration (ax, ay) in the
    ego frame."""
    ego_follow: np.ndarray
    """bool ``(F,)``: the ego follows its lane centerline (M_gt)."""
    ego_command: np.ndarray
    """int64 ``(F,)``: driving command index (0 left, 1 straight, 2 right)."""
    ego_lane: list[str]
    """Lane id under the ego per frame."""
    ego_route: list[list[str]]
    """The ego's route lane ids per frame."""
    ids: list[str]
    """Object track tokens (vehicles, pedestrians, static objects)."""
    types: list[str]
    """NAVSIM object types: vehicle, pedestrian, traffic_cone, barrier."""
    boxes: np.ndarray
    """float64 ``(F, N, 5)``: box centre (x, y), heading, length, width."""
    heights: np.ndarray
    """float64 ``(N,)`` box heights (m), for rendering."""
    velocities: np.ndarray
    """float64 ``(F, N, 2)`` global velocities."""
    red: dict[str, np.ndarray]
    """Connector id -> bool ``(F,)`` red per frame."""


def _log_rows(veh: Vehicle, times: list[float], rows: list, entries: list | None = None) -> None:
    """Append a vehicle's (x, y, heading, speed, accel) at ``times`` to ``rows`` (and its (route, s,
    lateral offset) to ``entries`` if given), from its log."""
    by_t = {round(e[0], 6): e for e in veh.log}
    drift = veh.drift
    for t in times:
        e = by_t.get(round(t, 6))
        if e is None:
            raise ValueError(f"vehicle {veh.id} has no log entry at t={t}")
        _, route, s, v, a, lat0, lat_t0, lat_dur, _ = e
        d, rate = lateral_offset(lat0, lat_t0, lat_dur, drift, t)
        x, y, h = route.path.pose1(s, d)
        rows.append((x, y, h + math.atan2(rate, max(v, 1.0)), v, a))
        if entries is not None:
            entries.append((route, s, d))


def _vehicle_states(veh: Vehicle, times: list[float]) -> tuple[np.ndarray, np.ndarray, np.ndarray, list]:
    """(poses (F, 3), speed (F,), accel (F,), log entries) of a vehicle's reference point at times."""
    rows: list = []
    entries: list = []
    _log_rows(veh, times, rows, entries)
    # One array for the five columns; the poses are copied out contiguous, the layout of an array of
    # their own, for the numpy calls (cos, sin, unwrap) made on them.
    table = np.array(rows, dtype=np.float64).reshape(-1, 5)
    return np.ascontiguousarray(table[:, :3]), table[:, 3], table[:, 4], entries


def _agent_arrays(
    rmap: RoadMap, vehicles: list[Vehicle], pedestrians: list[Pedestrian], t_list: list[float]
) -> tuple[np.ndarray, np.ndarray]:
    """Boxes ``(F, N, 5)`` and global velocities ``(F, N, 2)`` of the agents (vehicles, pedestrians, then
    static objects), filled in place: the values are the per-agent columns, and each velocity is the same
    elementwise product (speed times cos / sin of a contiguous heading array) for all vehicles at once."""
    f = len(t_list)
    n_v, n_p = len(vehicles), len(pedestrians)
    n = n_v + n_p + len(rmap.static_objects)
    boxes = np.empty((f, n, 5))
    vels = np.empty((f, n, 2))
    if n_v:
        rows: list = []
        for veh in vehicles:
            _log_rows(veh, t_list, rows)
        table = np.array(rows, dtype=np.float64).reshape(n_v, f, 5)
        heading = np.ascontiguousarray(table[:, :, 2])
        speed = table[:, :, 3]
        boxes[:, :n_v, :3] = table[:, :, :3].transpose(1, 0, 2)
        boxes[:, :n_v, 3] = [veh.length for veh in vehicles]
        boxes[:, :n_v, 4] = [veh.width for veh in vehicles]
        vels[:, :n_v, 0] = (speed * np.cos(heading)).T
        vels[:, :n_v, 1] = (speed * np.sin(heading)).T
    for j, ped in enumerate(pedestrians, start=n_v):
        st = np.array([ped.state(t) for t in t_list])
        boxes[:, j, :3] = st[:, :3]
        boxes[:, j, 3] = ped.length
        boxes[:, j, 4] = ped.width
        vels[:, j] = st[:, 3:5]
    for j, obj in enumerate(rmap.static_objects, start=n_v + n_p):
        boxes[:, j] = np.array([*obj.pose, obj.length, obj.width])
        vels[:, j] = 0.0
    return boxes, vels


def _command(rmap: RoadMap, route, s: float) -> int:
    k = route.lane_at(s)
    for j in range(k, len(route.lane_ids)):
        if route.starts[j] - s > COMMAND_LOOKAHEAD:
            break
        lane = rmap.lanes[route.lane_ids[j]]
        if lane.is_connector and lane.id in rmap.lights and lane.turn in ("left", "right"):
            return 0 if lane.turn == "left" else 2
    return 1


def extract_frames(
    rmap: RoadMap, vehicles: list[Vehicle], pedestrians: list[Pedestrian], times: np.ndarray
) -> Frames:
    """Sample the logs at ``times`` (each must be a simulated step)."""
    times = np.asarray(times, dtype=np.float64)
    f = len(times)
    t_list = times.tolist()
    ego = vehicles[0]
    poses, v, a, entries = _vehicle_states(ego, t_list)
    # Lateral acceleration from the heading rate (v * yaw rate), differentiated over the 2 Hz frames.
    yaw = unwrap_angles(poses[:, 2])
    yaw_rate = np.gradient(yaw, times) if f > 1 else np.zeros(f)
    ego_arr = np.zeros((f, 7))
    ego_arr[:, :3] = poses
    ego_arr[:, 3] = v
    ego_arr[:, 5] = a
    ego_arr[:, 6] = v * yaw_rate
    follow = np.array([abs(d) < LANE_FOLLOW_TOL for _, _, d in entries])
    commands = np.array([_command(rmap, r, s) for r, s, _ in entries], dtype=np.int64)
    lanes = [r.lane_ids[r.lane_at(s)] for r, s, _ in entries]
    routes = [list(r.lane_ids) for r, _, _ in entries]

    ids, types, heights = [], [], []
    for veh in vehicles[1:]:
        ids.append(veh.id)
        types.append("vehicle")
        heights.append(veh.height)
    for ped in pedestrians:
        ids.append(ped.id)
        types.append("pedestrian")
        heights.append(ped.height)
    for obj in rmap.static_objects:
        ids.append(obj.id)
        types.append("vehicle" if obj.kind == "parked_vehicle" else obj.kind)
        heights.append(obj.height)
    box_arr, vel_arr = _agent_arrays(rmap, vehicles[1:], pedestrians, t_list)
    red = {cid: np.asarray(light.status(times)) == RED for cid, light in rmap.lights.items()}
    return Frames(
        times, ego_arr, follow, commands, lanes, routes, ids, types, box_arr, np.array(heights), vel_arr, red
    )


def ego_box_center(ego_state: np.ndarray) -> np.ndarray:
    """Ego box centre ``(..., 2)`` from rear-axle states ``(..., >=3)``."""
    h = ego_state[..., 2]
    return ego_state[..., :2] + EGO_REAR_TO_CENTER * np.stack([np.cos(h), np.sin(h)], axis=-1)
