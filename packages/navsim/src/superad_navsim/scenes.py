"""NAVSIM scenes built from a split's logs exactly as `navsim.common.dataloader.filter_scenes` does.

A log's frames are cut into windows `frames[i : i + num_frames]` for i = 0, frame_interval, ...; a
window shorter than `num_frames` is dropped, so is one whose current frame (index `num_history - 1`)
has no roadblock ids when `has_route`; the scene token is the current frame's token.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

from superad_navsim.logs import LogFrame, log_files, read_log
from superad_navsim.scene_filter import SceneFilter

#: Our split names -> the OpenScene log split their NAVSIM scene filter reads (navsim docs/splits.md).
LOG_SPLIT_OF = {
    "navtrain": "trainval",
    "navval": "trainval",
    "navtest": "test",
    "navhard": "navhard_two_stage",
    "navsafe": "test",
    "navmini": "mini",
}


@dataclass(frozen=True)
class NavsimPaths:
    """Where a NAVSIM download lives (NAVSIM's OPENSCENE_DATA_ROOT and NUPLAN_MAPS_ROOT)."""

    data_root: Path
    """Holds `navsim_logs/<split>/*.pkl` and `sensor_blobs/<split>/<log>/CAM_*/*.jpg`."""
    maps_root: Path
    """Holds `<location>/<version>/map.gpkg` (and `nuplan-maps-v1.0.json`)."""

    @classmethod
    def from_root(cls, root: str | Path, maps_root: str | Path | None = None) -> NavsimPaths:
        """`root/navsim_logs`, `root/sensor_blobs` and, unless given, `root/maps`."""
        root = Path(root)
        return cls(root, Path(maps_root) if maps_root is not None else root / "maps")

    def logs_dir(self, log_split: str) -> Path:
        """`navsim_logs/<log_split>`."""
        return self.data_root / "navsim_logs" / log_split

    def sensor_dir(self, log_split: str) -> Path:
        """`sensor_blobs/<log_split>`."""
        return self.data_root / "sensor_blobs" / log_split


@dataclass(frozen=True, eq=False)
class NavsimScene:
    """One NAVSIM scene: `num_history` frames up to now, then `num_future` frames, all of one log."""

    token: str
    """The current frame's token."""
    log_name: str
    """Log name (the pickle's stem)."""
    map_location: str
    """City map name."""
    frames: tuple[LogFrame, ...]
    """`num_history + num_future` frames at 2 Hz."""
    num_history: int
    """History frames including the current one."""
    previous_token: str
    """The log's frame 0.5 s before the current one ('' for the first frame), for EC pairing."""
    sensor_dir: Path
    """`sensor_blobs/<log_split>`, the root of the cameras' `data_path`."""
    stage: int = 1
    """1 for an original scene, 2 for a NAVSIM v2 synthetic (stage-2) scene."""
    parent_token: str = ""
    """Stage 2 only: the stage-1 scene token whose final frame the synthetic scene re-simulates."""

    @property
    def current(self) -> LogFrame:
        """The t = 0 frame."""
        return self.frames[self.num_history - 1]

    @property
    def num_future(self) -> int:
        """Frames after the current one."""
        return len(self.frames) - self.num_history


def scenes_of_log(
    frames: list[LogFrame], scene_filter: SceneFilter, sensor_dir: Path, log_stem: str = ""
) -> list[NavsimScene]:
    """The scenes `scene_filter` keeps from one log's frames."""
    out = []
    n, h = scene_filter.num_frames, scene_filter.num_history_frames
    tokens = set(scene_filter.tokens) if scene_filter.tokens is not None else None
    for start in range(0, len(frames), scene_filter.frame_interval):
        window = frames[start : start + n]
        if len(window) < n:
            continue
        now = window[h - 1]
        if scene_filter.has_route and not now.roadblock_ids:
            continue
        if tokens is not None and now.token not in tokens:
            continue
        index = start + h - 1
        out.append(
            NavsimScene(
                token=now.token,
                log_name=log_stem or now.log_name,
                map_location=now.map_location,
                frames=tuple(window),
                num_history=h,
                previous_token=frames[index - 1].token if index > 0 else "",
                sensor_dir=sensor_dir,
            )
        )
    return out


def load_scenes(paths: NavsimPaths, log_split: str, scene_filter: SceneFilter) -> list[NavsimScene]:
    """Every scene of `navsim_logs/<log_split>` that passes `scene_filter`, logs in name order."""
    out: list[NavsimScene] = []
    logs = log_files(paths.logs_dir(log_split))
    if scene_filter.log_names is not None:
        wanted = set(scene_filter.log_names)
        logs = [p for p in logs if p.stem in wanted]
    for path in logs:
        out.extend(scenes_of_log(read_log(path), scene_filter, paths.sensor_dir(log_split), path.stem))
        if scene_filter.max_scenes is not None and len(out) >= scene_filter.max_scenes:
            return out[: scene_filter.max_scenes]
    return out
