"""Write a world of plain arrays to NAVSIM's on-disk formats: log pickles, camera JPEGs, a map GeoPackage.

The inverse of the readers: `write_export` takes scenes described by `ExportScene` (numpy arrays and
strings only, so any simulator can fill it; the app fills it from superad-scenes) and writes

- `navsim_logs/<split>/<log_name>.pkl`: one frame dict per 2 Hz frame with OpenScene's keys and dtypes
  (`logs.REQUIRED_KEYS`, `anns` in each frame's ego frame, `traffic_lights` as (int fid, bool));
- `sensor_blobs/<split>/<log_name>/CAM_*/<frame token>.jpg`: one JPEG per camera and frame;
- `maps/<location>/<version>/map.gpkg` (+ `nuplan-maps-v1.0.json`): every scene's map in one city
  GeoPackage, scene `i` shifted by `i * scene_spacing` metres east of `origin` so worlds never overlap;
- `export_ids.json`: per scene, our map id -> the layer-prefixed id the reader gives back
  (`lane:12`, `lane_connector:40`, ...), and the east/north offset of the scene.

Our world frame is local metres; NAVSIM's global frame is the city's UTM zone, so every global
coordinate is shifted by the scene's offset (`origin + (i * scene_spacing, 0)`), headings unchanged.
The camera rig is written with lidar -> ego the identity, so `sensor2lidar` is the camera -> ego
transform itself.
"""

from __future__ import annotations

import hashlib
import json
import pickle
from dataclasses import dataclass, field
from pathlib import Path

import cv2
import numpy as np
import shapely

from superad_navsim.geometry import normalize_angle, rotate_vectors, yaw_quaternion
from superad_navsim.gpkg_write import write_map_gpkg
from superad_navsim.logs import CAMERA_NAMES
from superad_navsim.nuplan_map import MAP_VERSION
from superad_navsim.utm import UTMZone

#: Area kinds an `ExportArea` may have -> the GeoPackage table it is written to.
AREA_TABLE = {
    "intersection": "intersections",
    "walkway": "walkways",
    "crosswalk": "crosswalks",
    "carpark": "carpark_areas",
}


@dataclass(frozen=True, eq=False)
class ExportLane:
    """A lane or lane connector (local world metres)."""

    id: str
    """Our map id."""
    centerline: np.ndarray
    """float64 (L, 2), L >= 2: baseline path in driving order."""
    outline: np.ndarray
    """float64 (K, 2), K >= 3: lane surface ring."""
    roadblock_id: str
    """The roadblock (lane) or roadblock connector (connector) holding it."""
    is_connector: bool
    """Lane connectors link exactly one predecessor lane to one successor lane (nuPlan's graph)."""
    speed_limit: float
    """m/s (NaN: unknown)."""
    predecessors: tuple[str, ...] = ()
    """Connectors only: the lane it leaves (one id)."""
    successors: tuple[str, ...] = ()
    """Connectors only: the lane it enters (one id)."""
    lane_index: int = 0
    """Lanes: position in the roadblock, 0 = leftmost."""


@dataclass(frozen=True, eq=False)
class ExportRoadblock:
    """A roadblock (lane group) or roadblock connector (local world metres)."""

    id: str
    """Our map id."""
    outline: np.ndarray
    """float64 (K, 2), K >= 3: outline ring."""
    is_connector: bool
    """True for roadblock connectors (written to `lane_group_connectors`)."""
    intersection_id: str = ""
    """Connectors: the intersection area they lie in ('' for none)."""


@dataclass(frozen=True, eq=False)
class ExportArea:
    """An intersection, walkway, crosswalk or carpark polygon (local world metres)."""

    id: str
    """Our map id."""
    kind: str
    """One of `AREA_TABLE`."""
    outline: np.ndarray
    """float64 (K, 2), K >= 3: outline ring."""


@dataclass(frozen=True, eq=False)
class ExportScene:
    """One scene's log (K frames at 2 Hz), map and current-frame cameras, all in local world metres.

    `N` objects, `C` cameras of `H x W` pixels, `T` traffic-light connectors.
    """

    token: str
    """Token of the current frame (the scene token)."""
    log_name: str
    """Log name (the pickle's stem); one log per scene."""
    current_index: int
    """Index of the t = 0 frame (NAVSIM: 3, after 3 history frames)."""
    timestamps_us: np.ndarray
    """int64 (K,): frame times in microseconds, 500000 apart."""
    ego: np.ndarray
    """float64 (K, 7): rear-axle (x, y, heading) in the world, (vx, vy, ax, ay) in the ego frame."""
    driving_command: np.ndarray
    """int64 (K,): 0 left, 1 straight, 2 right, 3 unknown."""
    roadblock_ids: tuple[str, ...]
    """Route roadblocks (and roadblock connectors) in driving order, our map ids (every frame logs them)."""
    object_ids: tuple[str, ...]
    """(N,) persistent track tokens."""
    object_types: tuple[str, ...]
    """(N,) nuPlan object types (vehicle, pedestrian, traffic_cone, barrier, ...)."""
    object_boxes: np.ndarray
    """float64 (K, N, 5): centre (x, y), heading, length, width in the world."""
    object_heights: np.ndarray
    """float64 (N,): box heights (m); boxes stand on the ground (z = height / 2)."""
    object_velocities: np.ndarray
    """float64 (K, N, 2): world-frame velocities (m/s)."""
    object_present: np.ndarray
    """bool (K, N): whether the object is annotated in that frame."""
    traffic_light_ids: tuple[str, ...]
    """(T,) lane-connector ids carrying a light."""
    traffic_light_red: np.ndarray
    """bool (K, T): red per frame."""
    lanes: tuple[ExportLane, ...]
    """Lanes and lane connectors of the world."""
    roadblocks: tuple[ExportRoadblock, ...]
    """Roadblocks and roadblock connectors of the world."""
    areas: tuple[ExportArea, ...]
    """Intersections, walkways, crosswalks, carparks."""
    camera_names: tuple[str, ...]
    """(C,) NAVSIM camera names (`logs.CAMERA_NAMES`)."""
    images: np.ndarray
    """uint8 (K, C, H, W, 3): RGB per frame and camera."""
    intrinsics: np.ndarray
    """float64 (C, 3, 3): pinhole K."""
    cam_to_ego: np.ndarray
    """float64 (C, 4, 4): camera (OpenCV axes) -> ego rear axle."""
    previous_token: str = ""
    """Token of the frame before the current one ('' : derived from `token` like every other frame's)."""
    extra: dict = field(default_factory=dict)
    """Free-form notes stored in export_ids.json (split, index, seed, ...)."""

    def validate(self) -> ExportScene:
        """Check shapes against each other; raise ValueError naming the scene and field."""
        k, n = len(self.timestamps_us), len(self.object_ids)
        owner = f"ExportScene {self.token!r}"
        shapes = {
            "ego": (self.ego.shape, (k, 7)),
            "driving_command": (self.driving_command.shape, (k,)),
            "object_boxes": (self.object_boxes.shape, (k, n, 5)),
            "object_heights": (self.object_heights.shape, (n,)),
            "object_velocities": (self.object_velocities.shape, (k, n, 2)),
            "object_present": (self.object_present.shape, (k, n)),
            "traffic_light_red": (self.traffic_light_red.shape, (k, len(self.traffic_light_ids))),
            "intrinsics": (self.intrinsics.shape, (len(self.camera_names), 3, 3)),
            "cam_to_ego": (self.cam_to_ego.shape, (len(self.camera_names), 4, 4)),
        }
        for name, (got, want) in shapes.items():
            if tuple(got) != want:
                raise ValueError(f"{owner}: field {name!r} has shape {tuple(got)}, expected {want}")
        if self.images.ndim != 5 or self.images.shape[:2] != (k, len(self.camera_names)):
            raise ValueError(
                f"{owner}: field 'images' has shape {self.images.shape}, expected (K, C, H, W, 3)"
            )
        if not 0 <= self.current_index < k:
            raise ValueError(f"{owner}: current_index {self.current_index} outside 0..{k - 1}")
        bad = [c for c in self.camera_names if c not in CAMERA_NAMES]
        if bad:
            raise ValueError(f"{owner}: cameras {bad} are not NAVSIM cameras {list(CAMERA_NAMES)}")
        if self.previous_token and self.current_index == 0:
            raise ValueError(f"{owner}: previous_token set but the current frame is the first one")
        unknown = sorted({a.kind for a in self.areas} - set(AREA_TABLE))
        if unknown:
            raise ValueError(f"{owner}: area kinds {unknown} are not one of {sorted(AREA_TABLE)}")
        return self


@dataclass(frozen=True)
class ExportConfig:
    """Where and how the export is written."""

    split: str = "superad"
    """Log split folder name (`navsim_logs/<split>`, `sensor_blobs/<split>`)."""
    location: str = "us-pa-pittsburgh-hazelwood"
    """City map name the logs' `map_location` names (one of nuPlan's four, so NAVSIM's tools accept it)."""
    map_version: str = "9.17.1937"
    """Map version folder (the released Pittsburgh map's)."""
    zone: UTMZone = field(default_factory=lambda: UTMZone(17, north=True))
    """UTM zone of the city (Pittsburgh: 17N)."""
    origin: tuple[float, float] = (587000.0, 4475000.0)
    """UTM (east, north) of the first scene's local origin."""
    scene_spacing: float = 5000.0
    """East offset (m) between consecutive scenes' worlds (more than any world is wide)."""
    jpeg_quality: int = 100
    """cv2 JPEG quality of the camera files (NAVSIM ships JPEGs; 100 keeps the loss smallest)."""
    store_lonlat: bool = True
    """Store map geometries as EPSG:4326 like the released maps (else in the UTM zone itself)."""


def _token(*parts: object) -> str:
    return hashlib.sha1("/".join(map(str, parts)).encode()).hexdigest()[:16]


class _Fids:
    """Integer fids per nuPlan table (fids are unique per table), remembered per (scene, our id)."""

    def __init__(self) -> None:
        self.next: dict[str, int] = {}
        self.of: dict[tuple[int, str, str], int] = {}

    def new(self, scene: int, table: str, our_id: str) -> int:
        key = (scene, table, our_id)
        if key in self.of:
            raise ValueError(f"export scene {scene}: map id {our_id!r} appears twice in {table}")
        fid = self.next.get(table, 0) + 1
        self.next[table] = fid
        self.of[key] = fid
        return fid

    def get(self, scene: int, table: str, our_id: str, where: str) -> int:
        if (scene, table, our_id) not in self.of:
            raise ValueError(f"{where}: {our_id!r} is not in the scene's {table}")
        return self.of[(scene, table, our_id)]


def _map_rows(i: int, scene: ExportScene, shift: np.ndarray, fids: _Fids, layers: dict) -> dict[str, str]:
    """Append scene `i`'s map rows to `layers`; return our id -> the reader's layer-prefixed id."""

    def poly(ring: np.ndarray) -> shapely.Polygon:
        return shapely.Polygon(np.asarray(ring, dtype=np.float64) + shift)

    def line(pts: np.ndarray) -> shapely.LineString:
        return shapely.LineString(np.asarray(pts, dtype=np.float64) + shift)

    ids: dict[str, str] = {}
    where = f"export scene {scene.token!r}"
    for a in scene.areas:
        fid = fids.new(i, AREA_TABLE[a.kind], a.id)
        layers[AREA_TABLE[a.kind]].append({"fid": fid, "geom": poly(a.outline)})
        ids[a.id] = f"{a.kind}:{fid}"
    for rb in scene.roadblocks:
        table = "lane_group_connectors" if rb.is_connector else "lane_groups_polygons"
        fid = fids.new(i, "roadblock", rb.id)
        ids[rb.id] = f"{'roadblock_connector' if rb.is_connector else 'roadblock'}:{fid}"
        row = {"fid": fid, "geom": poly(rb.outline)}
        if rb.is_connector:
            row["intersection_fid"] = (
                fids.get(i, "intersections", rb.intersection_id, where) if rb.intersection_id else None
            )
        layers[table].append(row)
    lanes = [lane for lane in scene.lanes if not lane.is_connector]
    conns = [lane for lane in scene.lanes if lane.is_connector]
    for lane in lanes + conns:
        # nuPlan numbers lanes and connectors in one fid space (baseline paths point at either).
        fids.new(i, "lane", lane.id)
    for lane in lanes:
        fid = fids.get(i, "lane", lane.id, where)
        ids[lane.id] = f"lane:{fid}"
        layers["lanes_polygons"].append(
            {
                "fid": fid,
                "geom": poly(lane.outline),
                "lane_group_fid": fids.get(i, "roadblock", lane.roadblock_id, where),
                "lane_fid": fid,
                "lane_index": int(lane.lane_index),
                "speed_limit_mps": None if np.isnan(lane.speed_limit) else float(lane.speed_limit),
            }
        )
        layers["baseline_paths"].append({"fid": fid, "geom": line(lane.centerline), "lane_fid": fid})
    rb_of = {rb.id: rb for rb in scene.roadblocks}
    for c in conns:
        if len(c.predecessors) != 1 or len(c.successors) != 1:
            raise ValueError(
                f"{where}: lane connector {c.id!r} has predecessors {list(c.predecessors)} and successors "
                f"{list(c.successors)}; nuPlan's graph needs exactly one lane on each side"
            )
        fid = fids.get(i, "lane", c.id, where)
        ids[c.id] = f"lane_connector:{fid}"
        src = next((lane for lane in lanes if lane.id == c.predecessors[0]), None)
        dst = next((lane for lane in lanes if lane.id == c.successors[0]), None)
        if src is None or dst is None:
            raise ValueError(f"{where}: lane connector {c.id!r} does not join two lanes of the scene")
        block = rb_of.get(c.roadblock_id)
        inter = block.intersection_id if block is not None else ""
        lit = c.id in scene.traffic_light_ids
        layers["lane_connectors"].append(
            {
                "fid": fid,
                "geom": line(c.centerline),
                "exit_lane_fid": fids.get(i, "lane", src.id, where),
                "entry_lane_fid": fids.get(i, "lane", dst.id, where),
                "exit_lane_group_fid": fids.get(i, "roadblock", src.roadblock_id, where),
                "entry_lane_group_fid": fids.get(i, "roadblock", dst.roadblock_id, where),
                "lane_group_connector_fid": fids.get(i, "roadblock", c.roadblock_id, where),
                "intersection_fid": fids.get(i, "intersections", inter, where) if inter else None,
                "traffic_light_stop_line_fids": str(fid) if lit else "",
                "speed_limit_mps": None if np.isnan(c.speed_limit) else float(c.speed_limit),
            }
        )
        layers["gen_lane_connectors_scaled_width_polygons"].append(
            {"fid": fid, "geom": poly(c.outline), "baseline_path_fid": fid, "lane_connector_fid": fid}
        )
        layers["baseline_paths"].append({"fid": fid, "geom": line(c.centerline), "lane_connector_fid": fid})
    # Roadblock connectors: nuPlan stores which roadblocks they join (from / to).
    for row in layers["lane_group_connectors"]:
        if "from_lane_group_fid" in row:
            continue
        members = [c for c in conns if fids.of.get((i, "roadblock", c.roadblock_id)) == row["fid"]]
        if members:
            src = next(lane for lane in lanes if lane.id == members[0].predecessors[0])
            dst = next(lane for lane in lanes if lane.id == members[0].successors[0])
            row["from_lane_group_fid"] = fids.get(i, "roadblock", src.roadblock_id, where)
            row["to_lane_group_fid"] = fids.get(i, "roadblock", dst.roadblock_id, where)
    return ids


def _frame_dicts(
    scene: ExportScene, shift: np.ndarray, ids: dict[str, str], split_dir: Path, cfg: ExportConfig
) -> list[dict]:
    """OpenScene frame dicts of one scene; writes its JPEGs under `split_dir`."""
    tokens = [_token(scene.token, k) for k in range(len(scene.timestamps_us))]
    tokens[scene.current_index] = scene.token
    if scene.previous_token:
        tokens[scene.current_index - 1] = scene.previous_token
    where = f"export scene {scene.token!r}"
    route = []
    for r in scene.roadblock_ids:
        if r not in ids:
            raise ValueError(f"{where}: route roadblock {r!r} is not in the scene's map")
        route.append(ids[r].split(":", 1)[1])
    light_fids = []
    for lc in scene.traffic_light_ids:
        if not ids.get(lc, "").startswith("lane_connector:"):
            raise ValueError(f"{where}: traffic light connector {lc!r} is not a lane connector of the map")
        light_fids.append(int(ids[lc].split(":", 1)[1]))
    cams = {}
    for c, name in enumerate(scene.camera_names):
        T = np.asarray(scene.cam_to_ego[c], dtype=np.float64)
        cams[name] = {
            "sensor2lidar_rotation": T[:3, :3].copy(),
            "sensor2lidar_translation": T[:3, 3].copy(),
            "cam_intrinsic": np.asarray(scene.intrinsics[c], dtype=np.float64),
            "distortion": np.zeros(5),
        }
    frames = []
    for k, token in enumerate(tokens):
        ex, ey, eh = scene.ego[k, :3]
        present = np.flatnonzero(scene.object_present[k])
        boxes, vels = [], []
        for j in present:
            x, y, h, length, width = scene.object_boxes[k, j]
            d = rotate_vectors(np.array([x - ex, y - ey]), -eh)
            boxes.append(
                [
                    d[0],
                    d[1],
                    scene.object_heights[j] / 2.0,
                    length,
                    width,
                    scene.object_heights[j],
                    float(normalize_angle(h - eh)),
                ]
            )
            v = rotate_vectors(np.asarray(scene.object_velocities[k, j], dtype=np.float64), -eh)
            vels.append([v[0], v[1], 0.0])
        frame_cams = {}
        for c, name in enumerate(scene.camera_names):
            rel = f"{scene.log_name}/{name}/{token}.jpg"
            path = split_dir / rel
            path.parent.mkdir(parents=True, exist_ok=True)
            bgr = cv2.cvtColor(np.ascontiguousarray(scene.images[k, c]), cv2.COLOR_RGB2BGR)
            if not cv2.imwrite(str(path), bgr, [cv2.IMWRITE_JPEG_QUALITY, int(cfg.jpeg_quality)]):
                raise OSError(f"could not write {path}")
            frame_cams[name] = {"data_path": rel, **cams[name]}
        command = np.zeros(4, dtype=np.int64)
        command[int(scene.driving_command[k])] = 1
        frames.append(
            {
                "token": token,
                "frame_idx": k,
                "timestamp": int(scene.timestamps_us[k]),
                "log_name": scene.log_name,
                "log_token": _token(scene.log_name),
                "scene_name": f"{scene.log_name}-scene",
                "scene_token": _token(scene.log_name, "scene"),
                "map_location": cfg.location,
                "roadblock_ids": list(route),
                "vehicle_name": "superad",
                "lidar_path": f"{scene.log_name}/MergedPointCloud/{token}.pcd",
                "lidar2ego_translation": np.zeros(3),
                "lidar2ego_rotation": np.array([1.0, 0.0, 0.0, 0.0]),
                "ego2global_translation": np.array([ex + shift[0], ey + shift[1], 0.0]),
                "ego2global_rotation": yaw_quaternion(float(eh)),
                "ego_dynamic_state": [float(v) for v in scene.ego[k, 3:7]],
                "traffic_lights": [
                    (f, bool(scene.traffic_light_red[k, t])) for t, f in enumerate(light_fids)
                ],
                "driving_command": command,
                "cams": frame_cams,
                "sample_prev": tokens[k - 1] if k > 0 else None,
                "sample_next": tokens[k + 1] if k + 1 < len(tokens) else None,
                "anns": {
                    "gt_boxes": np.array(boxes, dtype=np.float64).reshape(-1, 7),
                    "gt_names": np.array([scene.object_types[j] for j in present]),
                    "gt_velocity_3d": np.array(vels, dtype=np.float64).reshape(-1, 3),
                    "instance_tokens": [_token(scene.object_ids[j], k) for j in present],
                    "track_tokens": [scene.object_ids[j] for j in present],
                },
            }
        )
    return frames


def write_export(root: str | Path, scenes: list[ExportScene], config: ExportConfig | None = None) -> Path:
    """Write `scenes` as a NAVSIM download under `root` (see the module docstring); returns `root`."""
    cfg = config or ExportConfig()
    root = Path(root)
    if not scenes:
        raise ValueError("write_export: no scenes to write")
    logs_dir = root / "navsim_logs" / cfg.split
    logs_dir.mkdir(parents=True, exist_ok=True)
    tables = (
        "lanes_polygons",
        "baseline_paths",
        "lane_connectors",
        "gen_lane_connectors_scaled_width_polygons",
        "lane_groups_polygons",
        "lane_group_connectors",
        *AREA_TABLE.values(),
    )
    layers: dict[str, list[dict]] = {t: [] for t in tables}
    fids = _Fids()
    index = {}
    names = set()
    for i, scene in enumerate(scenes):
        scene.validate()
        if scene.log_name in names:
            raise ValueError(f"write_export: two scenes share log name {scene.log_name!r}")
        names.add(scene.log_name)
        shift = np.array(cfg.origin, dtype=np.float64) + np.array([i * cfg.scene_spacing, 0.0])
        ids = _map_rows(i, scene, shift, fids, layers)
        frames = _frame_dicts(scene, shift, ids, root / "sensor_blobs" / cfg.split, cfg)
        with (logs_dir / f"{scene.log_name}.pkl").open("wb") as fh:
            pickle.dump(frames, fh, protocol=pickle.HIGHEST_PROTOCOL)
        index[scene.token] = {"log_name": scene.log_name, "offset": shift.tolist(), "ids": ids, **scene.extra}
    maps = root / "maps"
    write_map_gpkg(
        maps / cfg.location / cfg.map_version / "map.gpkg", layers, cfg.zone, store_lonlat=cfg.store_lonlat
    )
    (maps / f"{MAP_VERSION}.json").write_text(
        json.dumps({cfg.location: {"version": cfg.map_version, "layers": {}}}, indent=2)
    )
    (root / "export_ids.json").write_text(json.dumps({"split": cfg.split, "scenes": index}, indent=2))
    return root
