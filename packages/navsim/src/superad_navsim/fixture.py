"""A tiny NAVSIM download written in the real on-disk formats: one log pickle, JPEGs, a city GeoPackage.

The map (local metres, then rotated by `rotation_deg` about the origin and shifted to a Pittsburgh UTM
point, so no test passes by accident with heading 0):

- roadblock 10 (x -100..60) and roadblock 30 (x 80..240), eastbound, two lanes each: right lane
  11 / 31 centred on y = 0 (lane_index 1), left lane 12 / 32 on y = 4 (lane_index 0), 4 m wide;
- intersection 1 (x 60..80) with roadblock connector 20 holding lane connectors 21 (11 -> 31, with a
  traffic light, red in every frame) and 22 (12 -> 32, green);
- westbound roadblock 40 (lane 41 on y = 8), walkways at y 10..13 and y -5..-2, a crosswalk at
  x 50..58, a carpark at x 0..20, y -20..-5.

The ego drives lane 11 at 10 m/s from x = -90 (rear axle, heading along +x); a car keeps pace in lane
12 15 m ahead, a car comes the other way in lane 41, a pedestrian walks the north walkway, a traffic
cone stands on the south one.
"""

from __future__ import annotations

import hashlib
import json
import pickle
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np
import shapely

from superad_navsim.geometry import rotate_vectors, yaw_quaternion
from superad_navsim.gpkg_write import write_map_gpkg
from superad_navsim.logs import CAMERA_NAMES
from superad_navsim.utm import UTMZone

FIXTURE_LOCATION = "us-pa-pittsburgh-hazelwood"
FIXTURE_MAP_VERSION = "9.17.1937"
FIXTURE_ZONE = UTMZone(17, north=True)
#: UTM origin of the fixture's local frame (a point in Pittsburgh, zone 17N).
FIXTURE_ORIGIN = np.array([587000.0, 4475000.0])
FIXTURE_LOG = "2021.06.07.12.54.00_veh-35_01843_02314"
FIXTURE_SPLIT = "mini"
#: Speed limit of every fixture lane (m/s): the ego drives at it, so PDM-Closed cannot out-progress it.
FIXTURE_SPEED_LIMIT = 10.0
#: Camera yaw in the ego frame (degrees, counter-clockwise), per camera.
CAMERA_YAW_DEG = {
    "CAM_F0": 0,
    "CAM_L0": 55,
    "CAM_L1": 110,
    "CAM_L2": 150,
    "CAM_R0": -55,
    "CAM_R1": -110,
    "CAM_R2": -150,
    "CAM_B0": 180,
}
#: Camera (x right, y down, z forward) axes expressed in a forward-looking ego frame: columns are the
#: camera's x, y, z axes = ego -y, -z, +x.
CAMERA_AXES = np.array([[0.0, 0.0, 1.0], [-1.0, 0.0, 0.0], [0.0, -1.0, 0.0]])
#: lidar -> ego of the fixture: 1.5 m ahead of the rear axle, 1.8 m up, rotated 90 degrees about z so
#: composing sensor2lidar with lidar2ego is exercised.
LIDAR_TO_EGO_TRANSLATION = np.array([1.5, 0.0, 1.8])
LIDAR_TO_EGO_YAW = np.pi / 2


@dataclass(frozen=True)
class FixtureConfig:
    """Knobs of the written fixture."""

    num_frames: int = 20
    """Frames in the log (2 Hz); 14 make one NAVSIM scene."""
    rotation_deg: float = 30.0
    """Rotation of the whole local world about the origin (heading of the roads)."""
    image_size: tuple[int, int] = (160, 90)
    """(width, height) of the JPEGs (real NAVSIM cameras are 1920 x 1080)."""
    ego_speed: float = 10.0
    """Ego speed along lane 11 (m/s)."""
    store_lonlat: bool = True
    """Store map geometries as EPSG:4326 like the released maps (else in the UTM zone)."""


def _token(*parts: object) -> str:
    return hashlib.sha1("/".join(map(str, parts)).encode()).hexdigest()[:16]


class _World:
    """Local -> UTM placement of the fixture."""

    def __init__(self, rotation_deg: float) -> None:
        self.theta = np.radians(rotation_deg)

    def xy(self, pts: np.ndarray) -> np.ndarray:
        return rotate_vectors(np.asarray(pts, dtype=np.float64), self.theta) + FIXTURE_ORIGIN

    def geom(self, g: shapely.Geometry) -> shapely.Geometry:
        return shapely.transform(g, self.xy)

    def pose(self, x: float, y: float, heading: float) -> np.ndarray:
        p = self.xy(np.array([x, y]))
        return np.array([p[0], p[1], heading + self.theta])


def _box(x0: float, x1: float, y0: float, y1: float) -> shapely.Polygon:
    return shapely.Polygon([(x0, y0), (x1, y0), (x1, y1), (x0, y1)])


def _line(x0: float, x1: float, y: float) -> shapely.LineString:
    return shapely.LineString([(x, y) for x in np.linspace(x0, x1, int(abs(x1 - x0) // 5) + 2)])


def fixture_map_layers(world: _World) -> dict[str, list[dict]]:
    """The fixture's map rows (geometries in UTM metres)."""
    g = world.geom
    lanes, baselines, boundaries = [], [], []
    bfid = iter(range(1, 1000))

    def boundary(x0: float, x1: float, y: float) -> int:
        fid = next(bfid)
        boundaries.append({"fid": fid, "geom": g(_line(x0, x1, y)), "boundary_type_fid": 2})
        return fid

    for rb, (x0, x1) in ((10, (-100.0, 60.0)), (30, (80.0, 240.0))):
        mid, top, low = boundary(x0, x1, 2.0), boundary(x0, x1, 6.0), boundary(x0, x1, -2.0)
        for fid, yc, index, left, right in ((rb + 1, 0.0, 1, mid, low), (rb + 2, 4.0, 0, top, mid)):
            lanes.append(
                {
                    "fid": fid,
                    "geom": g(_box(x0, x1, yc - 2, yc + 2)),
                    "lane_group_fid": rb,
                    "lane_fid": fid,
                    "lane_index": index,
                    "speed_limit_mps": FIXTURE_SPEED_LIMIT,
                    "left_boundary_fid": left,
                    "right_boundary_fid": right,
                }
            )
            baselines.append({"fid": 100 + fid, "geom": g(_line(x0, x1, yc)), "lane_fid": fid})
    west = boundary(60.0, -100.0, 10.0)
    lanes.append(
        {
            "fid": 41,
            "geom": g(_box(-100, 60, 6, 10)),
            "lane_group_fid": 40,
            "lane_fid": 41,
            "lane_index": 0,
            "speed_limit_mps": FIXTURE_SPEED_LIMIT,
            "left_boundary_fid": west,
            "right_boundary_fid": 2,
        }
    )
    baselines.append({"fid": 141, "geom": g(_line(60.0, -100.0, 8.0)), "lane_fid": 41})
    connectors, conn_polys = [], []
    for fid, src, dst, yc, light in ((21, 11, 31, 0.0, "1"), (22, 12, 32, 4.0, "")):
        connectors.append(
            {
                "fid": fid,
                "geom": g(_line(60.0, 80.0, yc)),
                "exit_lane_fid": src,
                "entry_lane_fid": dst,
                "exit_lane_group_fid": 10,
                "entry_lane_group_fid": 30,
                "lane_group_connector_fid": 20,
                "intersection_fid": 1,
                "turn_type_fid": 0,
                "traffic_light_stop_line_fids": light,
                "speed_limit_mps": FIXTURE_SPEED_LIMIT,
            }
        )
        conn_polys.append(
            {
                "fid": 200 + fid,
                "geom": g(_box(60, 80, yc - 2, yc + 2)),
                "baseline_path_fid": 100 + fid,
                "lane_connector_fid": fid,
            }
        )
        baselines.append({"fid": 100 + fid, "geom": g(_line(60.0, 80.0, yc)), "lane_connector_fid": fid})
    return {
        "lanes_polygons": lanes,
        "baseline_paths": baselines,
        "boundaries": boundaries,
        "lane_connectors": connectors,
        "gen_lane_connectors_scaled_width_polygons": conn_polys,
        "lane_groups_polygons": [
            {"fid": 10, "geom": g(_box(-100, 60, -2, 6))},
            {"fid": 30, "geom": g(_box(80, 240, -2, 6))},
            {"fid": 40, "geom": g(_box(-100, 60, 6, 10))},
        ],
        "lane_group_connectors": [
            {
                "fid": 20,
                "geom": g(_box(60, 80, -2, 6)),
                "intersection_fid": 1,
                "from_lane_group_fid": 10,
                "to_lane_group_fid": 30,
            },
        ],
        "intersections": [{"fid": 1, "geom": g(_box(60, 80, -12, 16)), "intersection_type_fid": 1}],
        "stop_polygons": [
            {
                "fid": 1,
                "geom": g(_box(58, 60, -2, 2)),
                "stop_polygon_type_fid": 2,
                "lane_connector_fids": "21",
            }
        ],
        "crosswalks": [{"fid": 1, "geom": g(_box(50, 58, -2, 10)), "lane_fids": "11,12,41"}],
        "walkways": [
            {"fid": 1, "geom": g(_box(-100, 60, 10, 13))},
            {"fid": 2, "geom": g(_box(-100, 60, -5, -2))},
        ],
        "carpark_areas": [{"fid": 1, "geom": g(_box(0, 20, -20, -5)), "heading": 0.0}],
    }


def _camera(name: str, size: tuple[int, int]) -> dict:
    """sensor2lidar and intrinsics of one fixture camera (camera 0.5 m in front of the lidar)."""
    yaw = np.radians(CAMERA_YAW_DEG[name])
    c, s = np.cos(yaw), np.sin(yaw)
    cam_to_ego_rot = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]]) @ CAMERA_AXES
    cl, sl = np.cos(LIDAR_TO_EGO_YAW), np.sin(LIDAR_TO_EGO_YAW)
    lidar_rot = np.array([[cl, -sl, 0.0], [sl, cl, 0.0], [0.0, 0.0, 1.0]])
    cam_pos_ego = LIDAR_TO_EGO_TRANSLATION + np.array([0.5 * c, 0.5 * s, 0.0])
    w, h = size
    return {
        "sensor2lidar_rotation": lidar_rot.T @ cam_to_ego_rot,
        "sensor2lidar_translation": lidar_rot.T @ (cam_pos_ego - LIDAR_TO_EGO_TRANSLATION),
        "cam_intrinsic": np.array([[w * 0.6, 0.0, w / 2.0], [0.0, w * 0.6, h / 2.0], [0.0, 0.0, 1.0]]),
        "distortion": np.zeros(5),
    }


def _image(k: int, cam_index: int, size: tuple[int, int]) -> np.ndarray:
    w, h = size
    u = np.linspace(0, 255, w, dtype=np.float64)[None, :, None]
    v = np.linspace(0, 255, h, dtype=np.float64)[:, None, None]
    base = np.array([40 + 25 * cam_index, 120, 200 - 10 * k], dtype=np.float64)[None, None, :]
    rgb = (0.5 * base + 0.25 * u + 0.25 * v).clip(0, 255).astype(np.uint8)
    return np.broadcast_to(rgb, (h, w, 3)).copy()


def _objects(t: float) -> list[tuple[str, str, np.ndarray, np.ndarray, float, float, float]]:
    """(track, type, local (x, y, heading), local velocity, length, width, height) at time t."""
    ego_x = -90.0 + 10.0 * t
    return [
        (
            "veh_lead_left",
            "vehicle",
            np.array([ego_x + 15.0 + 1.4, 4.0, 0.0]),
            np.array([10.0, 0.0]),
            4.8,
            2.0,
            1.6,
        ),
        (
            "veh_oncoming",
            "vehicle",
            np.array([20.0 - 8.0 * t, 8.0, np.pi]),
            np.array([-8.0, 0.0]),
            4.5,
            1.9,
            1.5,
        ),
        (
            "ped_walker",
            "pedestrian",
            np.array([-60.0 + 1.4 * t, 11.5, 0.0]),
            np.array([1.4, 0.0]),
            0.6,
            0.6,
            1.8,
        ),
        ("cone_1", "traffic_cone", np.array([-30.0, -3.5, 0.3]), np.zeros(2), 0.4, 0.4, 0.7),
        ("veh_parked", "vehicle", np.array([10.0, -12.0, np.pi / 2]), np.zeros(2), 4.6, 1.9, 1.5),
    ]


def write_fixture(root: str | Path, config: FixtureConfig | None = None) -> Path:
    """Write the fixture under `root` (navsim_logs/mini, sensor_blobs/mini, maps); returns `root`."""
    cfg = config or FixtureConfig()
    root = Path(root)
    world = _World(cfg.rotation_deg)
    maps = root / "maps"
    write_map_gpkg(
        maps / FIXTURE_LOCATION / FIXTURE_MAP_VERSION / "map.gpkg",
        fixture_map_layers(world),
        FIXTURE_ZONE,
        store_lonlat=cfg.store_lonlat,
    )
    (maps / "nuplan-maps-v1.0.json").write_text(
        json.dumps({FIXTURE_LOCATION: {"version": FIXTURE_MAP_VERSION, "layers": {}}}, indent=2)
    )
    sensor = root / "sensor_blobs" / FIXTURE_SPLIT
    cams = {name: _camera(name, cfg.image_size) for name in CAMERA_NAMES}
    frames = []
    t0_us = 1623070440_000000
    for k in range(cfg.num_frames):
        t = 0.5 * k
        token = _token(FIXTURE_LOG, k)
        ego = world.pose(-90.0 + cfg.ego_speed * t, 0.0, 0.0)
        boxes, names, vels, inst, tracks = [], [], [], [], []
        for track, kind, local, vel, length, width, height in _objects(t):
            p = world.pose(*local)
            d = rotate_vectors(p[:2] - ego[:2], -ego[2])
            v_ego = rotate_vectors(rotate_vectors(vel, world.theta), -ego[2])
            boxes.append([d[0], d[1], height / 2.0, length, width, height, p[2] - ego[2]])
            names.append(kind)
            vels.append([v_ego[0], v_ego[1], 0.0])
            inst.append(_token(track, k))
            tracks.append(_token(track))
        frame_cams = {}
        for i, name in enumerate(CAMERA_NAMES):
            rel = f"{FIXTURE_LOG}/{name}/{token}.jpg"
            path = sensor / rel
            path.parent.mkdir(parents=True, exist_ok=True)
            ok = cv2.imwrite(
                str(path),
                cv2.cvtColor(_image(k, i, cfg.image_size), cv2.COLOR_RGB2BGR),
                [cv2.IMWRITE_JPEG_QUALITY, 95],
            )
            if not ok:
                raise OSError(f"could not write {path}")
            frame_cams[name] = {"data_path": rel, **cams[name]}
        frames.append(
            {
                "token": token,
                "frame_idx": k,
                "timestamp": t0_us + 500_000 * k,
                "log_name": FIXTURE_LOG,
                "log_token": _token(FIXTURE_LOG),
                "scene_name": f"log-0001-scene-{FIXTURE_LOG[-5:]}",
                "scene_token": _token(FIXTURE_LOG, "scene"),
                "map_location": FIXTURE_LOCATION,
                "roadblock_ids": ["10", "20", "30"],
                "vehicle_name": "veh-35",
                "lidar_path": f"{FIXTURE_LOG}/MergedPointCloud/{token}.pcd",
                "lidar2ego_translation": LIDAR_TO_EGO_TRANSLATION.copy(),
                "lidar2ego_rotation": yaw_quaternion(LIDAR_TO_EGO_YAW),
                "ego2global_translation": np.array([ego[0], ego[1], 0.0]),
                "ego2global_rotation": yaw_quaternion(ego[2]),
                "ego_dynamic_state": [cfg.ego_speed, 0.0, 0.0, 0.0],
                "traffic_lights": [(21, True), (22, False)],
                "driving_command": np.array([0, 1, 0, 0]),
                "cams": frame_cams,
                "sample_prev": None,
                "sample_next": None,
                "anns": {
                    "gt_boxes": np.array(boxes, dtype=np.float64).reshape(-1, 7),
                    "gt_names": np.array(names),
                    "gt_velocity_3d": np.array(vels, dtype=np.float64).reshape(-1, 3),
                    "instance_tokens": inst,
                    "track_tokens": tracks,
                },
            }
        )
    for i in range(len(frames)):
        frames[i]["sample_prev"] = frames[i - 1]["token"] if i > 0 else None
        frames[i]["sample_next"] = frames[i + 1]["token"] if i + 1 < len(frames) else None
    logs = root / "navsim_logs" / FIXTURE_SPLIT
    logs.mkdir(parents=True, exist_ok=True)
    with (logs / f"{FIXTURE_LOG}.pkl").open("wb") as fh:
        pickle.dump(frames, fh, protocol=pickle.HIGHEST_PROTOCOL)
    if cfg.num_frames >= 20:
        write_synthetic_scenes(root, world, cfg, t0_us)
    return root


#: Lateral offsets (m, local y) of the fixture's stage-2 scenes from the stage-1 final pose.
SYNTHETIC_OFFSETS = (0.0, 0.5)
#: Where write_fixture puts them (NAVSIM's synthetic_scenes_path).
SYNTHETIC_DIR = "synthetic_scenes"


def write_synthetic_scenes(root: Path, world: _World, cfg: FixtureConfig, t0_us: int) -> None:
    """Stage-2 pickles following the navhard (4 + 8 frames) stage-1 scene of frames 0..11: each starts
    at frame 11's time, offset sideways by SYNTHETIC_OFFSETS, and drives on along lane 11 (no objects)."""
    out = root / SYNTHETIC_DIR / FIXTURE_SPLIT
    out.mkdir(parents=True, exist_ok=True)
    for j, dy in enumerate(SYNTHETIC_OFFSETS):
        frames = []
        for i in range(12):
            k = 8 + i  # the original frame at the same time
            ego = world.pose(-90.0 + cfg.ego_speed * 0.5 * k, dy, 0.0)
            frames.append(
                {
                    "token": _token("synthetic", j, i),
                    "timestamp": t0_us + 500_000 * k,
                    "roadblock_ids": ["10", "20", "30"],
                    "traffic_lights": [(21, True), (22, False)],
                    "annotations": {
                        "boxes": np.zeros((0, 7), dtype=np.float32),
                        "names": [],
                        "velocity_3d": np.zeros((0, 3), dtype=np.float32),
                        "instance_tokens": [],
                        "track_tokens": [],
                    },
                    "ego_status": {
                        "ego_pose": ego.astype(np.float64),
                        "ego_velocity": np.array([cfg.ego_speed, 0.0], dtype=np.float32),
                        "ego_acceleration": np.zeros(2, dtype=np.float32),
                        "driving_command": np.array([0, 1, 0, 0]),
                        "in_global_frame": True,
                    },
                    "lidar_path": None,
                    "camera_dict": {},
                }
            )
        scene = {
            "scene_metadata": {
                "log_name": FIXTURE_LOG,
                "scene_token": frames[3]["token"],
                "map_name": FIXTURE_LOCATION,
                "initial_token": frames[3]["token"],
                "num_history_frames": 4,
                "num_future_frames": 8,
                "corresponding_original_scene": _token(FIXTURE_LOG, 11),
                "corresponding_original_initial_token": _token(FIXTURE_LOG, 11),
            },
            "frames": frames,
            "extended_traffic_light_data": None,
            "extended_detections_tracks": None,
        }
        with (out / f"{frames[3]['token']}.pkl").open("wb") as fh:
            pickle.dump(scene, fh, protocol=pickle.HIGHEST_PROTOCOL)


def fixture_local_pose(
    global_pose: np.ndarray, rotation_deg: float = FixtureConfig.rotation_deg
) -> np.ndarray:
    """A global fixture pose (x, y, heading) back in the fixture's local frame (for tests)."""
    theta = np.radians(rotation_deg)
    xy = rotate_vectors(np.asarray(global_pose[:2]) - FIXTURE_ORIGIN, -theta)
    return np.array([xy[0], xy[1], global_pose[2] - theta])
