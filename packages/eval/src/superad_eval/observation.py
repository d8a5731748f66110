"""What the ego is scored against: object boxes per 10 Hz frame plus red-light lane connectors."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from superad_eval.config import VehicleParameters
from superad_eval.geometry import box_corners, box_corners_cs, ego_corners, rectangles_intersect
from superad_eval.interpolation import (
    Observation,
    agent_mask,
    interpolate_objects_joint,
    interpolate_objects_scene_major,
)
from superad_eval.scene_map import SceneMap
from superad_eval.types import FRAME_INTERVAL_S, ScoringScene


@dataclass(frozen=True)
class ScoringObservation:
    """Objects and red lights over T frames at dt (T = 41 for EPDMS), global frame."""

    corners: np.ndarray
    """float64 (T, N, 4, 2): object box corners (FL, RL, RR, FR)."""
    centers: np.ndarray
    """float64 (T, N, 2): object box centres (= polygon centroids)."""
    radius: np.ndarray
    """float64 (T, N): half the box diagonal (circumradius), for cheap overlap rejection."""
    present: np.ndarray
    """bool (T, N): object exists in that frame."""
    velocities: np.ndarray
    """float64 (T, N, 2): global (vx, vy), m/s."""
    first_speed: np.ndarray
    """float64 (N,): speed at the object's first present frame (NAVSIM's collision typing uses it)."""
    is_agent: np.ndarray
    """bool (N,): vehicle / pedestrian / bicycle."""
    ids: tuple[str, ...]
    """(N,) track tokens."""
    red_geoms: np.ndarray
    """(R,) shapely polygons of on-route lane connectors that are red in some frame."""
    red_active: np.ndarray
    """bool (T, R): whether red light r is red in frame t."""


@dataclass(frozen=True)
class ObjectBatch:
    """The objects of several scenes' observations padded to one count N (padding is never present),
    so overlap queries for proposals of many scenes run as one numpy computation."""

    corners: np.ndarray
    """float64 (S, T, N, 4, 2): `ScoringObservation.corners` per scene."""
    centers: np.ndarray
    """float64 (S, T, N, 2)."""
    radius: np.ndarray
    """float64 (S, T, N)."""
    present: np.ndarray
    """bool (S, T, N): False for padding."""

    @classmethod
    def of(cls, observations: Sequence[ScoringObservation]) -> ObjectBatch:
        """Stack `observations` (same frame count T, ValueError otherwise).

        Observations that are equally spaced slices of one set of arrays (the rows of one
        `log_replay_observations` call with equal object counts, or a single observation) are stacked
        as read-only views of that memory; others are copied into zero-padded arrays."""
        frames = {o.present.shape[0] for o in observations}
        if len(frames) != 1:
            raise ValueError(f"ObjectBatch: observations with different frame counts {sorted(frames)}")
        views = [
            stacked_rows([getattr(o, k) for o in observations])
            for k in ("corners", "centers", "radius", "present")
        ]
        if all(v is not None for v in views):
            return cls(*views)  # type: ignore[arg-type]
        t = frames.pop()
        s, n = len(observations), max(o.present.shape[1] for o in observations)
        out = cls(
            np.zeros((s, t, n, 4, 2)), np.zeros((s, t, n, 2)), np.zeros((s, t, n)), np.zeros((s, t, n), bool)
        )
        for i, o in enumerate(observations):
            k = o.present.shape[1]
            out.corners[i, :, :k], out.centers[i, :, :k] = o.corners, o.centers
            out.radius[i, :, :k], out.present[i, :, :k] = o.radius, o.present
        return out


def stacked_rows(arrays: Sequence[np.ndarray]) -> np.ndarray | None:
    """(S, ...) with row i equal to arrays[i], as a read-only view of their memory, or None unless the
    arrays are equally spaced views of one buffer (same base, shape, strides and dtype, data pointers
    p0 + i * step): then row i of the strided view is exactly arrays[i]'s memory, so no copy is needed
    (a fresh multi-MB padded array costs more in page faults than the scoring arithmetic)."""
    a0 = arrays[0]
    if len(arrays) == 1:
        view = a0[None]
        view.flags.writeable = False
        return view
    if a0.base is None:
        return None
    ptr = [a.__array_interface__["data"][0] for a in arrays]
    step = ptr[1] - ptr[0]
    for a, p, i in zip(arrays, ptr, range(len(arrays))):
        same = a.base is a0.base and a.shape == a0.shape and a.strides == a0.strides and a.dtype == a0.dtype
        if not same or p != ptr[0] + i * step:
            return None
    return np.lib.stride_tricks.as_strided(
        a0, shape=(len(arrays),) + a0.shape, strides=(step,) + a0.strides, writeable=False
    )


def frames_of_steps(num_steps: int, dt: float) -> np.ndarray:
    """int (num_steps + 1,): the 2 Hz frame each scoring step holds from (step k: floor(k dt / 0.5))."""
    return np.floor(np.arange(num_steps + 1) * dt / FRAME_INTERVAL_S + 1e-9).astype(np.int64)


def red_lights(
    scene: ScoringScene, scene_map: SceneMap, frame_of_step: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Polygons (R,) of the on-route lane connectors red in some step and whether each is red per step
    (S, R); `frame_of_step` (S,) picks the light frame of every step (frames past the last reuse it)."""
    route = set(scene.route_lane_ids if scene.tl_route_lane_ids is None else scene.tl_route_lane_ids)
    cols = [k for k, lid in enumerate(scene.traffic_light_lane_ids) if lid in route]
    red = scene.traffic_light_red
    frames = np.minimum(frame_of_step, red.shape[0] - 1)
    active = red[frames][:, cols] if cols else np.zeros((len(frame_of_step), 0), dtype=bool)
    used = active.any(axis=0)
    geoms = np.array(
        [scene_map.polygon_of(scene.traffic_light_lane_ids[c]) for c, u in zip(cols, used) if u], dtype=object
    )
    return geoms, active[:, used]


def to_scoring_observation(obs: Observation, red: tuple[np.ndarray, np.ndarray]) -> ScoringObservation:
    """The scorer's view of interpolated objects plus `red_lights` output."""
    b = obs.boxes
    corners = box_corners(b[..., 0], b[..., 1], b[..., 2], b[..., 3] / 2, b[..., 4] / 2)
    return ScoringObservation(
        corners=corners,
        centers=b[..., :2].copy(),
        radius=0.5 * np.hypot(b[..., 3], b[..., 4]),
        present=obs.present,
        velocities=obs.velocities,
        first_speed=np.hypot(obs.first_velocity[:, 0], obs.first_velocity[:, 1]),
        is_agent=obs.is_agent,
        ids=obs.ids,
        red_geoms=red[0],
        red_active=red[1],
    )


def log_replay_observation(
    scene: ScoringScene,
    scene_map: SceneMap,
    vehicle: VehicleParameters,
    num_steps: int = 40,
    dt: float = 0.1,
) -> ScoringObservation:
    """NAVSIM's non-reactive policy: interpolated GT objects, minus any that overlap the ego at t = 0.

    Red lights on route lane connectors are held zero-order from the 2 Hz frames (step k uses frame
    floor(k dt / 0.5)).
    """
    return log_replay_observations([scene], [scene_map], vehicle, num_steps, dt)[0]


def log_replay_observations(
    scenes: Sequence[ScoringScene],
    scene_maps: Sequence[SceneMap],
    vehicle: VehicleParameters,
    num_steps: int = 40,
    dt: float = 0.1,
) -> list[ScoringObservation]:
    """`log_replay_observation` of several scenes, their objects interpolated, boxed and tested against
    the t = 0 ego side by side (`interpolate_objects_joint`; every value is computed object by object,
    so these are the arrays one scene at a time gives), then split into one observation per scene.

    Scenes with equal object counts (the usual batch) are built scene-major: corners, centres, radii,
    presence and velocities are (S, T, N, ...) arrays whose row i is scene i's contiguous observation, so
    `ObjectBatch.of` stacks them back without a copy; other scenes get contiguous copies per scene."""
    ego0 = ego_corners(np.stack([s.ego_state[:3] for s in scenes]), vehicle)  # (S, 4, 2)
    major = interpolate_objects_scene_major(scenes, num_steps, dt)
    if major is not None:  # every object present throughout: interpolated straight into place
        xy, heading, vel, size, first_vel = major
        first_speed = np.hypot(first_vel[..., 0], first_vel[..., 1])  # (S, N)
        present = np.ones(heading.shape, dtype=bool)
        objects = _scene_major_objects(xy, heading, size, present, ego0)
        velocities: Sequence[np.ndarray] = vel
        speeds: Sequence[np.ndarray] = first_speed
        agents = [agent_mask(s.object_types) for s in scenes]
    else:
        joint, offsets = interpolate_objects_joint(scenes, num_steps, dt)
        counts = np.diff(offsets)
        first = np.hypot(joint.first_velocity[:, 0], joint.first_velocity[:, 1])
        if len(scenes) > 1 and counts[0] > 0 and (counts == counts[0]).all():
            t, n = joint.present.shape[0], int(counts[0])

            def rows(a: np.ndarray) -> np.ndarray:  # (T, S n, ...) -> (S, T, n, ...) view
                return a.reshape((t, len(scenes), n) + a.shape[2:]).swapaxes(0, 1)

            b = rows(joint.boxes)
            present = np.ascontiguousarray(rows(joint.present))
            objects = _scene_major_objects(b[..., :2], b[..., 2], b[:, :1, :, 3:5], present, ego0)
        else:
            objects = _per_scene_objects(joint, offsets, ego0)
        sls = [slice(int(offsets[i]), int(offsets[i + 1])) for i in range(len(scenes))]
        velocities = [joint.velocities[:, sl] for sl in sls]
        speeds = [first[sl] for sl in sls]
        agents = [joint.is_agent[sl] for sl in sls]
    return _observations_per_scene(
        scenes, scene_maps, frames_of_steps(num_steps, dt), *objects, velocities, speeds, agents
    )


def _observations_per_scene(
    scenes: Sequence[ScoringScene],
    scene_maps: Sequence[SceneMap],
    frame_of_step: np.ndarray,
    corners: Sequence[np.ndarray],
    centers: Sequence[np.ndarray],
    radius: Sequence[np.ndarray],
    present: Sequence[np.ndarray],
    velocities: Sequence[np.ndarray],
    first_speed: Sequence[np.ndarray],
    is_agent: Sequence[np.ndarray],
) -> list[ScoringObservation]:
    """One `ScoringObservation` per scene from per-scene arrays (item i of each sequence is scene i's:
    a row of a scene-major array or a scene's own array) plus the scene's `red_lights` at
    `frame_of_step`."""
    out = []
    for i, (scene, scene_map) in enumerate(zip(scenes, scene_maps)):
        red = red_lights(scene, scene_map, frame_of_step)
        out.append(
            ScoringObservation(
                corners=corners[i],
                centers=centers[i],
                radius=radius[i],
                present=present[i],
                velocities=velocities[i],
                first_speed=first_speed[i],
                is_agent=is_agent[i],
                ids=scene.object_ids,
                red_geoms=red[0],
                red_active=red[1],
            )
        )
    return out


def _scene_major_objects(
    xy: np.ndarray, heading: np.ndarray, size: np.ndarray, present: np.ndarray, ego0: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Corners (S, T, N, 4, 2), centres (S, T, N, 2), radii (S, T, N) and presence (S, T, N), all
    C-contiguous, of S scenes' objects at positions xy (S, T, N, 2) with headings (S, T, N) and
    lengths and widths size (S, 1, N, 2) (the same in every frame, so half extents and radii are
    computed once per object: the same values); `present` (S, T, N, C-contiguous) is updated in place
    so that objects overlapping their scene's t = 0 ego box ego0 (S, 4, 2) are absent. Every value gets
    the operations of the per-scene layout (all elementwise)."""
    corners = box_corners(xy[..., 0], xy[..., 1], heading, size[..., 0] / 2, size[..., 1] / 2)
    radius = np.broadcast_to(0.5 * np.hypot(size[..., 0], size[..., 1]), heading.shape).copy()
    overlap0 = present[:, 0] & rectangles_intersect(corners[:, 0], ego0[:, None])
    if overlap0.any():
        present &= ~overlap0[:, None]
    return corners, np.ascontiguousarray(xy), radius, present


def _per_scene_objects(
    joint: Observation, offsets: np.ndarray, ego0: np.ndarray
) -> tuple[list[np.ndarray], list[np.ndarray], list[np.ndarray], list[np.ndarray]]:
    """`_scene_major_objects` for any object counts (scene i owns objects offsets[i]:offsets[i + 1]):
    lists of each scene's contiguous corners (T, N_i, 4, 2), centres, radii and presence."""
    b = joint.boxes
    corners = box_corners(b[..., 0], b[..., 1], b[..., 2], b[..., 3] / 2, b[..., 4] / 2)
    radius = 0.5 * np.hypot(b[..., 3], b[..., 4])
    owner = np.repeat(np.arange(len(ego0)), np.diff(offsets))
    overlap0 = joint.present[0] & rectangles_intersect(corners[0], ego0[owner])
    present = joint.present & ~overlap0[None] if overlap0.any() else joint.present
    sls = [slice(int(offsets[i]), int(offsets[i + 1])) for i in range(len(ego0))]
    return (
        [np.ascontiguousarray(corners[:, sl]) for sl in sls],
        [np.ascontiguousarray(b[:, sl, :2]) for sl in sls],
        [np.ascontiguousarray(radius[:, sl]) for sl in sls],
        [np.ascontiguousarray(present[:, sl]) for sl in sls],
    )


def constant_velocity_observation(
    scene: ScoringScene, scene_map: SceneMap, num_steps: int = 40, dt: float = 0.1
) -> ScoringObservation:
    """PDM-Closed's forecast: t = 0 objects moved at their t = 0 velocity, t = 0 lights held for all steps."""
    present0 = scene.object_present[0]
    boxes0 = scene.object_boxes[0]
    vel0 = scene.object_velocities[0]
    t = np.arange(num_steps + 1) * dt
    boxes = np.repeat(boxes0[None], len(t), axis=0)
    boxes[..., 0] += vel0[None, :, 0] * t[:, None]
    boxes[..., 1] += vel0[None, :, 1] * t[:, None]
    present = np.repeat(present0[None], len(t), axis=0)
    is_agent = agent_mask(scene.object_types)
    obs = Observation(
        boxes, np.repeat(vel0[None], len(t), axis=0), present, vel0.copy(), is_agent, scene.object_ids
    )
    red = red_lights(scene, scene_map, np.zeros(len(t), dtype=np.int64))
    return to_scoring_observation(obs, red)


def constant_velocity_observations(
    scenes: Sequence[ScoringScene], scene_maps: Sequence[SceneMap], num_steps: int = 40, dt: float = 0.1
) -> list[ScoringObservation]:
    """`constant_velocity_observation` of several scenes. Scenes with equal object counts (the usual
    batch) are built side by side as (S, T, N, ...) arrays whose row i is scene i's observation (so
    `ObjectBatch.of` stacks them back without a copy): every value gets the per-scene operations, all
    elementwise, and each heading's cosine and sine are taken once, as `geometry.cos_sin` takes them for
    a heading held through the frames. Other batches are built one scene at a time."""
    counts = {s.object_boxes.shape[1] for s in scenes}
    if len(scenes) < 2 or len(counts) != 1 or counts == {0}:
        return [constant_velocity_observation(s, m, num_steps, dt) for s, m in zip(scenes, scene_maps)]
    boxes0 = np.stack([s.object_boxes[0] for s in scenes])  # (S, N, 5)
    vel0 = np.stack([s.object_velocities[0] for s in scenes])  # (S, N, 2)
    present0 = np.stack([s.object_present[0] for s in scenes])  # (S, N)
    t = np.arange(num_steps + 1) * dt
    b = np.repeat(boxes0[:, None], len(t), axis=1)  # (S, T, N, 5)
    b[..., 0] += vel0[:, None, :, 0] * t[None, :, None]
    b[..., 1] += vel0[:, None, :, 1] * t[None, :, None]
    c, sn = np.cos(boxes0[:, None, :, 2]), np.sin(boxes0[:, None, :, 2])  # (S, 1, N)
    corners = box_corners_cs(b[..., 0], b[..., 1], c, sn, b[..., 3] / 2, b[..., 4] / 2)
    centers = b[..., :2].copy()
    radius = 0.5 * np.hypot(b[..., 3], b[..., 4])
    present = np.repeat(present0[:, None], len(t), axis=1)
    velocities = np.repeat(vel0[:, None], len(t), axis=1)
    first_speed = np.hypot(vel0[..., 0], vel0[..., 1])
    agents = [agent_mask(s.object_types) for s in scenes]
    hold = np.zeros(len(t), dtype=np.int64)  # t = 0 lights held for all steps
    return _observations_per_scene(
        scenes, scene_maps, hold, corners, centers, radius, present, velocities, first_speed, agents
    )
