"""A NAVSIM scene as our `SceneSample` (docs/contracts.md), everything in the t = 0 ego frame.

| SceneSample field | from |
|---|---|
| `images`, `intrinsics` | the current frame's `cams[name]` JPEGs, resized to the config's size; K scaled |
| `cam_to_ego` | `lidar2ego @ sensor2lidar` (camera with OpenCV axes -> ego rear axle) |
| `bev_semantic` | the nuPlan map and the current frame's `anns` (`targets.bev_semantic`) |
| `agent_boxes`, `_mask`, `_labels` | `anns.gt_boxes` (x, y, heading, length, width): vehicles, pedestrians |
| `map_polylines` / `_labels` / `_mask` | road edges and lane dividers of the map (`targets.map_elements`) |
| `trajectory` | the 8 future frames' ego poses in the current ego frame (NAVSIM's human trajectory) |
| `lane_follow` | M_gt of those 8 poses on the lane graph (`targets.lane_follow`) |
| `ego_status` | `driving_command` (4), `ego_dynamic_state` velocity (2) and acceleration (2), as TransFuser |
"""

from __future__ import annotations

from dataclasses import dataclass, field

import cv2
import numpy as np

from superad_contracts import NUM_POSES, BEVGrid, SceneSample
from superad_navsim.cameras import camera_to_ego, load_image
from superad_navsim.geometry import se2_to_local
from superad_navsim.logs import CAMERA_NAMES, LogFrame
from superad_navsim.nuplan_map import NuPlanMap
from superad_navsim.scenes import NavsimScene
from superad_navsim.targets import agent_targets, bev_semantic, lane_follow, map_elements


@dataclass(frozen=True)
class SampleConfig:
    """What a converted sample looks like: the model's camera rig, image size, BEV grid and map sizes."""

    bev: BEVGrid = field(default_factory=BEVGrid)
    """BEV grid of `bev_semantic` (and the region agents must lie in)."""
    cameras: tuple[str, ...] = ("CAM_L0", "CAM_F0", "CAM_R0")
    """NAVSIM cameras stacked into `images`, in this order (our front rig: left to right)."""
    image_width: int = 128
    """W_img: every camera is resized to this width (intrinsics scaled to match)."""
    image_height: int = 64
    """H_img: every camera is resized to this height (intrinsics scaled to match)."""
    max_agents: int = 30
    """Rows of `agent_boxes`."""
    map_elements: int = 40
    """E: rows of `map_polylines`."""
    map_points: int = 20
    """P: points per map polyline."""
    map_range: float = 50.0
    """Half-size (m) of the ego-centred square the vector map is clipped to."""
    centerline_width: float = 0.5
    """Width (m) of the drawn centerline class (TransFuser: 2 px at 0.25 m)."""
    lane_follow_tolerance: float = 0.5
    """Lateral offset (m) from a lane's baseline path under which a pose follows that lane (M_gt); wider
    than the simulator's 0.3 m because human drivers wander about the centre of real lanes."""
    lane_follow_heading_deg: float = 30.0
    """Heading error (degrees) to the baseline above which a pose does not follow that lane."""

    def __post_init__(self) -> None:
        bad = [c for c in self.cameras if c not in CAMERA_NAMES]
        if not self.cameras or bad:
            raise ValueError(f"SampleConfig.cameras {list(self.cameras)}: each must be one of {CAMERA_NAMES}")
        if self.image_width < 8 or self.image_height < 8:
            raise ValueError(f"SampleConfig image size {self.image_width}x{self.image_height} is below 8x8")
        if self.max_agents < 1 or self.map_elements < 1 or self.map_points < 2:
            raise ValueError("SampleConfig needs max_agents >= 1, map_elements >= 1, map_points >= 2")
        if not (self.map_range > 0 and self.lane_follow_tolerance > 0 and self.lane_follow_heading_deg > 0):
            raise ValueError(
                "SampleConfig.map_range, lane_follow_tolerance and lane_follow_heading_deg must be > 0"
            )


def resized_intrinsics(K: np.ndarray, source: tuple[int, int], target: tuple[int, int]) -> np.ndarray:
    """Pinhole K after resizing an image from `source` to `target` (width, height).

    With pixel centres at integer + 0.5 (cv2.resize's convention), u' + 0.5 = s (u + 0.5), so focal
    lengths scale by s and the principal point by s with a (s - 1) / 2 shift.
    """
    sx, sy = target[0] / source[0], target[1] / source[1]
    S = np.array([[sx, 0.0, 0.5 * (sx - 1.0)], [0.0, sy, 0.5 * (sy - 1.0)], [0.0, 0.0, 1.0]])
    return S @ np.asarray(K, dtype=np.float64)


def prepare_camera(rgb: np.ndarray, K: np.ndarray, size: tuple[int, int]) -> tuple[np.ndarray, np.ndarray]:
    """One camera resized to `size` (width, height): (uint8 `(H, W, 3)` RGB, float64 K scaled to it).

    Shared by the log conversion and the NAVSIM agent adapter, so both feed the model identical inputs.
    """
    source = (rgb.shape[1], rgb.shape[0])
    if source == tuple(size):
        return rgb, np.asarray(K, dtype=np.float64)
    interp = cv2.INTER_AREA if size[0] < source[0] else cv2.INTER_LINEAR
    return cv2.resize(rgb, tuple(size), interpolation=interp), resized_intrinsics(K, source, size)


def camera_inputs(
    scene: NavsimScene, frame: LogFrame, config: SampleConfig
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(images uint8 `(N, H, W, 3)`, intrinsics float32 `(N, 3, 3)`, cam_to_ego float32 `(N, 4, 4)`)."""
    size = (config.image_width, config.image_height)
    images, Ks, extr = [], [], []
    for name in config.cameras:
        if name not in frame.cameras:
            raise ValueError(
                f"scene {scene.token}: frame {frame.token} of log {scene.log_name} has no camera {name} "
                f"(it has {sorted(frame.cameras)})"
            )
        cam = frame.cameras[name]
        image, K = prepare_camera(load_image(scene.sensor_dir, cam), cam.intrinsics, size)
        images.append(image)
        Ks.append(K)
        extr.append(camera_to_ego(frame, cam))
    return np.stack(images), np.stack(Ks).astype(np.float32), np.stack(extr).astype(np.float32)


def ego_boxes(frame: LogFrame) -> np.ndarray:
    """float64 `(N, 5)` (x, y, heading, length, width) of the frame's boxes in its ego frame."""
    b = frame.annotations.boxes
    return np.column_stack([b[:, 0], b[:, 1], b[:, 6], b[:, 3], b[:, 4]]) if len(b) else np.zeros((0, 5))


def expert_trajectory(scene: NavsimScene) -> np.ndarray:
    """float32 `(8, 3)`: the 8 future frames' rear-axle poses in the current ego frame."""
    if scene.num_future < NUM_POSES:
        raise ValueError(f"scene {scene.token}: {scene.num_future} future frames, a sample needs {NUM_POSES}")
    h = scene.num_history
    future = np.stack([f.ego_pose for f in scene.frames[h : h + NUM_POSES]])
    return se2_to_local(future, scene.current.ego_pose).astype(np.float32)


def to_scene_sample(
    scene: NavsimScene,
    nmap: NuPlanMap,
    split: str,
    config: SampleConfig | None = None,
    metadata: dict | None = None,
) -> SceneSample:
    """The SceneSample of a NAVSIM scene (it needs 8 future frames: test splits ship them too)."""
    if scene.stage != 1:
        raise ValueError(
            f"scene {scene.token}: stage-2 synthetic scenes have no cameras read here (ScoringScene only)"
        )
    cfg = config or SampleConfig()
    trajectory = expert_trajectory(scene)
    now = scene.current
    pose = now.ego_pose
    images, intrinsics, cam_to_ego = camera_inputs(scene, now, cfg)
    boxes = ego_boxes(now)
    names = now.annotations.names
    future = np.stack([f.ego_pose for f in scene.frames[scene.num_history : scene.num_history + NUM_POSES]])
    a_boxes, a_mask, a_labels = agent_targets(boxes, names, cfg.bev, cfg.max_agents)
    lines, m_labels, m_mask = map_elements(nmap, pose, cfg.map_range, cfg.map_elements, cfg.map_points)
    status = np.concatenate([now.driving_command, now.ego_dynamic_state]).astype(np.float32)
    meta = {
        "log_name": scene.log_name,
        "map_location": scene.map_location,
        "timestamp": now.timestamp_us * 1e-6,
        "previous_token": scene.previous_token,
        "stage": scene.stage,
        "parent_token": scene.parent_token,
        "scene_token": now.scene_token,
        "cameras": list(cfg.cameras),
        "has_annotations": now.has_annotations,
        **(metadata or {}),
    }
    return SceneSample(
        token=scene.token,
        split=split,
        images=images,
        intrinsics=intrinsics,
        cam_to_ego=cam_to_ego,
        bev_semantic=bev_semantic(nmap, pose, cfg.bev, boxes, names, cfg.centerline_width),
        # Real logs carry no visibility label: NaN says unknown (SceneSample.bev_visibility).
        bev_visibility=np.full(cfg.bev.shape, np.nan, np.float32),
        agent_boxes=a_boxes,
        agent_mask=a_mask,
        agent_labels=a_labels,
        map_polylines=lines,
        map_labels=m_labels,
        map_mask=m_mask,
        trajectory=trajectory,
        lane_follow=lane_follow(
            nmap, future, cfg.lane_follow_tolerance, np.radians(cfg.lane_follow_heading_deg)
        ),
        ego_status=status,
        metadata=meta,
    ).validate(cfg.max_agents)
