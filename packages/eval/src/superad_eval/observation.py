"""What the ego is scored against: object boxes per 10 Hz frame plus red-light lane connectors."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from superad_eval.config import VehicleParameters
from superad_eval.geometry import box_corners, ego_corners, rectangles_intersect
from superad_eval.interpolation import Observation, interpolate_objects_joint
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
        """Stack `observations` (same frame count T, ValueError otherwise)."""
        frames = {o.present.shape[0] for o in observations}
        if len(frames) != 1:
            raise ValueError(f"ObjectBatch: observations with different frame counts {sorted(frames)}")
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
    so these are the arrays one scene at a time gives), then split into one contiguous observation
    per scene."""
    joint, offsets = interpolate_objects_joint(scenes, num_steps, dt)
    b = joint.boxes
    corners = box_corners(b[..., 0], b[..., 1], b[..., 2], b[..., 3] / 2, b[..., 4] / 2)
    radius = 0.5 * np.hypot(b[..., 3], b[..., 4])
    first_speed = np.hypot(joint.first_velocity[:, 0], joint.first_velocity[:, 1])
    ego0 = ego_corners(np.stack([s.ego_state[:3] for s in scenes]), vehicle)  # (S, 4, 2)
    owner = np.repeat(np.arange(len(scenes)), np.diff(offsets))
    overlap0 = joint.present[0] & rectangles_intersect(corners[0], ego0[owner])
    frame_of_step = frames_of_steps(num_steps, dt)
    out = []
    for i, (scene, scene_map) in enumerate(zip(scenes, scene_maps)):
        sl = slice(int(offsets[i]), int(offsets[i + 1]))
        present = joint.present[:, sl]
        if overlap0[sl].any():
            present = present & ~overlap0[None, sl]
        red = red_lights(scene, scene_map, frame_of_step)
        out.append(
            ScoringObservation(
                corners=np.ascontiguousarray(corners[:, sl]),
                centers=np.ascontiguousarray(b[:, sl, :2]),
                radius=np.ascontiguousarray(radius[:, sl]),
                present=np.ascontiguousarray(present),
                velocities=np.ascontiguousarray(joint.velocities[:, sl]),
                first_speed=first_speed[sl].copy(),
                is_agent=joint.is_agent[sl].copy(),
                ids=scene.object_ids,
                red_geoms=red[0],
                red_active=red[1],
            )
        )
    return out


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
    is_agent = np.array([x in ("vehicle", "pedestrian", "bicycle") for x in scene.object_types], dtype=bool)
    obs = Observation(
        boxes, np.repeat(vel0[None], len(t), axis=0), present, vel0.copy(), is_agent, scene.object_ids
    )
    red = red_lights(scene, scene_map, np.zeros(len(t), dtype=np.int64))
    return to_scoring_observation(obs, red)
