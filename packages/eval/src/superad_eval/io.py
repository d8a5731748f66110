"""File formats: scoring-scene files (what the scenes cache writes) and predictions files.

Both are numpy `.npz` archives read with `allow_pickle=False`, holding a JSON header under the key
`__meta__` (a uint8 array of UTF-8 bytes) with `format` and `version`. Any unreadable, truncated,
wrong-format or wrong-version file raises `ValueError` naming the file.

Scoring-scene file (`format = "superad-eval/scoring-scenes"`, version 2; version 1 files, which predate
the lane graph, still load with `lane_graph = None`): the header lists, per scene,
its scalar and string fields (token, log_name, timestamp_s, stage, parent_token, previous_token,
scenario_type, route ids, object ids / types, traffic-light ids, map ids / layers / parent ids); the
arrays of scene i are stored under `"<i>/<field>"` (ego_state, past_ego_states, past_times_s,
human_trajectory and pdm_reference (poses; absent when None, its mode and settings key then in the
header as pdm_reference_mode / pdm_reference_key), centerline, object_boxes, object_velocities,
object_present, traffic_light_red, map_exterior + map_exterior_offsets (concatenated rings, M + 1 offsets),
map_centerline + map_centerline_offsets (empty span = no centerline), map_speed_limit). Version 2 adds
the lane graph: its ids, roadblock ids, connector flags, successors and predecessors in the header
(`lane_graph`, null when None) and its speed limits under `"<i>/lane_graph_speed_limit"`.

Predictions file (`format = "superad-eval/predictions"`, version 1): `tokens` (N,) unicode scene
tokens and `poses` float64 (N, 8, 3) ego-frame `(x, y, heading)` at t = 0.5 .. 4.0 s.
"""

from __future__ import annotations

import json
import zipfile
from collections.abc import Iterable, Mapping
from pathlib import Path

import numpy as np

from superad_eval.atomic import atomic_write
from superad_eval.types import LaneGraph, MapPolygon, PDMReference, ScoringScene, Trajectory

SCENES_FORMAT = "superad-eval/scoring-scenes"
SCENES_VERSION = 2
#: Scoring-scene versions this reader accepts (1: no lane graph).
SCENES_READABLE_VERSIONS = (1, 2)
PREDICTIONS_FORMAT = "superad-eval/predictions"
PREDICTIONS_VERSION = 1
_META_KEY = "__meta__"


def _encode_meta(meta: dict) -> np.ndarray:
    return np.frombuffer(json.dumps(meta).encode("utf-8"), dtype=np.uint8)


def _write_npz(path: Path, arrays: dict[str, np.ndarray]) -> None:
    """Write atomically so a reader never sees a half-written cache file."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    with atomic_write(path) as fh:
        np.savez(fh, **arrays)


def _read_npz(path: Path, fmt: str, versions: tuple[int, ...]) -> tuple[dict, dict[str, np.ndarray]]:
    """The header and all arrays of a file, or a ValueError naming the file and what is wrong."""
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"{path}: no such file")
    try:
        with np.load(path, allow_pickle=False) as data:
            arrays = {k: data[k] for k in data.files}
    except (zipfile.BadZipFile, OSError, ValueError, EOFError) as exc:
        raise ValueError(f"{path}: not a readable {fmt} file ({exc})") from exc
    if _META_KEY not in arrays:
        raise ValueError(f"{path}: missing the {_META_KEY!r} header; not a {fmt} file")
    try:
        meta = json.loads(arrays.pop(_META_KEY).tobytes().decode("utf-8"))
    except (UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise ValueError(f"{path}: corrupt {_META_KEY!r} header ({exc})") from exc
    if not isinstance(meta, dict) or meta.get("format") != fmt:
        got = meta.get("format") if isinstance(meta, dict) else None
        raise ValueError(f"{path}: format is {got!r}, expected {fmt!r}")
    if meta.get("version") not in versions:
        want = " or ".join(str(v) for v in versions)
        raise ValueError(f"{path}: {fmt} version {meta.get('version')!r} unsupported (expected {want})")
    return meta, arrays


def _concat(parts: list[np.ndarray | None]) -> tuple[np.ndarray, np.ndarray]:
    """Ragged (K_i, 2) arrays (None = empty) as one (sum K, 2) array and (M + 1,) offsets."""
    lengths = [0 if p is None else len(p) for p in parts]
    offsets = np.concatenate([[0], np.cumsum(lengths)]).astype(np.int64)
    flat = [p for p in parts if p is not None and len(p)]
    data = np.concatenate(flat, axis=0) if flat else np.zeros((0, 2))
    return data.astype(np.float64), offsets


def _lane_graph_header(graph: LaneGraph | None) -> dict | None:
    """The JSON part of a lane graph (its speed limits go in an array: JSON has no NaN)."""
    if graph is None:
        return None
    return {
        "lane_ids": list(graph.lane_ids),
        "roadblock_ids": list(graph.roadblock_ids),
        "is_connector": graph.is_connector.tolist(),
        "successors": [list(r) for r in graph.successors],
        "predecessors": [list(r) for r in graph.predecessors],
    }


def save_scoring_scenes(
    path: str | Path, scenes: Iterable[ScoringScene] | Mapping[str, ScoringScene]
) -> None:
    """Write scenes to one scoring-scene file (`.npz`); tokens must be unique within the file."""
    items = list(scenes.values()) if isinstance(scenes, Mapping) else list(scenes)
    arrays: dict[str, np.ndarray] = {}
    headers = []
    seen: set[str] = set()
    for i, s in enumerate(items):
        if not isinstance(s, ScoringScene):
            raise TypeError(f"{path}: scene #{i} is a {type(s).__name__}, not a ScoringScene")
        if s.token in seen:
            raise ValueError(f"{path}: duplicate scene token {s.token!r}")
        seen.add(s.token)
        headers.append(
            {
                "token": s.token,
                "log_name": s.log_name,
                "timestamp_s": s.timestamp_s,
                "stage": s.stage,
                "parent_token": s.parent_token,
                "previous_token": s.previous_token,
                "scenario_type": s.scenario_type,
                "route_lane_ids": list(s.route_lane_ids),
                "tl_route_lane_ids": None if s.tl_route_lane_ids is None else list(s.tl_route_lane_ids),
                "object_ids": list(s.object_ids),
                "object_types": list(s.object_types),
                "traffic_light_lane_ids": list(s.traffic_light_lane_ids),
                "map_ids": [p.id for p in s.map_polygons],
                "map_layers": [p.layer.value for p in s.map_polygons],
                "map_parent_ids": [p.parent_id for p in s.map_polygons],
                "pdm_reference_mode": None if s.pdm_reference is None else s.pdm_reference.mode,
                "pdm_reference_key": None if s.pdm_reference is None else s.pdm_reference.settings_key,
                "lane_graph": _lane_graph_header(s.lane_graph),
            }
        )
        pre = f"{i}/"
        arrays[pre + "ego_state"] = s.ego_state
        arrays[pre + "past_ego_states"] = s.past_ego_states
        arrays[pre + "past_times_s"] = s.past_times_s
        if s.human_trajectory is not None:
            arrays[pre + "human_trajectory"] = s.human_trajectory.poses
        if s.pdm_reference is not None:
            arrays[pre + "pdm_reference"] = s.pdm_reference.poses
        arrays[pre + "centerline"] = s.centerline
        arrays[pre + "object_boxes"] = s.object_boxes
        arrays[pre + "object_velocities"] = s.object_velocities
        arrays[pre + "object_present"] = s.object_present
        arrays[pre + "traffic_light_red"] = s.traffic_light_red
        ext, ext_off = _concat([p.exterior for p in s.map_polygons])
        cl, cl_off = _concat([p.centerline for p in s.map_polygons])
        arrays[pre + "map_exterior"], arrays[pre + "map_exterior_offsets"] = ext, ext_off
        arrays[pre + "map_centerline"], arrays[pre + "map_centerline_offsets"] = cl, cl_off
        arrays[pre + "map_speed_limit"] = np.array([p.speed_limit for p in s.map_polygons], dtype=np.float64)
        if s.lane_graph is not None:
            arrays[pre + "lane_graph_speed_limit"] = s.lane_graph.speed_limits
    meta = {"format": SCENES_FORMAT, "version": SCENES_VERSION, "scenes": headers}
    arrays[_META_KEY] = _encode_meta(meta)
    _write_npz(Path(path), arrays)


def _scene_from_file(path: Path, i: int, h: dict, arrays: dict[str, np.ndarray]) -> ScoringScene:
    pre = f"{i}/"

    def arr(name: str) -> np.ndarray:
        key = pre + name
        if key not in arrays:
            raise ValueError(f"{path}: scene {h.get('token')!r} lacks array {name!r}")
        return arrays[key]

    ext, ext_off = arr("map_exterior"), arr("map_exterior_offsets")
    cl, cl_off = arr("map_centerline"), arr("map_centerline_offsets")
    limits = arr("map_speed_limit")
    n_map = len(h["map_ids"])
    if len(ext_off) != n_map + 1 or len(cl_off) != n_map + 1 or len(limits) != n_map:
        raise ValueError(f"{path}: scene {h['token']!r} map arrays do not match its {n_map} map ids")
    polys = tuple(
        MapPolygon(
            id=h["map_ids"][k],
            layer=h["map_layers"][k],
            exterior=ext[ext_off[k] : ext_off[k + 1]],
            parent_id=h["map_parent_ids"][k],
            centerline=cl[cl_off[k] : cl_off[k + 1]] if cl_off[k + 1] > cl_off[k] else None,
            speed_limit=float(limits[k]),
        )
        for k in range(n_map)
    )
    human_key = pre + "human_trajectory"
    ref = None
    if pre + "pdm_reference" in arrays:
        if not h.get("pdm_reference_key") or not h.get("pdm_reference_mode"):
            raise ValueError(
                f"{path}: scene {h['token']!r} stores a PDM-Closed reference without the mode and settings "
                "that planned it (written before they were recorded); re-run attach_pdm_references"
            )
        try:
            ref = PDMReference(arrays[pre + "pdm_reference"], h["pdm_reference_mode"], h["pdm_reference_key"])
        except (TypeError, ValueError) as exc:
            raise ValueError(f"{path}: scene {h['token']!r}: {exc}") from exc
    tl_route = h["tl_route_lane_ids"]
    graph = None
    if h.get("lane_graph") is not None:
        g = h["lane_graph"]
        try:
            graph = LaneGraph(
                lane_ids=tuple(g["lane_ids"]),
                roadblock_ids=tuple(g["roadblock_ids"]),
                is_connector=np.asarray(g["is_connector"], dtype=bool).reshape(-1),
                successors=tuple(tuple(r) for r in g["successors"]),
                predecessors=tuple(tuple(r) for r in g["predecessors"]),
                speed_limits=arr("lane_graph_speed_limit"),
            )
        except (TypeError, ValueError) as exc:
            raise ValueError(f"{path}: scene {h['token']!r}: {exc}") from exc
    return ScoringScene(
        token=h["token"],
        log_name=h["log_name"],
        timestamp_s=h["timestamp_s"],
        ego_state=arr("ego_state"),
        past_ego_states=arr("past_ego_states"),
        past_times_s=arr("past_times_s"),
        human_trajectory=Trajectory(arrays[human_key]) if human_key in arrays else None,
        map_polygons=polys,
        route_lane_ids=tuple(h["route_lane_ids"]),
        centerline=arr("centerline"),
        object_ids=tuple(h["object_ids"]),
        object_types=tuple(h["object_types"]),
        object_boxes=arr("object_boxes"),
        object_velocities=arr("object_velocities"),
        object_present=arr("object_present"),
        traffic_light_lane_ids=tuple(h["traffic_light_lane_ids"]),
        traffic_light_red=arr("traffic_light_red"),
        tl_route_lane_ids=None if tl_route is None else tuple(tl_route),
        previous_token=h["previous_token"],
        stage=h["stage"],
        parent_token=h["parent_token"],
        scenario_type=h["scenario_type"],
        pdm_reference=ref,
        lane_graph=graph,
    )


def load_scoring_scenes(path: str | Path) -> dict[str, ScoringScene]:
    """All scenes of one scoring-scene file, keyed by token (ValueError naming the file if bad)."""
    path = Path(path)
    meta, arrays = _read_npz(path, SCENES_FORMAT, SCENES_READABLE_VERSIONS)
    out: dict[str, ScoringScene] = {}
    headers = meta.get("scenes")
    if not isinstance(headers, list):
        raise ValueError(f"{path}: header field 'scenes' is missing or not a list")
    for i, h in enumerate(headers):
        try:
            scene = _scene_from_file(path, i, h, arrays)
        except (KeyError, TypeError) as exc:
            raise ValueError(f"{path}: scene #{i} is malformed ({exc!r})") from exc
        except ValueError as exc:
            if str(path) in str(exc):
                raise
            raise ValueError(f"{path}: {exc}") from exc
        if scene.token in out:
            raise ValueError(f"{path}: duplicate scene token {scene.token!r}")
        out[scene.token] = scene
    return out


def scoring_dir(root: str | Path) -> Path:
    """The folder holding scoring-scene files: `root/scoring/` if it exists, else `root` itself."""
    root = Path(root)
    sub = root / "scoring"
    if sub.is_dir():
        return sub
    if root.is_dir():
        return root
    raise FileNotFoundError(f"{root}: scenes folder not found")


def load_scoring_dir(root: str | Path) -> dict[str, ScoringScene]:
    """Every scene of every `*.npz` in `root/scoring/` (or `root`); tokens must be unique across files."""
    folder = scoring_dir(root)
    files = sorted(folder.glob("*.npz"))
    if not files:
        raise FileNotFoundError(f"{folder}: no scoring-scene files (*.npz)")
    out: dict[str, ScoringScene] = {}
    for f in files:
        for token, scene in load_scoring_scenes(f).items():
            if token in out:
                raise ValueError(f"{f}: scene token {token!r} already loaded from another file in {folder}")
            out[token] = scene
    return out


def save_predictions(path: str | Path, predictions: Mapping[str, Trajectory | np.ndarray]) -> None:
    """Write token -> trajectory (8 ego-frame poses) to a predictions file (`.npz`)."""
    tokens = list(predictions)
    for t in tokens:
        if not isinstance(t, str) or not t:
            raise TypeError(f"{path}: prediction key {t!r} is not a non-empty string token")
    poses = np.zeros((len(tokens), 8, 3), dtype=np.float64)
    for i, t in enumerate(tokens):
        traj = predictions[t]
        try:
            traj = traj if isinstance(traj, Trajectory) else Trajectory.from_array(traj)
        except (TypeError, ValueError) as exc:
            raise ValueError(f"{path}: prediction for token {t!r}: {exc}") from exc
        poses[i] = traj.poses
    arrays = {
        _META_KEY: _encode_meta({"format": PREDICTIONS_FORMAT, "version": PREDICTIONS_VERSION}),
        "tokens": np.array(tokens, dtype=np.str_) if tokens else np.zeros((0,), dtype="<U1"),
        "poses": poses,
    }
    _write_npz(Path(path), arrays)


def load_predictions(path: str | Path) -> dict[str, Trajectory]:
    """Token -> validated Trajectory from a predictions file (ValueError naming the file and token)."""
    path = Path(path)
    _, arrays = _read_npz(path, PREDICTIONS_FORMAT, (PREDICTIONS_VERSION,))
    if "tokens" not in arrays or "poses" not in arrays:
        raise ValueError(f"{path}: predictions file needs arrays 'tokens' and 'poses'")
    tokens, poses = arrays["tokens"], arrays["poses"]
    if tokens.ndim != 1 or tokens.dtype.kind != "U":
        raise ValueError(f"{path}: 'tokens' must be a 1-D string array, got {tokens.dtype} {tokens.shape}")
    if poses.ndim != 3 or poses.shape[0] != len(tokens) or poses.shape[2] != 3:
        raise ValueError(f"{path}: 'poses' must have shape ({len(tokens)}, 8, 3), got {poses.shape}")
    out: dict[str, Trajectory] = {}
    for i, t in enumerate(tokens.tolist()):
        if t in out:
            raise ValueError(f"{path}: duplicate token {t!r}")
        try:
            out[t] = Trajectory(poses[i])
        except (TypeError, ValueError) as exc:
            raise ValueError(f"{path}: prediction for token {t!r}: {exc}") from exc
    return out
