"""NAVSIM v2 synthetic (stage-2) scenes, as `Scene.save_to_disk` writes them: one pickle per scene.

A pickle holds {"scene_metadata": asdict(SceneMetadata), "frames": [...], ...}; each frame carries
token, timestamp (us), roadblock_ids, traffic_lights, annotations (asdict(Annotations): boxes in the
frame's ego frame) and ego_status (asdict(EgoStatus), global pose). `corresponding_original_scene` is
the original frame at the same time in the same log, which NAVSIM's `filter_synthetic_scenes` matches
against the final frame of each stage-1 scene: that stage-1 scene is the synthetic scene's parent.
Cameras are not read (`camera_dict` has no lidar2ego, and the blobs live under per-token folders), so
stage-2 scenes become ScoringScenes only.
"""

from __future__ import annotations

import pickle
from pathlib import Path
from typing import Any

import numpy as np

from superad_navsim.geometry import pose_matrix, yaw_quaternion
from superad_navsim.logs import Annotations, LogFrame
from superad_navsim.scene_filter import SceneFilter
from superad_navsim.scenes import NavsimScene

METADATA_KEYS = (
    "log_name",
    "scene_token",
    "map_name",
    "initial_token",
    "num_history_frames",
    "num_future_frames",
    "corresponding_original_scene",
)
FRAME_KEYS = ("token", "timestamp", "roadblock_ids", "traffic_lights", "annotations", "ego_status")


def _vec(value: Any, size: int, where: str, key: str) -> np.ndarray:
    arr = np.asarray(value, dtype=np.float64).reshape(-1)
    if arr.shape != (size,) or not np.all(np.isfinite(arr)):
        raise ValueError(f"{where}: field {key!r} must be {size} finite numbers, got {value!r}")
    return arr


def _frame(raw: Any, meta: dict, where: str) -> LogFrame:
    if not isinstance(raw, dict):
        raise ValueError(f"{where}: frame is {type(raw).__name__}, not a dict")
    missing = [k for k in FRAME_KEYS if k not in raw]
    if missing:
        raise ValueError(f"{where}: frame lacks keys {missing}")
    where = f"{where} (token {raw['token']!r})"
    ego = raw["ego_status"]
    if not ego.get("in_global_frame", False):
        raise ValueError(f"{where}: ego_status.in_global_frame is not true (scene frames are global)")
    pose = _vec(ego["ego_pose"], 3, where, "ego_status.ego_pose")
    a = raw["annotations"]
    n = len(a["names"])
    boxes = np.asarray(a["boxes"], dtype=np.float64).reshape(-1, 7)
    vel = np.asarray(a["velocity_3d"], dtype=np.float64).reshape(-1, 3)
    if not (len(boxes) == len(vel) == len(a["track_tokens"]) == len(a["instance_tokens"]) == n):
        raise ValueError(f"{where}: annotations fields have different lengths")
    command = np.asarray(ego["driving_command"]).reshape(-1)
    if command.shape != (4,) or not np.all(np.isin(command, (0, 1))):
        raise ValueError(f"{where}: field 'driving_command' must be a one-hot (4,), got {command.tolist()}")
    return LogFrame(
        token=str(raw["token"]),
        timestamp_us=int(raw["timestamp"]),
        log_name=str(meta["log_name"]),
        scene_token=str(meta["scene_token"]),
        map_location=str(meta["map_name"]),
        roadblock_ids=tuple(str(r) for r in raw["roadblock_ids"]),
        traffic_lights=tuple((str(int(lc)), bool(red)) for lc, red in raw["traffic_lights"]),
        ego2global=pose_matrix(yaw_quaternion(pose[2]), np.array([pose[0], pose[1], 0.0])),
        ego_pose=pose,
        ego_dynamic_state=np.concatenate(
            [
                _vec(ego["ego_velocity"], 2, where, "ego_status.ego_velocity"),
                _vec(ego["ego_acceleration"], 2, where, "ego_status.ego_acceleration"),
            ]
        ),
        driving_command=command.astype(np.int64),
        lidar2ego=np.full((4, 4), np.nan),  # not stored in synthetic pickles; cameras are not read
        cameras={},
        annotations=Annotations(
            boxes,
            tuple(str(x) for x in a["names"]),
            vel,
            tuple(a["instance_tokens"]),
            tuple(a["track_tokens"]),
        ),
        has_annotations=True,
    )


def read_synthetic_scene(path: str | Path, parent_token: str) -> NavsimScene:
    """One synthetic scene pickle as a stage-2 `NavsimScene` following stage-1 `parent_token`."""
    path = Path(path)
    with path.open("rb") as fh:
        data = pickle.load(fh)
    if not isinstance(data, dict) or "scene_metadata" not in data or "frames" not in data:
        raise ValueError(f"{path}: not a NAVSIM scene pickle (no 'scene_metadata' / 'frames')")
    meta = data["scene_metadata"]
    missing = [k for k in METADATA_KEYS if k not in meta]
    if missing:
        raise ValueError(f"{path}: scene_metadata lacks keys {missing}")
    h = int(meta["num_history_frames"])
    frames = tuple(_frame(f, meta, f"{path} frame {i}") for i, f in enumerate(data["frames"]))
    if len(frames) < h:
        raise ValueError(f"{path}: {len(frames)} frames, fewer than num_history_frames={h}")
    if frames[h - 1].token != meta["initial_token"]:
        raise ValueError(
            f"{path}: frame {h - 1} token {frames[h - 1].token!r} is not initial_token "
            f"{meta['initial_token']!r}"
        )
    return NavsimScene(
        token=str(meta["initial_token"]),
        log_name=str(meta["log_name"]),
        map_location=str(meta["map_name"]),
        frames=frames,
        num_history=h,
        previous_token="",
        sensor_dir=path.parent,
        stage=2,
        parent_token=parent_token,
    )


def load_synthetic_scenes(
    scenes_dir: str | Path, scene_filter: SceneFilter, stage_one: list[NavsimScene]
) -> list[NavsimScene]:
    """The stage-2 scenes `scene_filter` keeps from `scenes_dir/*.pkl`, as NAVSIM's
    `filter_synthetic_scenes` selects them, each paired with the stage-1 scene (from `stage_one`) whose
    final frame is its `corresponding_original_scene`; a kept scene without one is an error."""
    if not scene_filter.include_synthetic_scenes:
        return []
    scenes_dir = Path(scenes_dir)
    if not scenes_dir.is_dir():
        raise FileNotFoundError(f"synthetic scenes folder not found: {scenes_dir}")
    parent_of_final = {s.frames[-1].token: s.token for s in stage_one}
    wanted = set(scene_filter.synthetic_scene_tokens) if scene_filter.synthetic_scene_tokens else None
    out = []
    for path in sorted(scenes_dir.glob("*.pkl")):
        with path.open("rb") as fh:
            meta = pickle.load(fh).get("scene_metadata", {})
        token, original = meta.get("initial_token"), meta.get("corresponding_original_scene")
        if wanted is not None and token not in wanted:
            continue
        if scene_filter.log_names is not None and meta.get("log_name") not in scene_filter.log_names:
            continue
        if wanted is None and original not in parent_of_final:
            continue
        if original not in parent_of_final:
            raise ValueError(
                f"{path}: synthetic scene {token!r} follows original frame {original!r}, "
                "the final frame of no loaded stage-1 scene"
            )
        out.append(read_synthetic_scene(path, parent_of_final[original]))
    return out
