"""Disk cache of generated scenes: per split a folder of shards plus a manifest, and the scoring scenes.

Layout of ``<root>/<split>/``:

- ``manifest.json``: format name and version, the full SceneConfig, its hash, split, seed, tokens, and
  per shard its file name, sample count and SHA-256;
- ``shard_00000.npz`` ...: the samples of a shard stacked per array field (every sample of a config has
  the same shapes), plus a JSON header (tokens, metadata) stored as a uint8 array;
- ``scoring/scoring_00000.npz`` ...: the matching ``superad_eval.ScoringScene``s
  (``superad_eval.io.save_scoring_scenes``).

Readers refuse a cache built with another format version or (when given one) another config, and a
truncated or corrupt shard raises ValueError naming the file.
"""

from __future__ import annotations

import hashlib
import io
import json
import os
import zipfile
from collections import OrderedDict
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import numpy as np
from tqdm import tqdm

from superad_contracts import ARRAY_FIELDS, SPLITS, SceneSample
from superad_contracts.atomic import write_bytes_atomic
from superad_contracts.dataclass_tree import from_tree, to_tree
from superad_eval.io import load_scoring_dir, save_scoring_scenes
from superad_eval.types import ScoringScene
from superad_scenes.config import FORMAT_VERSION, SceneConfig
from superad_scenes.generate import generate_scene, navhard_group_size

CACHE_FORMAT = "superad-scenes/cache"
MANIFEST = "manifest.json"
SHARD_SIZE = 64
"""Samples per shard file."""
_HEADER = "__header__"


def default_root() -> Path:
    """``$SUPERAD_DATA_DIR/scenes`` or ``data/scenes``."""
    return Path(os.environ.get("SUPERAD_DATA_DIR", "data")) / "scenes"


def _sha256(data: bytes) -> str:
    return hashlib.sha256(data).hexdigest()


def _encode_shard(samples: list[SceneSample]) -> bytes:
    header = {"tokens": [s.token for s in samples], "split": [s.split for s in samples],
              "metadata": [s.metadata for s in samples]}  # fmt: skip
    arrays = {name: np.stack([getattr(s, name) for s in samples]) for name in ARRAY_FIELDS}
    arrays[_HEADER] = np.frombuffer(json.dumps(header).encode("utf-8"), dtype=np.uint8)
    buf = io.BytesIO()
    np.savez(buf, **arrays)
    return buf.getvalue()


def _decode_shard(path: Path, data: bytes) -> tuple[dict, dict[str, np.ndarray]]:
    try:
        with np.load(io.BytesIO(data), allow_pickle=False) as z:
            arrays = {k: z[k] for k in z.files}
        header = json.loads(arrays.pop(_HEADER).tobytes().decode("utf-8"))
    except (zipfile.BadZipFile, OSError, ValueError, EOFError, KeyError, UnicodeDecodeError) as exc:
        raise ValueError(f"{path}: corrupt or truncated scene shard ({exc})") from exc
    missing = [name for name in ARRAY_FIELDS if name not in arrays]
    if missing:
        raise ValueError(f"{path}: scene shard lacks fields {missing}")
    return header, arrays


def _build_shard(args: tuple) -> tuple[int, list[str], list[dict], str, str]:
    """Worker: generate one shard's scenes, write the shard and its scoring file, return its entry."""
    out, split, start, stop, seed, cfg_dict, shard_id = args
    cfg = from_tree(SceneConfig, cfg_dict)
    samples, scoring = [], []
    for i in range(start, stop):
        sample, scene = generate_scene(split, i, seed, cfg)
        samples.append(sample)
        scoring.append(scene)
    data = _encode_shard(samples)
    name = f"shard_{shard_id:05d}.npz"
    write_bytes_atomic(Path(out) / name, data)
    save_scoring_scenes(Path(out) / "scoring" / f"scoring_{shard_id:05d}.npz", scoring)
    return shard_id, [s.token for s in samples], [s.metadata for s in samples], name, _sha256(data)


def build_cache(
    out_dir: str | Path,
    split: str,
    num: int,
    seed: int = 0,
    config: SceneConfig | None = None,
    workers: int = 1,
    progress: bool = True,
    overwrite: bool = False,
) -> Path:
    """Generate ``num`` scenes of ``split`` into ``out_dir/<split>/``; returns that folder.

    navhard's ``num`` counts every token and is rounded up to whole groups (``navhard_group_size``:
    the stage-1 frame, its frame 0.5 s earlier and a pair of stage-2 follow-ups per
    ``stage2_per_scene``). An existing cache of another config or version is refused unless
    ``overwrite``.
    """
    cfg = config or SceneConfig()
    if split not in SPLITS:
        raise ValueError(f"unknown split {split!r}; choose one of {SPLITS}")
    if not isinstance(num, int) or num < 1:
        raise ValueError(f"num must be a positive integer, got {num!r}")
    if workers < 1:
        raise ValueError(f"workers must be >= 1, got {workers}")
    if split == "navhard":
        group = navhard_group_size(cfg)
        num = -(-num // group) * group
    out = Path(out_dir) / split
    manifest_path = out / MANIFEST
    if manifest_path.exists() and not overwrite:
        old = json.loads(manifest_path.read_text())
        if old.get("config_hash") != cfg.config_hash() or old.get("version") != FORMAT_VERSION:
            raise ValueError(
                f"{manifest_path}: existing cache was built with config {old.get('config_hash')} / version "
                f"{old.get('version')}, not {cfg.config_hash()} / {FORMAT_VERSION}; pass overwrite=True "
                "(CLI: --overwrite) or choose another --out"
            )
    out.mkdir(parents=True, exist_ok=True)
    (out / "scoring").mkdir(exist_ok=True)
    for stale in list(out.glob("shard_*.npz")) + list((out / "scoring").glob("scoring_*.npz")):
        stale.unlink()
    jobs = [
        (str(out), split, start, min(start + SHARD_SIZE, num), int(seed), to_tree(cfg), k)
        for k, start in enumerate(range(0, num, SHARD_SIZE))
    ]
    results = []
    bar = tqdm(total=num, desc=f"build {split}", unit="scene", disable=not progress)
    if workers == 1:
        for job in jobs:
            results.append(_build_shard(job))
            bar.update(job[3] - job[2])
    else:
        with ProcessPoolExecutor(max_workers=workers) as pool:
            for res, job in zip(pool.map(_build_shard, jobs), jobs):
                results.append(res)
                bar.update(job[3] - job[2])
    bar.close()
    results.sort(key=lambda r: r[0])
    manifest = {
        "format": CACHE_FORMAT,
        "version": FORMAT_VERSION,
        "config_hash": cfg.config_hash(),
        "config": to_tree(cfg),
        "split": split,
        "seed": int(seed),
        "num": num,
        "tokens": [t for r in results for t in r[1]],
        "metadata": [m for r in results for m in r[2]],
        "shards": [{"file": r[3], "count": len(r[1]), "sha256": r[4]} for r in results],
    }
    write_bytes_atomic(manifest_path, json.dumps(manifest).encode("utf-8"))
    return out


def cache_splits(root: str | Path) -> list[str]:
    """Splits present under a cache root (folders holding a manifest)."""
    root = Path(root)
    return [s for s in SPLITS if (root / s / MANIFEST).is_file()]


def find_split_dirs(root: str | Path) -> list[Path]:
    """Every split folder below ``root`` at any depth, sorted: the app keeps its caches as
    ``<data>/scenes/<profile>-<hash>-seed<seed>/n<size>/<split>/``, so tools given ``data/scenes`` find
    them there."""
    return sorted(p.parent for p in Path(root).rglob(MANIFEST) if p.parent.name in SPLITS)


class SceneCache:
    """Torch-free reader of one split's cache folder: ``len``, ``[i] -> SceneSample``, ``tokens``,
    ``config``, ``metadata``, ``scoring_scenes()``.

    ``path`` is the split folder, or a cache root together with ``split``. With ``config`` given, a cache
    of another config is refused; a cache of another format version is always refused. ``max_shards``
    decoded shards are kept (least recently used first out): reading in shuffled order needs about as many
    as the split has, else nearly every sample decodes a whole shard of 64.
    """

    def __init__(
        self,
        path: str | Path,
        split: str | None = None,
        config: SceneConfig | None = None,
        max_shards: int = 2,
    ) -> None:
        if not isinstance(max_shards, int) or max_shards < 1:
            raise ValueError(f"SceneCache: max_shards must be a positive integer, got {max_shards!r}")
        self.max_shards = max_shards
        """Decoded shards kept in memory."""
        path = Path(path)
        if split is not None and not (path / split / MANIFEST).is_file():
            # A root in the app's layout holds <profile>-<hash>-seed<seed>/n<size>/<split> folders.
            nested = [p for p in find_split_dirs(path) if p.name == split]
            if len(nested) > 1:
                listed = ", ".join(str(p.relative_to(path)) for p in nested[:8])
                raise ValueError(f"{path}: several {split} caches; pass one folder: {listed}")
            path = nested[0] if nested else path / split
        elif split is not None:
            path = path / split
        elif not (path / MANIFEST).is_file():
            found = cache_splits(path)
            if len(found) == 1:
                path = path / found[0]
            elif found:
                raise ValueError(f"{path}: holds several splits {found}; pass split=")
        manifest_path = path / MANIFEST
        if not manifest_path.is_file() and split is None and (nested := find_split_dirs(path)):
            listed = ", ".join(str(p.relative_to(path)) for p in nested[:8])
            more = f" and {len(nested) - 8} more" if len(nested) > 8 else ""
            raise ValueError(f"{path}: a folder of caches; pass one split folder: {listed}{more}")
        if not manifest_path.is_file():
            raise FileNotFoundError(
                f"{manifest_path}: no scene cache manifest (build one with superad-scenes build)"
            )
        try:
            m = json.loads(manifest_path.read_text())
        except (json.JSONDecodeError, UnicodeDecodeError) as exc:
            raise ValueError(f"{manifest_path}: corrupt manifest ({exc})") from exc
        if m.get("format") != CACHE_FORMAT:
            raise ValueError(f"{manifest_path}: format {m.get('format')!r} is not {CACHE_FORMAT!r}")
        if m.get("version") != FORMAT_VERSION:
            raise ValueError(
                f"{manifest_path}: cache format version {m.get('version')} but this superad_scenes writes "
                f"version {FORMAT_VERSION}; rebuild the cache (superad-scenes build --overwrite)"
            )
        try:
            stored = from_tree(SceneConfig, m.get("config"), path="config")
        except ValueError as exc:
            raise ValueError(f"{manifest_path}: {exc}") from exc
        self.config = stored
        """The SceneConfig the cache was built with."""
        if self.config.config_hash() != m.get("config_hash"):
            raise ValueError(
                f"{manifest_path}: config_hash does not match the stored config (edited manifest?)"
            )
        if config is not None and config.config_hash() != m["config_hash"]:
            raise ValueError(
                f"{manifest_path}: cache built with scene config {m['config_hash']} (profile "
                f"{self.config.profile!r}), but config {config.config_hash()} (profile {config.profile!r}) "
                "was requested; rebuild the cache with this config"
            )
        self.path = path
        """The split folder."""
        self.split: str = m["split"]
        """Split name."""
        self.seed: int = m["seed"]
        """Seed the cache was generated with."""
        self.tokens: list[str] = list(m["tokens"])
        """Scene tokens in index order."""
        self.metadata: list[dict] = list(m["metadata"])
        """Per-sample metadata (scenario type, weather, severity, ...), in index order."""
        self._shards = m["shards"]
        self._offsets = np.cumsum([0] + [s["count"] for s in self._shards])
        if self._offsets[-1] != len(self.tokens):
            raise ValueError(
                f"{manifest_path}: shard counts {self._offsets[-1]} != {len(self.tokens)} tokens"
            )
        self._loaded: OrderedDict[int, tuple[dict, dict[str, np.ndarray]]] = OrderedDict()

    def __len__(self) -> int:
        return len(self.tokens)

    def _shard(self, k: int) -> tuple[dict, dict[str, np.ndarray]]:
        if k in self._loaded:
            self._loaded.move_to_end(k)
            return self._loaded[k]
        entry = self._shards[k]
        path = self.path / entry["file"]
        if not path.is_file():
            raise FileNotFoundError(f"{path}: scene shard listed in the manifest is missing")
        data = path.read_bytes()
        if _sha256(data) != entry["sha256"]:
            raise ValueError(
                f"{path}: corrupt or truncated scene shard (checksum mismatch; rebuild the cache)"
            )
        header, arrays = _decode_shard(path, data)
        if len(header["tokens"]) != entry["count"]:
            raise ValueError(f"{path}: holds {len(header['tokens'])} scenes, manifest says {entry['count']}")
        self._loaded[k] = (header, arrays)
        while len(self._loaded) > self.max_shards:
            self._loaded.popitem(last=False)
        return header, arrays

    def __getitem__(self, index: int) -> SceneSample:
        if not -len(self) <= index < len(self):
            raise IndexError(f"scene index {index} out of range for {len(self)} scenes in {self.path}")
        index = index % len(self)
        k = int(np.searchsorted(self._offsets, index, side="right") - 1)
        header, arrays = self._shard(k)
        j = index - int(self._offsets[k])
        return SceneSample(
            token=header["tokens"][j],
            split=header["split"][j],
            metadata=header["metadata"][j],
            **{name: arrays[name][j].copy() for name in ARRAY_FIELDS},
        )

    def __iter__(self):
        for i in range(len(self)):
            yield self[i]

    def index_of(self, token: str) -> int:
        """Position of a token (ValueError if absent)."""
        try:
            return self.tokens.index(token)
        except ValueError:
            raise ValueError(f"token {token!r} is not in the scene cache {self.path}") from None

    def scoring_scenes(self) -> dict[str, ScoringScene]:
        """token -> ScoringScene for every scene of the split (read from ``scoring/``)."""
        scenes = load_scoring_dir(self.path)
        missing = [t for t in self.tokens if t not in scenes]
        if missing:
            raise ValueError(
                f"{self.path / 'scoring'}: no scoring scene for {len(missing)} tokens, e.g. {missing[0]}"
            )
        return scenes


__all__ = ["CACHE_FORMAT", "SHARD_SIZE", "SceneCache", "build_cache", "cache_splits", "default_root"]
