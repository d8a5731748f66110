"""Hand-built scoring scenes whose scores can be worked out on paper (tests, benchmark, demos).

The base layout is a straight two-lane road along global +x: the ego lane (eastbound, y in [-2, 2],
centerline y = 0) and an oncoming lane (westbound, y in [2, 6], centerline y = 4), each in its own
roadblock, from x = -60 to x = 300. Optionally an intersection square sits across the road. Scenes can
be moved rigidly with `transform_scene` (rotation + translation of the whole world).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, replace

import numpy as np

from superad_eval.types import MapLayer, MapPolygon, ScoringScene, Trajectory

ROAD_X_MIN = -60.0
ROAD_X_MAX = 300.0
LANE_WIDTH = 4.0
NUM_FRAMES = 9


@dataclass(frozen=True)
class ObjectSpec:
    """One tracked object moving at constant global velocity from its t = 0 box (global frame)."""

    id: str
    """Track token."""
    type: str
    """One of superad_eval.types.OBJECT_TYPES."""
    x: float
    """Box centre x at t = 0, m."""
    y: float
    """Box centre y at t = 0, m."""
    heading: float = 0.0
    """Box heading, rad."""
    vx: float = 0.0
    """Global velocity x, m/s (kept over all frames)."""
    vy: float = 0.0
    """Global velocity y, m/s."""
    length: float = 4.5
    """Box length, m."""
    width: float = 2.0
    """Box width, m."""


def _rect(x0: float, x1: float, y0: float, y1: float) -> np.ndarray:
    return np.array([[x0, y0], [x1, y0], [x1, y1], [x0, y1]], dtype=np.float64)


def straight_road_map(intersection_x: tuple[float, float] | None = None) -> tuple[MapPolygon, ...]:
    """The two-lane road's polygons; `intersection_x = (x0, x1)` adds an intersection over that span."""
    w = LANE_WIDTH
    polys = [
        MapPolygon("rb_east", MapLayer.ROADBLOCK, _rect(ROAD_X_MIN, ROAD_X_MAX, -w / 2, w / 2)),
        MapPolygon("rb_west", MapLayer.ROADBLOCK, _rect(ROAD_X_MIN, ROAD_X_MAX, w / 2, 1.5 * w)),
        MapPolygon(
            "lane_east",
            MapLayer.LANE,
            _rect(ROAD_X_MIN, ROAD_X_MAX, -w / 2, w / 2),
            parent_id="rb_east",
            centerline=np.array([[ROAD_X_MIN, 0.0], [ROAD_X_MAX, 0.0]]),
            speed_limit=15.0,
        ),
        MapPolygon(
            "lane_west",
            MapLayer.LANE,
            _rect(ROAD_X_MIN, ROAD_X_MAX, w / 2, 1.5 * w),
            parent_id="rb_west",
            centerline=np.array([[ROAD_X_MAX, w], [ROAD_X_MIN, w]]),
            speed_limit=15.0,
        ),
    ]
    if intersection_x is not None:
        x0, x1 = intersection_x
        polys.append(MapPolygon("isec", MapLayer.INTERSECTION, _rect(x0, x1, -w / 2 - 10, 1.5 * w + 10)))
    return tuple(polys)


def constant_velocity_states(speed: float, times: np.ndarray) -> np.ndarray:
    """Ego states (len(times), 7) driving along +x at `speed` through the origin at t = 0."""
    states = np.zeros((len(times), 7))
    states[:, 0] = speed * times
    states[:, 3] = speed
    return states


def straight_trajectory(speed: float, lateral: float = 0.0) -> Trajectory:
    """8 poses along the ego x axis at constant `speed`, shifted `lateral` metres to the left."""
    t = np.arange(1, 9) * 0.5
    return Trajectory(np.stack([speed * t, np.full(8, lateral), np.zeros(8)], axis=1))


def straight_road_scene(
    token: str = "scene-0000",
    *,
    ego_speed: float = 10.0,
    objects: Sequence[ObjectSpec] = (),
    intersection_x: tuple[float, float] | None = None,
    red_light_frames: Sequence[int] = (),
    log_name: str = "log-0",
    timestamp_s: float = 100.0,
    previous_token: str = "",
    human_trajectory: Trajectory | None = None,
    num_frames: int = NUM_FRAMES,
    **overrides: object,
) -> ScoringScene:
    """A scene on the straight road with the ego at the origin heading east at `ego_speed`.

    `red_light_frames` are the 2 Hz frames (0..8) in which the intersection's lane connector (which
    needs `intersection_x`) shows red; `num_frames` 2 Hz object frames are generated (11 for v1 PDMS).
    `overrides` replace any other ScoringScene field.
    """
    polys = list(straight_road_map(intersection_x))
    tl_ids: tuple[str, ...] = ()
    red = np.zeros((num_frames, 0), dtype=bool)
    route = ["lane_east"]
    if intersection_x is not None:
        x0, x1 = intersection_x
        w = LANE_WIDTH
        polys.append(
            MapPolygon(
                "lc_east",
                MapLayer.LANE_CONNECTOR,
                _rect(x0, x1, -w / 2, w / 2),
                parent_id="isec",
                centerline=np.array([[x0, 0.0], [x1, 0.0]]),
                speed_limit=15.0,
            )
        )
        route.append("lc_east")
        tl_ids = ("lc_east",)
        red = np.zeros((num_frames, 1), dtype=bool)
        red[list(red_light_frames), 0] = True
    elif red_light_frames:
        raise ValueError("straight_road_scene: red_light_frames needs intersection_x")
    past_t = np.array([-1.5, -1.0, -0.5, 0.0])
    frames_t = np.arange(num_frames) * 0.5
    n = len(objects)
    boxes = np.zeros((num_frames, n, 5))
    vel = np.zeros((num_frames, n, 2))
    for j, o in enumerate(objects):
        boxes[:, j, 0] = o.x + o.vx * frames_t
        boxes[:, j, 1] = o.y + o.vy * frames_t
        boxes[:, j, 2] = o.heading
        boxes[:, j, 3] = o.length
        boxes[:, j, 4] = o.width
        vel[:, j] = (o.vx, o.vy)
    fields: dict[str, object] = dict(
        token=token,
        log_name=log_name,
        timestamp_s=timestamp_s,
        ego_state=constant_velocity_states(ego_speed, np.zeros(1))[0],
        past_ego_states=constant_velocity_states(ego_speed, past_t),
        past_times_s=past_t,
        human_trajectory=human_trajectory if human_trajectory is not None else straight_trajectory(ego_speed),
        map_polygons=tuple(polys),
        route_lane_ids=tuple(route),
        centerline=np.array([[ROAD_X_MIN, 0.0], [ROAD_X_MAX, 0.0]]),
        object_ids=tuple(o.id for o in objects),
        object_types=tuple(o.type for o in objects),
        object_boxes=boxes,
        object_velocities=vel,
        object_present=np.ones((num_frames, n), dtype=bool),
        traffic_light_lane_ids=tl_ids,
        traffic_light_red=red,
        previous_token=previous_token,
    )
    fields.update(overrides)
    return ScoringScene(**fields)  # type: ignore[arg-type]


def transform_scene(scene: ScoringScene, angle: float, offset: tuple[float, float]) -> ScoringScene:
    """The same scene with the whole world rotated by `angle` (rad) about the origin, then shifted.

    Ego-frame quantities (velocities, accelerations, trajectories) are unchanged by construction.
    """
    c, s = np.cos(angle), np.sin(angle)
    rot = np.array([[c, -s], [s, c]])
    off = np.asarray(offset, dtype=np.float64)

    def pts(a: np.ndarray) -> np.ndarray:
        return a @ rot.T + off

    def ego(a: np.ndarray) -> np.ndarray:
        out = a.copy()
        out[..., :2] = pts(a[..., :2])
        out[..., 2] = a[..., 2] + angle
        return out

    boxes = scene.object_boxes.copy()
    boxes[..., :2] = pts(boxes[..., :2])
    boxes[..., 2] += angle
    polys = tuple(
        replace(
            p,
            exterior=pts(p.exterior),
            centerline=None if p.centerline is None else pts(p.centerline),
        )
        for p in scene.map_polygons
    )
    return replace(
        scene,
        ego_state=ego(scene.ego_state),
        past_ego_states=ego(scene.past_ego_states),
        map_polygons=polys,
        centerline=pts(scene.centerline),
        object_boxes=boxes,
        object_velocities=scene.object_velocities @ rot.T,
    )


def states_from_poses(poses: np.ndarray, dt: float = 0.1, accel: np.ndarray | None = None) -> np.ndarray:
    """Hand-made simulator states (1, T, 11) for rear-axle poses (T, 3): vx from forward differences
    (the last repeated), ax from `accel` (T,) if given else zero; everything else zero."""
    poses = np.asarray(poses, dtype=np.float64)
    t = len(poses)
    states = np.zeros((1, t, 11))
    states[0, :, :3] = poses
    step = np.linalg.norm(np.diff(poses[:, :2], axis=0), axis=1) / dt
    states[0, :-1, 3] = step
    states[0, -1, 3] = step[-1] if len(step) else 0.0
    if accel is not None:
        states[0, :, 5] = accel
    return states


def straight_poses(
    speed: float, lateral: np.ndarray | float = 0.0, steps: int = 41, dt: float = 0.1
) -> np.ndarray:
    """Rear-axle poses (steps, 3) along +x from the origin at `speed`, at lateral offset(s) y, heading 0."""
    x = speed * dt * np.arange(steps)
    y = np.broadcast_to(np.asarray(lateral, dtype=np.float64), (steps,))
    return np.stack([x, y, np.zeros(steps)], axis=1)


def traffic_scene(token: str, rng: np.random.Generator, n_agents: int = 40, **kwargs: object) -> ScoringScene:
    """The straight road with `n_agents` random objects: vehicles ahead and behind in the ego lane,
    oncoming vehicles, pedestrians on the verges and cones, seeded by `rng` (benchmark / demo load)."""
    ego_speed = float(kwargs.pop("ego_speed", rng.uniform(4.0, 12.0)))
    objs: list[ObjectSpec] = []
    for k in range(n_agents):
        kind = k % 4
        if kind == 0:  # same lane: ahead (>= 30 m, not much slower) or behind (not faster)
            ahead = rng.random() < 0.7
            x = float(rng.uniform(30, 150)) if ahead else float(rng.uniform(-60, -15))
            v = ego_speed * float(rng.uniform(0.7, 1.2) if ahead else rng.uniform(0.5, 1.0))
            objs.append(ObjectSpec(f"veh{k}", "vehicle", x, float(rng.normal(0, 0.2)), vx=v))
        elif kind == 1:  # oncoming lane
            objs.append(
                ObjectSpec(
                    f"onc{k}",
                    "vehicle",
                    float(rng.uniform(-40, 200)),
                    4.0,
                    heading=np.pi,
                    vx=-float(rng.uniform(0, 12)),
                )
            )
        elif kind == 2:  # pedestrians walking on the verge
            objs.append(
                ObjectSpec(
                    f"ped{k}",
                    "pedestrian",
                    float(rng.uniform(-20, 100)),
                    float(rng.choice([-3.5, 7.5])),
                    vx=float(rng.uniform(-1.5, 1.5)),
                    length=0.6,
                    width=0.6,
                )
            )
        else:  # cones on the verges
            objs.append(
                ObjectSpec(
                    f"cone{k}",
                    "traffic_cone",
                    float(rng.uniform(-20, 150)),
                    float(rng.choice([-2.6, 6.6])),
                    length=0.4,
                    width=0.4,
                )
            )
    return straight_road_scene(token, ego_speed=ego_speed, objects=objs, **kwargs)  # type: ignore[arg-type]


def demo_scenes(
    n: int = 8, seed: int = 0, n_agents: int = 40, frames_per_log: int = 4
) -> dict[str, ScoringScene]:
    """`n` traffic scenes in logs of `frames_per_log` consecutive frames 0.5 s apart (EC pairs), with an
    intersection and a red light in every other log. A pure function of (n, seed, n_agents)."""
    rng = np.random.default_rng(seed)
    out: dict[str, ScoringScene] = {}
    prev = ""
    for i in range(n):
        log, frame = divmod(i, frames_per_log)
        if frame == 0:
            prev = ""
            isec = (35.0, 55.0) if log % 2 else None
        token = f"demo-{i:05d}"
        kw: dict[str, object] = {"intersection_x": isec}
        if isec is not None:
            kw["red_light_frames"] = range(4, 9)
        speed = float(rng.uniform(4.0, 12.0))
        # The logged expert changes speed a little over the horizon (so it differs from constant velocity).
        factor = float(rng.uniform(0.8, 1.1))
        t = np.arange(1, 9) * 0.5
        x = speed * t * (1 + (factor - 1) * t / 8)
        human = Trajectory(np.stack([x, np.zeros(8), np.zeros(8)], axis=1))
        out[token] = traffic_scene(
            token,
            rng,
            n_agents,
            ego_speed=speed,
            human_trajectory=human,
            log_name=f"demo-log-{log}",
            timestamp_s=1000.0 * log + 0.5 * frame,
            previous_token=prev,
            scenario_type="intersection" if isec is not None else "straight",
            **kw,
        )
        prev = token
    return out
