"""Scoring inputs: one `ScoringScene` per scene token and the `Trajectory` a planner submits.

Frames (see docs/contracts.md): everything in a `ScoringScene` is in the GLOBAL frame (metres, x east,
y north, headings counter-clockwise from +x, radians) exactly as NAVSIM's metric cache, except the ego
velocities / accelerations, which are in the ego frame (x forward, y left) like nuPlan's `EgoState`,
and the human future trajectory, which is a `Trajectory` in the t = 0 rear-axle ego frame.

Every array is validated on construction (shape, dtype, finite values, monotonic time); a failure
raises `ValueError` / `TypeError` naming the scene token and the field. The classes compare by identity
(`eq=False`): field-wise `==` on numpy arrays has no single truth value.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from enum import StrEnum

import numpy as np

#: Number of poses in a submitted trajectory and their spacing (NAVSIM's default TrajectorySampling).
TRAJECTORY_POSES = 8
TRAJECTORY_INTERVAL_S = 0.5

#: Column layout of an ego state row: rear-axle pose in the global frame, velocity and acceleration
#: in the ego frame (x forward, y left).
EGO_STATE_FIELDS = ("x", "y", "heading", "vx", "vy", "ax", "ay")

#: Column layout of an object box row (global frame; centre of the box, heading of its length axis).
BOX_FIELDS = ("x", "y", "heading", "length", "width")

#: Spacing of the annotated object frames and traffic-light frames (OpenScene / NAVSIM logs are 2 Hz).
FRAME_INTERVAL_S = 0.5

#: Moving tracked-object types (nuPlan AGENT_TYPES without ego); they carry velocities.
AGENT_TYPES = frozenset({"vehicle", "pedestrian", "bicycle"})
#: Static object types; a collision with one of them costs NC 0.5 instead of 0.
STATIC_TYPES = frozenset({"traffic_cone", "barrier", "czone_sign", "generic_object"})
OBJECT_TYPES = AGENT_TYPES | STATIC_TYPES


class MapLayer(StrEnum):
    """Semantic type of a map polygon (the layers NAVSIM's PDMDrivableMap stores)."""

    ROADBLOCK = "roadblock"
    LANE = "lane"
    LANE_CONNECTOR = "lane_connector"
    INTERSECTION = "intersection"
    CARPARK = "carpark"


#: Layers whose union is the drivable area for DAC (DRIVABLE_AREA is never populated in NAVSIM).
DRIVABLE_LAYERS = frozenset({MapLayer.ROADBLOCK, MapLayer.INTERSECTION, MapLayer.CARPARK})
#: Layers that count as "a lane" for MULTIPLE_LANES and ONCOMING_TRAFFIC.
LANE_LAYERS = frozenset({MapLayer.LANE, MapLayer.LANE_CONNECTOR})


def _as_float_array(
    value: object, name: str, shape: tuple[int | None, ...], owner: str, allow_nan: bool = False
) -> np.ndarray:
    """`value` as a finite float64 array whose shape matches `shape` (None = any length); with
    `allow_nan`, NaN (and only NaN) stands for "unknown"."""
    try:
        arr = np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise TypeError(f"{owner}: field {name!r} is not numeric: {exc}") from exc
    if arr.ndim != len(shape) or any(s is not None and a != s for a, s in zip(arr.shape, shape)):
        want = "(" + ", ".join("N" if s is None else str(s) for s in shape) + ")"
        raise ValueError(f"{owner}: field {name!r} must have shape {want}, got {arr.shape}")
    bad_mask = np.isinf(arr) if allow_nan else ~np.isfinite(arr)
    if np.any(bad_mask):
        bad = np.argwhere(bad_mask)[0].tolist()
        raise ValueError(f"{owner}: field {name!r} has a non-finite value at index {bad}")
    arr = arr.copy()
    arr.setflags(write=False)
    return arr


def _as_str_tuple(value: object, name: str, owner: str) -> tuple[str, ...]:
    if isinstance(value, str):
        raise TypeError(f"{owner}: field {name!r} must be a sequence of strings, not a single string")
    out = tuple(value)  # type: ignore[arg-type]
    for item in out:
        if not isinstance(item, str):
            raise TypeError(f"{owner}: field {name!r} holds a non-string {item!r}")
    return out


@dataclass(frozen=True, eq=False)
class Trajectory:
    """A planned trajectory: 8 future rear-axle poses at 0.5 s (t = 0.5 .. 4.0 s).

    Poses are `(x, y, heading)` in the ego frame of the t = 0 rear axle (x forward, y left, radians).
    """

    poses: np.ndarray
    """float64 (8, 3): `(x, y, heading)` per future step, ego frame of the current rear axle."""

    def __post_init__(self) -> None:
        arr = _as_float_array(self.poses, "poses", (None, 3), "Trajectory")
        if arr.shape[0] != TRAJECTORY_POSES:
            raise ValueError(
                f"Trajectory: field 'poses' must have {TRAJECTORY_POSES} poses, got {arr.shape[0]}"
            )
        object.__setattr__(self, "poses", arr)

    @classmethod
    def from_array(cls, poses: object) -> Trajectory:
        """Wrap an `(8, 3)` array-like (numpy, list) as a validated trajectory."""
        return cls(np.asarray(poses, dtype=np.float64))


@dataclass(frozen=True, eq=False)
class MapPolygon:
    """One map element: a polygon with its layer, id and (for lanes) centerline and speed limit."""

    id: str
    """Map id, unique within the scene (NAVSIM keeps the nuPlan map token)."""
    layer: MapLayer
    """Semantic layer of the polygon."""
    exterior: np.ndarray
    """float64 (K, 2), K >= 3: the outer ring in the global frame (closing point optional, no holes)."""
    parent_id: str = ""
    """Lane -> its roadblock id; lane connector -> its intersection (or roadblock-connector) id; else ''."""
    centerline: np.ndarray | None = None
    """float64 (L, 2), L >= 2, global frame, ordered along the legal driving direction; lanes and lane
    connectors only (None elsewhere)."""
    speed_limit: float = float("nan")
    """Speed limit in m/s for lanes / lane connectors (NaN = unknown; PDM-Closed falls back to 15 m/s)."""

    def __post_init__(self) -> None:
        owner = f"MapPolygon {self.id!r}"
        if not isinstance(self.id, str) or not self.id:
            raise ValueError(f"{owner}: field 'id' must be a non-empty string")
        try:
            object.__setattr__(self, "layer", MapLayer(self.layer))
        except ValueError as exc:
            raise ValueError(
                f"{owner}: field 'layer' is {self.layer!r}, not one of {[m.value for m in MapLayer]}"
            ) from exc
        ext = _as_float_array(self.exterior, "exterior", (None, 2), owner)
        if ext.shape[0] < 3:
            raise ValueError(f"{owner}: field 'exterior' needs at least 3 points, got {ext.shape[0]}")
        object.__setattr__(self, "exterior", ext)
        if self.centerline is not None:
            cl = _as_float_array(self.centerline, "centerline", (None, 2), owner)
            if cl.shape[0] < 2:
                raise ValueError(f"{owner}: field 'centerline' needs at least 2 points, got {cl.shape[0]}")
            object.__setattr__(self, "centerline", cl)
        if not isinstance(self.parent_id, str):
            raise TypeError(f"{owner}: field 'parent_id' must be a string")
        limit = float(self.speed_limit)
        if not (np.isnan(limit) or limit > 0):
            raise ValueError(f"{owner}: field 'speed_limit' must be positive or NaN, got {limit}")
        object.__setattr__(self, "speed_limit", limit)


@dataclass(frozen=True, eq=False)
class LaneGraph:
    """Lane topology near the ego: which lane / lane connector drives into which, their roadblocks
    (lanes) or roadblock connectors (lane connectors), and speed limits (what reactive traffic follows).

    `L` lanes and lane connectors, each a `MapPolygon` of a `LANE_LAYERS` layer in the same scene. Edges
    to lanes outside the scene are dropped when the graph is built, so every successor / predecessor is
    one of `lane_ids`, and the two directions agree (b in successors of a <=> a in predecessors of b).
    """

    lane_ids: tuple[str, ...]
    """(L,) unique map ids of the lanes and lane connectors (the `MapPolygon.id`s)."""
    roadblock_ids: tuple[str, ...]
    """(L,) the roadblock holding each lane, or the roadblock connector holding each lane connector."""
    is_connector: np.ndarray
    """bool (L,): True for a lane connector (its `roadblock_ids` entry is a roadblock connector)."""
    successors: tuple[tuple[str, ...], ...]
    """(L,) per lane, the ids of the lanes / connectors whose start joins its end (driving order)."""
    predecessors: tuple[tuple[str, ...], ...]
    """(L,) per lane, the ids of the lanes / connectors whose end joins its start."""
    speed_limits: np.ndarray
    """float64 (L,): speed limit in m/s per lane, NaN where the map has none."""

    def __post_init__(self) -> None:
        owner = "LaneGraph"
        ids = _as_str_tuple(self.lane_ids, "lane_ids", owner)
        if len(set(ids)) != len(ids):
            dup = sorted({i for i in ids if ids.count(i) > 1})
            raise ValueError(f"{owner}: field 'lane_ids' has duplicate ids {dup[:5]}")
        n = len(ids)
        blocks = _as_str_tuple(self.roadblock_ids, "roadblock_ids", owner)
        if len(blocks) != n:
            raise ValueError(f"{owner}: field 'roadblock_ids' has {len(blocks)} entries, not {n}")
        if any(not b for b in blocks):
            raise ValueError(f"{owner}: field 'roadblock_ids' has an empty id")
        conn = np.asarray(self.is_connector)
        if conn.dtype != np.bool_ or conn.shape != (n,):
            raise ValueError(
                f"{owner}: field 'is_connector' must be bool of shape ({n},), got {conn.dtype} {conn.shape}"
            )
        known = set(ids)
        edges = {}
        for name in ("successors", "predecessors"):
            rows = tuple(getattr(self, name))
            if len(rows) != n:
                raise ValueError(f"{owner}: field {name!r} has {len(rows)} entries, not {n}")
            rows = tuple(_as_str_tuple(r, name, owner) for r in rows)
            for lane, row in zip(ids, rows):
                unknown = sorted(set(row) - known)
                if unknown:
                    raise ValueError(
                        f"{owner}: field {name!r} of lane {lane!r} names unknown lanes {unknown[:5]}"
                    )
                if len(set(row)) != len(row):
                    raise ValueError(f"{owner}: field {name!r} of lane {lane!r} repeats an id")
            edges[name] = rows
        forward = {(a, b) for a, row in zip(ids, edges["successors"]) for b in row}
        backward = {(a, b) for b, row in zip(ids, edges["predecessors"]) for a in row}
        if forward != backward:
            a, b = sorted(forward ^ backward)[0]
            raise ValueError(
                f"{owner}: fields 'successors' and 'predecessors' disagree on the edge {a!r} -> {b!r}"
            )
        limits = _as_float_array(
            np.asarray(self.speed_limits, dtype=np.float64), "speed_limits", (n,), owner, allow_nan=True
        )
        if np.any(limits <= 0):
            raise ValueError(
                f"{owner}: field 'speed_limits' must be positive or NaN, got {float(limits[limits <= 0][0])}"
            )
        conn = conn.copy()
        conn.setflags(write=False)
        for name, value in (
            ("lane_ids", ids),
            ("roadblock_ids", blocks),
            ("is_connector", conn),
            ("successors", edges["successors"]),
            ("predecessors", edges["predecessors"]),
            ("speed_limits", limits),
        ):
            object.__setattr__(self, name, value)

    @classmethod
    def within(
        cls,
        lane_ids: tuple[str, ...],
        roadblock_ids: tuple[str, ...],
        is_connector: object,
        successors: tuple[tuple[str, ...], ...],
        predecessors: tuple[tuple[str, ...], ...],
        speed_limits: object,
    ) -> LaneGraph:
        """The graph of these lanes with every edge to a lane outside `lane_ids` dropped (a scene keeps
        only the map near the ego, while a map's edges run on beyond it)."""
        known = set(lane_ids)
        return cls(
            lane_ids=tuple(lane_ids),
            roadblock_ids=tuple(roadblock_ids),
            is_connector=np.asarray(is_connector, dtype=bool),
            successors=tuple(tuple(x for x in row if x in known) for row in successors),
            predecessors=tuple(tuple(x for x in row if x in known) for row in predecessors),
            speed_limits=np.asarray(speed_limits, dtype=np.float64),
        )

    def index(self, lane_id: str) -> int:
        """Position of `lane_id` in `lane_ids` (KeyError naming it if absent)."""
        try:
            return self.lane_ids.index(lane_id)
        except ValueError:
            raise KeyError(f"LaneGraph: no lane {lane_id!r}") from None


@dataclass(frozen=True, eq=False)
class PDMReference:
    """A stored PDM-Closed EPDMS reference and the settings that planned it.

    The reference depends on the evaluation mode (navsim and spec plan differently) and on every scorer
    and planner constant (the proposals are ranked with the metric set), so it records them: an evaluator
    uses it only when `settings_key` equals its own and plans afresh otherwise.
    """

    poses: np.ndarray
    """float64 (K, 3), K >= 41: global rear-axle poses (x, y, heading) at 0.1 s from t = 0."""
    mode: str
    """The `EvalMode` value ('navsim' or 'spec') it was planned in (also part of `settings_key`)."""
    settings_key: str
    """`superad_eval.reference_key.reference_settings_key` of the scorer and planner configs used."""

    def __post_init__(self) -> None:
        poses = _as_float_array(self.poses, "pdm_reference.poses", (None, 3), "PDMReference")
        if poses.shape[0] < 41:
            raise ValueError(f"PDMReference: field 'poses' needs >= 41 poses at 0.1 s, got {poses.shape[0]}")
        object.__setattr__(self, "poses", poses)
        if self.mode not in ("navsim", "spec"):
            raise ValueError(f"PDMReference: field 'mode' is {self.mode!r}, not 'navsim' or 'spec'")
        if not isinstance(self.settings_key, str) or not self.settings_key:
            raise ValueError(
                f"PDMReference: field 'settings_key' must be a non-empty string, got {self.settings_key!r}"
            )


@dataclass(frozen=True, eq=False)
class ScoringScene:
    """Everything the PDMS / EPDMS scorer needs for one scene token (NAVSIM's metric cache, restated).

    Object frames: `F` annotated frames at 2 Hz starting at t = 0 (F = 9 covers the 4 s horizon that
    EPDMS scores; v1 PDMS uses up to 11 for its 5 s TTC look-ahead). `N` objects, `P` past ego states,
    `T` traffic-light lane connectors.
    """

    token: str
    """Unique scene token."""
    log_name: str
    """Log the scene comes from; EC pairs consecutive frames of the same log."""
    timestamp_s: float
    """Absolute time of the t = 0 frame, seconds."""
    ego_state: np.ndarray
    """float64 (7,): t = 0 ego state, columns EGO_STATE_FIELDS (rear-axle pose global; v, a ego frame)."""
    past_ego_states: np.ndarray
    """float64 (P, 7), P >= 1: logged ego states at `past_times_s`, ascending, same columns; NAVSIM uses the
    4 states at t = -1.5, -1.0, -0.5, 0.0 s. Feeds the history part of HC."""
    past_times_s: np.ndarray
    """float64 (P,): times of `past_ego_states` relative to t = 0, strictly increasing, all <= 0."""
    human_trajectory: Trajectory | None
    """The logged (expert) future, 8 poses in the t = 0 ego frame, or None when there is none. Used by the
    human filter (stage-1 scenes only) and the `human` baseline."""
    map_polygons: tuple[MapPolygon, ...]
    """Roadblocks, lanes, lane connectors, intersections and carparks near the ego (global frame)."""
    route_lane_ids: tuple[str, ...]
    """Ids of the lanes and lane connectors of the (corrected) route roadblocks: DDC and MULTIPLE_LANES."""
    centerline: np.ndarray
    """float64 (C, 2), C >= 2: the route centerline polyline in the global frame, in driving order.
    EP progress is arc length along it, LK deviation is distance to it, PDM-Closed follows it."""
    object_ids: tuple[str, ...]
    """(N,) persistent track tokens of the agents and static objects."""
    object_types: tuple[str, ...]
    """(N,) one of OBJECT_TYPES per object."""
    object_boxes: np.ndarray
    """float64 (F, N, 5): per 2 Hz frame and object, BOX_FIELDS in the global frame (ignored where absent)."""
    object_velocities: np.ndarray
    """float64 (F, N, 2): global-frame (vx, vy) in m/s; zero for static objects."""
    object_present: np.ndarray
    """bool (F, N): whether the object is annotated in that frame."""
    traffic_light_lane_ids: tuple[str, ...] = ()
    """(T,) lane-connector ids that carry a traffic light."""
    traffic_light_red: np.ndarray = field(default_factory=lambda: np.zeros((1, 0), dtype=bool))
    """bool (F_tl, T): red (True) or not per 2 Hz frame starting at t = 0; held zero-order to 10 Hz.
    F_tl >= 1 (frames past the last one reuse it)."""
    tl_route_lane_ids: tuple[str, ...] | None = None
    """Lane ids of the UNcorrected route, used to keep only on-route red lights (NAVSIM's quirk); None
    means `route_lane_ids`."""
    previous_token: str = ""
    """Token of the same log's frame 0.5 s earlier, for EC pairing ('' if none was evaluated)."""
    stage: int = 1
    """1 for original (stage-1 / one-stage) scenes, 2 for synthetic stage-2 follow-up scenes."""
    parent_token: str = ""
    """Stage 2 only: the stage-1 token whose plan this scene follows; its plan endpoint is compared with
    this scene's start position (`ego_state[:2]`) for the Gaussian stage-2 weight."""
    scenario_type: str = ""
    """Free-form scenario tag for per-type breakdowns (e.g. 'lane_follow', 'unprotected_left')."""
    pdm_reference: PDMReference | None = None
    """Optional precomputed PDM-Closed trajectory for EPDMS with the mode and settings that planned it
    (NAVSIM's metric-cache `trajectory`; see `superad_eval.attach_pdm_references`). Used only by an
    evaluator with the same settings; None (or other settings): the evaluator plans it on the fly."""
    lane_graph: LaneGraph | None = None
    """Lane successors / predecessors, roadblock (connector) membership and speed limits of the scene's
    lanes and lane connectors; None when the source had none (files written before it was stored)."""

    def __post_init__(self) -> None:
        owner = f"ScoringScene {self.token!r}"
        for name in ("token", "log_name", "previous_token", "parent_token", "scenario_type"):
            if not isinstance(getattr(self, name), str):
                raise TypeError(f"{owner}: field {name!r} must be a string, got {type(getattr(self, name))}")
        if not self.token:
            raise ValueError("ScoringScene: field 'token' must be a non-empty string")
        ts = float(self.timestamp_s)
        if not np.isfinite(ts):
            raise ValueError(f"{owner}: field 'timestamp_s' is not finite")
        object.__setattr__(self, "timestamp_s", ts)
        object.__setattr__(self, "ego_state", _as_float_array(self.ego_state, "ego_state", (7,), owner))
        past = _as_float_array(self.past_ego_states, "past_ego_states", (None, 7), owner)
        if past.shape[0] < 1:
            raise ValueError(f"{owner}: field 'past_ego_states' needs at least one state")
        times = _as_float_array(self.past_times_s, "past_times_s", (past.shape[0],), owner)
        if np.any(np.diff(times) <= 0):
            raise ValueError(f"{owner}: field 'past_times_s' must increase strictly, got {times.tolist()}")
        if times[-1] > 1e-9:
            raise ValueError(f"{owner}: field 'past_times_s' must be <= 0 (t = 0 is now), got {times[-1]}")
        object.__setattr__(self, "past_ego_states", past)
        object.__setattr__(self, "past_times_s", times)
        if self.human_trajectory is not None and not isinstance(self.human_trajectory, Trajectory):
            object.__setattr__(self, "human_trajectory", Trajectory.from_array(self.human_trajectory))

        polys = tuple(self.map_polygons)
        for p in polys:
            if not isinstance(p, MapPolygon):
                raise TypeError(f"{owner}: field 'map_polygons' holds {type(p).__name__}, not MapPolygon")
        ids = [p.id for p in polys]
        if len(set(ids)) != len(ids):
            dup = sorted({i for i in ids if ids.count(i) > 1})
            raise ValueError(f"{owner}: field 'map_polygons' has duplicate ids {dup[:5]}")
        object.__setattr__(self, "map_polygons", polys)
        route = _as_str_tuple(self.route_lane_ids, "route_lane_ids", owner)
        object.__setattr__(self, "route_lane_ids", route)
        if self.tl_route_lane_ids is not None:
            object.__setattr__(
                self, "tl_route_lane_ids", _as_str_tuple(self.tl_route_lane_ids, "tl_route_lane_ids", owner)
            )
        cl = _as_float_array(self.centerline, "centerline", (None, 2), owner)
        if cl.shape[0] < 2:
            raise ValueError(f"{owner}: field 'centerline' needs at least 2 points, got {cl.shape[0]}")
        object.__setattr__(self, "centerline", cl)

        oids = _as_str_tuple(self.object_ids, "object_ids", owner)
        if len(set(oids)) != len(oids):
            raise ValueError(f"{owner}: field 'object_ids' has duplicates")
        otypes = _as_str_tuple(self.object_types, "object_types", owner)
        if len(otypes) != len(oids):
            raise ValueError(f"{owner}: field 'object_types' has {len(otypes)} entries, not {len(oids)}")
        bad = sorted(set(otypes) - OBJECT_TYPES)
        if bad:
            raise ValueError(
                f"{owner}: field 'object_types' has unknown types {bad}; allowed {sorted(OBJECT_TYPES)}"
            )
        object.__setattr__(self, "object_ids", oids)
        object.__setattr__(self, "object_types", otypes)
        n = len(oids)
        present = np.asarray(self.object_present)
        if present.dtype != np.bool_:
            raise TypeError(f"{owner}: field 'object_present' must be bool, got {present.dtype}")
        if present.ndim != 2 or present.shape[1] != n or present.shape[0] < 1:
            raise ValueError(
                f"{owner}: field 'object_present' must have shape (F >= 1, {n}), got {present.shape}"
            )
        f = present.shape[0]
        boxes = _as_float_array(self.object_boxes, "object_boxes", (f, n, 5), owner)
        if np.any(boxes[..., 3:5][present] <= 0):
            raise ValueError(f"{owner}: field 'object_boxes' has a non-positive length or width")
        vel = _as_float_array(self.object_velocities, "object_velocities", (f, n, 2), owner)
        present = present.copy()
        present.setflags(write=False)
        object.__setattr__(self, "object_present", present)
        object.__setattr__(self, "object_boxes", boxes)
        object.__setattr__(self, "object_velocities", vel)

        tl_ids = _as_str_tuple(self.traffic_light_lane_ids, "traffic_light_lane_ids", owner)
        red = np.asarray(self.traffic_light_red)
        if red.dtype != np.bool_:
            raise TypeError(f"{owner}: field 'traffic_light_red' must be bool, got {red.dtype}")
        if red.ndim != 2 or red.shape[1] != len(tl_ids) or red.shape[0] < 1:
            raise ValueError(
                f"{owner}: field 'traffic_light_red' must have shape (F_tl >= 1, {len(tl_ids)}), "
                f"got {red.shape}"
            )
        red = red.copy()
        red.setflags(write=False)
        object.__setattr__(self, "traffic_light_lane_ids", tl_ids)
        object.__setattr__(self, "traffic_light_red", red)
        if self.pdm_reference is not None and not isinstance(self.pdm_reference, PDMReference):
            raise TypeError(
                f"{owner}: field 'pdm_reference' must be a PDMReference (poses with the mode and settings "
                f"that planned them), got {type(self.pdm_reference).__name__}"
            )
        if self.lane_graph is not None:
            if not isinstance(self.lane_graph, LaneGraph):
                raise TypeError(
                    f"{owner}: field 'lane_graph' must be a LaneGraph, got {type(self.lane_graph).__name__}"
                )
            lanes = {p.id for p in polys if p.layer in LANE_LAYERS}
            missing = [i for i in self.lane_graph.lane_ids if i not in lanes]
            if missing:
                raise ValueError(
                    f"{owner}: field 'lane_graph' names lanes {missing[:5]} that are not lane or "
                    "lane-connector map polygons of the scene"
                )
        if self.stage not in (1, 2):
            raise ValueError(f"{owner}: field 'stage' must be 1 or 2, got {self.stage!r}")
        if self.stage == 2 and not self.parent_token:
            raise ValueError(f"{owner}: field 'parent_token' is required for a stage-2 scene")

    @property
    def synthetic(self) -> bool:
        """NAVSIM's SYNTHETIC scene type (stage 2): no human filter, no human trajectory."""
        return self.stage == 2

    @property
    def num_objects(self) -> int:
        """N, the number of tracked objects."""
        return len(self.object_ids)
