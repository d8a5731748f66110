"""Where a config's scene caches live, building them when missing, and one reader over all splits.

Layout: ``<data>/scenes/<profile>-<scene config hash>-seed<scene_seed>/n<num>/<split>/`` (the folder
``superad_scenes.build_cache`` writes), one per split and size, so configs differing only in a split's
size never collide. Generation is a pure function of (split, index, seed, scene config), so a rebuilt
cache is byte-identical.

Sweep workers share caches: a builder holds an exclusive ``fcntl`` lock on ``<split folder>.lock`` while
it builds, and a second worker blocks on the lock, then finds the finished manifest and reads it.
"""

from __future__ import annotations

import fcntl
from collections import OrderedDict
from collections.abc import Callable
from functools import cached_property
from pathlib import Path

import numpy as np

from superad.config import SuperADConfig
from superad.paths import data_dir
from superad_contracts import SceneSample
from superad_eval.types import ScoringScene
from superad_scenes.cache import MANIFEST, SceneCache, build_cache


def cache_root(cfg: SuperADConfig) -> Path:
    """The folder of this config's scene world: ``<data>/scenes/<profile>-<hash>-seed<scene_seed>``."""
    base = Path(cfg.data.cache_dir).expanduser().resolve() if cfg.data.cache_dir else data_dir()
    scenes = cfg.scenes
    return base / "scenes" / f"{scenes.profile}-{scenes.config_hash()}-seed{cfg.data.scene_seed}"


def split_size(cfg: SuperADConfig, split: str) -> int:
    """Scenes asked for ``split`` (navhard is rounded up to whole two-stage groups by the builder)."""
    return int(getattr(cfg.data.splits, split))


def split_dir(cfg: SuperADConfig, split: str) -> Path:
    """The cache folder of one split at the config's size."""
    return cache_root(cfg) / f"n{split_size(cfg, split)}" / split


def needed_splits(cfg: SuperADConfig) -> list[str]:
    """navtrain, the validation split and every eval split, in that order, without repeats."""
    return list(dict.fromkeys(["navtrain", cfg.eval.val_split, *cfg.eval.splits]))


def ensure_split(cfg: SuperADConfig, split: str, *, progress: bool = True) -> Path:
    """Build one split's cache unless its manifest exists; safe to call from concurrent processes."""
    out = split_dir(cfg, split)
    if (out / MANIFEST).is_file():
        return out
    if split_size(cfg, split) < 1:
        raise ValueError(f"data.splits.{split} is 0 but the run needs split {split!r}")
    out.parent.mkdir(parents=True, exist_ok=True)
    with open(out.parent / f"{split}.lock", "w") as lock:
        fcntl.flock(lock, fcntl.LOCK_EX)
        if not (out / MANIFEST).is_file():
            build_cache(
                out.parent,
                split,
                split_size(cfg, split),
                seed=cfg.data.scene_seed,
                config=cfg.scenes,
                workers=cfg.data.build_workers,
                progress=progress,
                overwrite=True,
            )
    return out


def ensure_cache(cfg: SuperADConfig, *, progress: bool = True) -> Path:
    """Build every split the run needs (``needed_splits``) that is missing; returns the cache root.

    With ``data.source: navsim`` nothing is built (samples are converted from the download when read);
    the download's folders are checked and the folder for derived files is returned.
    """
    if cfg.data.source == "navsim":
        from superad.scene_data.navsim_source import NavsimCache

        return NavsimCache(cfg).path
    for split in needed_splits(cfg):
        ensure_split(cfg, split, progress=progress)
    return cache_root(cfg)


#: Scoring scenes read in this process, per split folder and the state of its manifest (mtime, size): the
#: sweep cells one worker runs then score the same scene objects, so superad-eval's per-scene memos
#: (PDM-Closed references, the human's own metrics) carry over from cell to cell. The most recently used
#: folders only (a cell reads four: navtrain, the validation split and two test splits).
_SCORING_SCENES: OrderedDict[tuple[str, int, int], dict[str, ScoringScene]] = OrderedDict()
_SCORING_FOLDERS_KEPT = 4


def _shared_scoring_scenes(
    folder: Path, read: Callable[[], dict[str, ScoringScene]]
) -> dict[str, ScoringScene]:
    stat = (folder / MANIFEST).stat()
    key = (str(folder.resolve()), stat.st_mtime_ns, stat.st_size)
    if key in _SCORING_SCENES:
        _SCORING_SCENES.move_to_end(key)
        return _SCORING_SCENES[key]
    scenes = _SCORING_SCENES[key] = read()
    while len(_SCORING_SCENES) > _SCORING_FOLDERS_KEPT:
        _SCORING_SCENES.popitem(last=False)
    return scenes


class OpenCache:
    """Read access to a config's splits: samples by index, tokens, scoring scenes, expert trajectories."""

    def __init__(self, cfg: SuperADConfig) -> None:
        self.cfg = cfg
        self.path = cache_root(cfg)
        """The cache root of this config's world."""
        self._readers: dict[str, SceneCache] = {}
        self._scoring: dict[str, dict[str, ScoringScene]] = {}

    def reader(self, split: str) -> SceneCache:
        """The superad_scenes reader of one split (refuses a cache of another scene config)."""
        if split not in self._readers:
            folder = split_dir(self.cfg, split)
            if not (folder / MANIFEST).is_file():
                raise FileNotFoundError(
                    f"no scene cache for split {split!r} at {folder}; build it with `superad train` or "
                    f"SceneDataModule.prepare_data()"
                )
            self._readers[split] = SceneCache(
                folder, config=self.cfg.scenes, max_shards=self.cfg.data.decoded_shards
            )
        return self._readers[split]

    def tokens(self, split: str) -> list[str]:
        """Scene tokens of a split, in index order."""
        return self.reader(split).tokens

    def sample(self, split: str, index: int) -> SceneSample:
        """The ``index``-th sample of a split."""
        return self.reader(split)[index]

    def scoring_scenes(self, split: str) -> dict[str, ScoringScene]:
        """token -> ScoringScene of a split (read once per process, then kept; do not modify)."""
        if split not in self._scoring:
            reader = self.reader(split)
            self._scoring[split] = _shared_scoring_scenes(split_dir(self.cfg, split), reader.scoring_scenes)
        return self._scoring[split]

    def trajectories(self, split: str) -> np.ndarray:
        """float32 (N, 8, 3) expert trajectories of a split, in index order."""
        reader = self.reader(split)
        return np.stack([reader[i].trajectory for i in range(len(reader))]).astype(np.float32)

    @cached_property
    def sizes(self) -> dict[str, int]:
        """Scenes per split actually in the cache (navhard rounded to whole groups)."""
        return {s: len(self.reader(s)) for s in needed_splits(self.cfg)}

    def __getstate__(self) -> dict:
        # DataLoader workers get a fresh reader each (shard buffers are per process).
        return {"cfg": self.cfg, "path": self.path, "_readers": {}, "_scoring": {}}


def open_cache(cfg: SuperADConfig) -> OpenCache:
    """Readers over the config's cache (which must have been built: ``ensure_cache``), or over the NAVSIM
    download with ``data.source: navsim`` (``navsim_source.NavsimCache``, the same interface)."""
    if cfg.data.source == "navsim":
        from superad.scene_data.navsim_source import NavsimCache

        return NavsimCache(cfg)  # type: ignore[return-value]
    return OpenCache(cfg)
