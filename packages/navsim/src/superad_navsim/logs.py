"""The per-log frame pickles of OpenScene / NAVSIM (`navsim_logs/<split>/<log_name>.pkl`).

Each file is a pickled list of frame dicts at 2 Hz (written by OpenScene's
`create_openscene_metadata.py`, read by NAVSIM's `Scene.from_scene_dict_list`). The fields used here:

- `token`, `log_name`, `scene_token`, `map_location`: str; `timestamp`: int microseconds;
- `roadblock_ids`: list[str], the scene's route roadblocks;
- `traffic_lights`: list of (lane_connector_id int, is_red bool);
- `ego2global_translation` (3,), `ego2global_rotation` (w, x, y, z): ego (rear axle) -> global (UTM);
- `ego_dynamic_state`: (vx, vy, ax, ay) in the ego frame;
- `driving_command`: int one-hot (4,): left, straight, right, unknown;
- `lidar2ego_translation` (3,), `lidar2ego_rotation` (w, x, y, z): lidar -> ego;
- `cams[CAM_*]`: `data_path` (relative to sensor_blobs/<split>), `sensor2lidar_rotation` (3, 3),
  `sensor2lidar_translation` (3,) (camera with OpenCV axes -> lidar), `cam_intrinsic` (3, 3),
  `distortion` (5,);
- `anns`: `gt_boxes` (N, 7) x, y, z, length, width, height, heading in the ego frame; `gt_names` (N,);
  `gt_velocity_3d` (N, 3); `instance_tokens`, `track_tokens`.

Test splits ship frames without `anns`; they read with empty annotations and `has_annotations` False.
"""

from __future__ import annotations

import pickle
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from superad_navsim.geometry import pose_matrix, quaternion_yaw

#: The eight cameras of a NAVSIM frame, in NAVSIM's `Cameras` order.
CAMERA_NAMES = ("CAM_F0", "CAM_L0", "CAM_L1", "CAM_L2", "CAM_R0", "CAM_R1", "CAM_R2", "CAM_B0")
#: Keys a frame dict must have.
REQUIRED_KEYS = (
    "token",
    "timestamp",
    "log_name",
    "scene_token",
    "map_location",
    "roadblock_ids",
    "traffic_lights",
    "ego2global_translation",
    "ego2global_rotation",
    "ego_dynamic_state",
    "driving_command",
    "lidar2ego_translation",
    "lidar2ego_rotation",
    "cams",
)
CAMERA_KEYS = (
    "data_path",
    "sensor2lidar_rotation",
    "sensor2lidar_translation",
    "cam_intrinsic",
    "distortion",
)
ANNOTATION_KEYS = ("gt_boxes", "gt_names", "gt_velocity_3d", "instance_tokens", "track_tokens")


@dataclass(frozen=True, eq=False)
class CameraRecord:
    """One camera of one frame."""

    name: str
    """`CAM_F0` ... `CAM_B0`."""
    data_path: str
    """JPEG path relative to `sensor_blobs/<split>`."""
    sensor2lidar_rotation: np.ndarray
    """float64 (3, 3): camera (x right, y down, z forward) -> lidar rotation."""
    sensor2lidar_translation: np.ndarray
    """float64 (3,): camera origin in the lidar frame (m)."""
    intrinsics: np.ndarray
    """float64 (3, 3): pinhole K (pixels)."""
    distortion: np.ndarray
    """float64 (K,): OpenCV distortion coefficients as logged (not applied)."""


@dataclass(frozen=True, eq=False)
class Annotations:
    """Boxes of one frame, in that frame's ego frame (x forward, y left, rear axle)."""

    boxes: np.ndarray
    """float64 (N, 7): x, y, z, length, width, height, heading."""
    names: tuple[str, ...]
    """(N,) nuPlan object types (vehicle, pedestrian, bicycle, traffic_cone, barrier, czone_sign,
    generic_object)."""
    velocity_3d: np.ndarray
    """float64 (N, 3): velocities as logged; NAVSIM rotates `[:2]` by the ego heading to get global ones."""
    instance_tokens: tuple[str, ...]
    """(N,) per-frame box tokens."""
    track_tokens: tuple[str, ...]
    """(N,) persistent object ids across frames."""


@dataclass(frozen=True, eq=False)
class LogFrame:
    """One 2 Hz frame of a log, validated and typed."""

    token: str
    """Frame (lidar_pc) token; a scene's token is that of its current frame."""
    timestamp_us: int
    """Microseconds."""
    log_name: str
    """Log the frame belongs to."""
    scene_token: str
    """nuPlan scene of the frame."""
    map_location: str
    """City map name, e.g. us-pa-pittsburgh-hazelwood."""
    roadblock_ids: tuple[str, ...]
    """Route roadblocks (and roadblock connectors), in route order."""
    traffic_lights: tuple[tuple[str, bool], ...]
    """(lane connector id, red) per logged light."""
    ego2global: np.ndarray
    """float64 (4, 4): ego (rear axle) -> global."""
    ego_pose: np.ndarray
    """float64 (3,): global rear-axle (x, y, heading), heading = the quaternion's yaw as NAVSIM takes it."""
    ego_dynamic_state: np.ndarray
    """float64 (4,): vx, vy, ax, ay in the ego frame."""
    driving_command: np.ndarray
    """int64 (4,): one-hot left, straight, right, unknown."""
    lidar2ego: np.ndarray
    """float64 (4, 4): lidar -> ego."""
    cameras: dict[str, CameraRecord]
    """Logged cameras by name (usually all eight)."""
    annotations: Annotations
    """Boxes (empty on test splits)."""
    has_annotations: bool
    """Whether the frame carried `anns`."""
    lidar_path: str = ""
    """Merged point cloud path relative to sensor_blobs/<split> (not read here)."""


def _array(value: Any, shape: tuple[int, ...], where: str, key: str) -> np.ndarray:
    try:
        arr = np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"{where}: field {key!r} is not numeric: {exc}") from exc
    if arr.shape != shape:
        raise ValueError(f"{where}: field {key!r} has shape {arr.shape}, expected {shape}")
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"{where}: field {key!r} has non-finite values")
    return arr


def _annotations(anns: Any, where: str) -> Annotations:
    if not isinstance(anns, dict):
        raise ValueError(f"{where}: field 'anns' is {type(anns).__name__}, not a dict")
    missing = [k for k in ANNOTATION_KEYS if k not in anns]
    if missing:
        raise ValueError(f"{where}: field 'anns' lacks {missing}")
    boxes = (
        np.asarray(anns["gt_boxes"], dtype=np.float64).reshape(-1, 7)
        if len(anns["gt_boxes"])
        else np.zeros((0, 7))
    )
    n = len(boxes)
    vel = np.asarray(anns["gt_velocity_3d"], dtype=np.float64).reshape(-1, 3) if n else np.zeros((0, 3))
    names = tuple(str(s) for s in anns["gt_names"])
    inst = tuple(str(s) for s in anns["instance_tokens"])
    track = tuple(str(s) for s in anns["track_tokens"])
    for key, seq in (
        ("gt_velocity_3d", vel),
        ("gt_names", names),
        ("instance_tokens", inst),
        ("track_tokens", track),
    ):
        if len(seq) != n:
            raise ValueError(f"{where}: anns[{key!r}] has {len(seq)} entries, gt_boxes has {n}")
    if not (np.all(np.isfinite(boxes)) and np.all(np.isfinite(vel))):
        raise ValueError(f"{where}: anns has non-finite boxes or velocities")
    return Annotations(boxes, names, vel, inst, track)


def parse_frame(raw: Any, where: str) -> LogFrame:
    """One frame dict of a log pickle as a `LogFrame`; `where` names file and index in errors."""
    if not isinstance(raw, dict):
        raise ValueError(f"{where}: frame is {type(raw).__name__}, not a dict")
    missing = [k for k in REQUIRED_KEYS if k not in raw]
    if missing:
        raise ValueError(f"{where}: frame lacks keys {missing}")
    where = f"{where} (token {raw['token']!r})"
    rot = _array(raw["ego2global_rotation"], (4,), where, "ego2global_rotation")
    trans = _array(raw["ego2global_translation"], (3,), where, "ego2global_translation")
    command = np.asarray(raw["driving_command"]).reshape(-1)
    if command.shape != (4,) or not np.all(np.isin(command, (0, 1))):
        raise ValueError(f"{where}: field 'driving_command' must be a one-hot (4,), got {command.tolist()}")
    cams = {}
    if not isinstance(raw["cams"], dict):
        raise ValueError(f"{where}: field 'cams' is not a dict")
    for name, cam in raw["cams"].items():
        if not cam:  # NAVSIM writes {} for a camera it did not keep
            continue
        cwhere = f"{where} cams[{name!r}]"
        if name not in CAMERA_NAMES:
            raise ValueError(f"{cwhere}: unknown camera name (expected one of {CAMERA_NAMES})")
        lack = [k for k in CAMERA_KEYS if k not in cam]
        if lack:
            raise ValueError(f"{cwhere}: lacks keys {lack}")
        cams[name] = CameraRecord(
            name=name,
            data_path=str(cam["data_path"]),
            sensor2lidar_rotation=_array(
                cam["sensor2lidar_rotation"], (3, 3), cwhere, "sensor2lidar_rotation"
            ),
            sensor2lidar_translation=_array(
                cam["sensor2lidar_translation"], (3,), cwhere, "sensor2lidar_translation"
            ),
            intrinsics=_array(cam["cam_intrinsic"], (3, 3), cwhere, "cam_intrinsic"),
            distortion=np.asarray(cam["distortion"], dtype=np.float64).reshape(-1),
        )
    has_anns = raw.get("anns") is not None
    anns = (
        _annotations(raw["anns"], where)
        if has_anns
        else _annotations({k: [] for k in ANNOTATION_KEYS}, where)
    )
    lights = []
    for item in raw["traffic_lights"]:
        try:
            lane_connector, red = item
        except (TypeError, ValueError) as exc:
            raise ValueError(
                f"{where}: traffic_lights entry {item!r} is not (lane_connector_id, is_red)"
            ) from exc
        lights.append((str(int(lane_connector)), bool(red)))
    ego2global = pose_matrix(rot, trans)
    return LogFrame(
        token=str(raw["token"]),
        timestamp_us=int(raw["timestamp"]),
        log_name=str(raw["log_name"]),
        scene_token=str(raw["scene_token"]),
        map_location=str(raw["map_location"]),
        roadblock_ids=tuple(str(r) for r in raw["roadblock_ids"]),
        traffic_lights=tuple(lights),
        ego2global=ego2global,
        ego_pose=np.array([trans[0], trans[1], quaternion_yaw(rot)]),
        ego_dynamic_state=_array(raw["ego_dynamic_state"], (4,), where, "ego_dynamic_state"),
        driving_command=command.astype(np.int64),
        lidar2ego=pose_matrix(
            _array(raw["lidar2ego_rotation"], (4,), where, "lidar2ego_rotation"),
            _array(raw["lidar2ego_translation"], (3,), where, "lidar2ego_translation"),
        ),
        cameras=cams,
        annotations=anns,
        has_annotations=has_anns,
        lidar_path=str(raw.get("lidar_path") or ""),
    )


def read_log(path: str | Path) -> list[LogFrame]:
    """Every frame of one log pickle, in file order (NAVSIM slices scenes in that order)."""
    path = Path(path)
    try:
        with path.open("rb") as fh:
            raw = pickle.load(fh)
    except FileNotFoundError:
        raise
    except Exception as exc:  # noqa: BLE001 - any unpickling failure is a corrupt file
        raise ValueError(f"{path}: not a readable log pickle: {exc}") from exc
    if not isinstance(raw, list):
        raise ValueError(f"{path}: a log pickle holds a list of frame dicts, got {type(raw).__name__}")
    return [parse_frame(f, f"{path}[{i}]") for i, f in enumerate(raw)]


def log_files(logs_dir: str | Path) -> list[Path]:
    """The `*.pkl` logs of one split folder, sorted by name."""
    d = Path(logs_dir)
    if not d.is_dir():
        raise FileNotFoundError(f"navsim_logs split folder not found: {d}")
    return sorted(p for p in d.iterdir() if p.suffix == ".pkl")
