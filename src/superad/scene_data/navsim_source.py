"""``data.source: navsim``: the splits of a NAVSIM download, read through superad-navsim.

It offers the reader interface of ``scene_data.cache.OpenCache`` (tokens, samples, scoring scenes,
expert trajectories, sizes, a ``path`` for derived files), so the DataModule, the anchors and the
SplitScorer run unchanged. Samples are converted when asked for (JPEG decode, map rasterisation), as
NAVSIM's own loaders build features on the fly; scenes (the frame pickles) and city maps are read once
per process.
"""

from __future__ import annotations

import hashlib
import json
import os
from dataclasses import asdict
from functools import cached_property
from pathlib import Path

import numpy as np

from superad.config import SuperADConfig
from superad.paths import data_dir
from superad_contracts import SceneSample
from superad_eval.types import ScoringScene
from superad_navsim import MapCache, NavsimPaths, NavsimScene, SampleConfig, SceneFilter, load_scenes
from superad_navsim.logs import CAMERA_NAMES
from superad_navsim.sample import expert_trajectory, to_scene_sample
from superad_navsim.scene_filter import read_scene_filter_yaml
from superad_navsim.scenes import LOG_SPLIT_OF
from superad_navsim.scoring import to_scoring_scene


def sample_config_of(cfg: SuperADConfig) -> SampleConfig:
    """The conversion settings that make NAVSIM samples look like the run's generated ones."""
    sc = cfg.scenes
    names = tuple(c.name for c in sc.cameras)
    bad = [n for n in names if n not in CAMERA_NAMES]
    if bad:
        raise ValueError(
            f"scenes.cameras names {bad} are not NAVSIM cameras {list(CAMERA_NAMES)}; with data.source "
            f"navsim every camera of the rig must be one of them"
        )
    return SampleConfig(
        bev=sc.bev,
        cameras=names,
        image_width=sc.image_width,
        image_height=sc.image_height,
        max_agents=sc.max_agents,
        map_elements=sc.map_elements,
        map_points=sc.map_points,
        map_range=sc.map_range,
    )


def navsim_paths(cfg: SuperADConfig) -> NavsimPaths:
    """The download's folders from ``data.navsim_root`` / ``navsim_maps_root`` or NAVSIM's env vars."""
    root = cfg.data.navsim_root or os.environ.get("OPENSCENE_DATA_ROOT")
    if not root:
        raise ValueError("data.source is navsim but neither data.navsim_root nor $OPENSCENE_DATA_ROOT is set")
    maps = cfg.data.navsim_maps_root or os.environ.get("NUPLAN_MAPS_ROOT")
    paths = NavsimPaths.from_root(Path(root).expanduser(), Path(maps).expanduser() if maps else None)
    for folder in (paths.data_root / "navsim_logs", paths.maps_root):
        if not folder.is_dir():
            raise FileNotFoundError(f"data.source navsim: folder {folder} does not exist")
    return paths


def log_split_of(cfg: SuperADConfig, split: str) -> str:
    """The ``navsim_logs/<name>`` folder a split reads."""
    return cfg.data.navsim_log_split or LOG_SPLIT_OF[split]


def scene_filter_of(cfg: SuperADConfig, split: str) -> SceneFilter:
    """``<navsim_filter_dir>/<split>.yaml`` when it exists, else every scene at the configured stride."""
    if cfg.data.navsim_filter_dir:
        path = Path(cfg.data.navsim_filter_dir).expanduser() / f"{split}.yaml"
        if path.is_file():
            return read_scene_filter_yaml(path)
    return SceneFilter(frame_interval=cfg.data.navsim_frame_interval)


class NavsimCache:
    """Read access to a NAVSIM download's splits with ``OpenCache``'s interface."""

    def __init__(self, cfg: SuperADConfig) -> None:
        self.cfg = cfg
        self.paths = navsim_paths(cfg)
        self.sample_config = sample_config_of(cfg)
        self.path = self._derived_dir()
        """Folder for files derived from this download and config (the baselines' score cache)."""
        self._scenes: dict[str, list[NavsimScene]] = {}
        self._scoring: dict[str, dict[str, ScoringScene]] = {}
        self._maps = MapCache(self.paths.maps_root)

    def _derived_dir(self) -> Path:
        d = self.cfg.data
        key = {
            "root": str(self.paths.data_root.resolve()),
            "maps": str(self.paths.maps_root.resolve()),
            "log_split": d.navsim_log_split,
            "filters": d.navsim_filter_dir,
            "interval": d.navsim_frame_interval,
            "sample": json.loads(json.dumps(asdict(self.sample_config))),
        }
        digest = hashlib.sha256(json.dumps(key, sort_keys=True).encode()).hexdigest()[:16]
        base = Path(d.cache_dir).expanduser().resolve() if d.cache_dir else data_dir()
        return base / "navsim" / f"{self.cfg.scenes.profile}-{digest}"

    def scenes(self, split: str) -> list[NavsimScene]:
        """The split's NAVSIM scenes (read once), each with the 8 future frames a sample needs."""
        if split not in self._scenes:
            found = load_scenes(self.paths, log_split_of(self.cfg, split), scene_filter_of(self.cfg, split))
            if not found:
                raise ValueError(
                    f"split {split!r}: no scene of {self.paths.logs_dir(log_split_of(self.cfg, split))} "
                    f"passes its scene filter"
                )
            self._scenes[split] = found
        return self._scenes[split]

    def tokens(self, split: str) -> list[str]:
        """Scene tokens of a split, in log and frame order."""
        return [s.token for s in self.scenes(split)]

    def sample(self, split: str, index: int) -> SceneSample:
        """The ``index``-th sample of a split, converted now."""
        scene = self.scenes(split)[index]
        return to_scene_sample(scene, self._maps.get(scene.map_location), split, self.sample_config)

    def scoring_scenes(self, split: str) -> dict[str, ScoringScene]:
        """token -> ScoringScene of a split (converted once, then kept)."""
        if split not in self._scoring:
            self._scoring[split] = {
                s.token: to_scoring_scene(s, self._maps.get(s.map_location)) for s in self.scenes(split)
            }
        return self._scoring[split]

    def trajectories(self, split: str) -> np.ndarray:
        """float32 (N, 8, 3) expert trajectories of a split, in token order (no images decoded)."""
        return np.stack([expert_trajectory(s) for s in self.scenes(split)]).astype(np.float32)

    @cached_property
    def sizes(self) -> dict[str, int]:
        """Scenes per split the run needs."""
        from superad.scene_data.cache import needed_splits

        return {s: len(self.scenes(s)) for s in needed_splits(self.cfg)}

    def __getstate__(self) -> dict:
        # DataLoader workers re-read scenes and maps in their own process.
        return {"cfg": self.cfg}

    def __setstate__(self, state: dict) -> None:
        self.__init__(state["cfg"])
