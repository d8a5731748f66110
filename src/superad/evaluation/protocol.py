"""The NAVSIM protocol through superad-eval: EPDMS of predictions, and the baselines cached per cache.

Metric names are the paper's columns (``NC``, ``DAC``, ``DDC``, ``TLC``, ``EP``, ``TTC``, ``LK``, ``HC``,
``EC``, ``EPDMS``) as fractions in [0, 1]. A split aggregates two-stage exactly when its scenes include
stage-2 scenes (our navhard); superad-eval's split-name rule would also force navsafe two-stage, but the
scene generator's navsafe is one-stage (16 future frames, no synthetic follow-ups), so we pass no split
name and let the scenes decide.
"""

from __future__ import annotations

import fcntl
import json
import logging
from collections.abc import Mapping
from pathlib import Path

import numpy as np

from superad.config import SuperADConfig
from superad.scene_data.cache import OpenCache
from superad_contracts.atomic import write_text_atomic
from superad_eval.agents import HumanAgent
from superad_eval.config import ScorerConfig
from superad_eval.evaluate import EvaluationResult, run_baseline, score_scenes

#: Bumped when what a cached baseline file holds changes (2: two-stage scores default to reactive traffic).
BASELINE_CACHE_VERSION = 2

log = logging.getLogger(__name__)


def evaluate_predictions(
    cfg: SuperADConfig, cache: OpenCache, split: str, trajectories: Mapping[str, np.ndarray]
) -> EvaluationResult:
    """The full evaluation (aggregate, per-token rows, per-unit rows) of predicted trajectories
    (token -> (8, 3) ego frame) on ``split``; every scene needs one."""
    scenes = cache.scoring_scenes(split)
    missing = [t for t in scenes if t not in trajectories]
    if missing:
        raise ValueError(f"{split}: {len(missing)} scenes have no prediction, e.g. {missing[:3]}")
    return score_scenes(
        scenes,
        dict(trajectories),
        workers=cfg.eval.workers,
        human_filter=cfg.eval.human_filter,
        split=None,
        config=scorer_config(cfg),
    )


def scorer_config(cfg: SuperADConfig) -> ScorerConfig:
    """superad-eval's scorer settings for this run (the ``eval.traffic`` policy; NAVSIM's defaults else)."""
    return ScorerConfig(traffic=cfg.eval.traffic)


def score_predictions(
    cfg: SuperADConfig, cache: OpenCache, split: str, trajectories: Mapping[str, np.ndarray]
) -> dict[str, float]:
    """Metrics of predicted trajectories (token -> (8, 3) ego frame) on ``split``; every scene needs one."""
    return evaluate_predictions(cfg, cache, split, trajectories).headline()


def baseline_cache_file(cfg: SuperADConfig, cache: OpenCache, split: str, method: str) -> Path:
    """Where a baseline's metrics on ``split`` of this cache are kept (next to the cache).

    The name holds the split's number of scenes: one cache root serves every size of a split
    (``n<size>/<split>``), and a 512-token navtest must not read the scores of the 128-token one."""
    tag = f"hf{int(cfg.eval.human_filter)}-{cfg.eval.traffic}-v{BASELINE_CACHE_VERSION}"
    n = len(cache.scoring_scenes(split))
    return cache.path.parent / f"{cache.path.name}.baselines" / f"{split}-n{n}-{method}-{tag}.json"


def baseline_methods(cfg: SuperADConfig, cache: OpenCache, split: str) -> tuple[str, ...]:
    """``eval.baselines`` plus the human where every scene of the split has a logged future (synthetic
    stage-2 scenes of navhard have none, so the human row is left out there)."""
    scenes = cache.scoring_scenes(split).values()
    human = (HumanAgent.name,) if all(s.human_trajectory is not None for s in scenes) else ()
    return (*cfg.eval.baselines, *human)


def read_baseline_file(path: Path) -> dict[str, float] | None:
    """The metrics kept in a baseline cache file, or None when it is missing or unreadable.

    A truncated or corrupt file (a kill or a full disk while an older version wrote it without
    renaming) is reported once with its name and treated as missing, so the caller recomputes it.
    """
    if not path.is_file():
        return None
    try:
        metrics = json.loads(path.read_text(encoding="utf-8"))
        if not isinstance(metrics, dict) or not all(isinstance(v, int | float) for v in metrics.values()):
            raise ValueError("not an object of numbers")
    except (ValueError, UnicodeDecodeError) as err:
        log.warning("%s: corrupt baseline cache (%s); recomputing it", path, err)
        return None
    return {str(k): float(v) for k, v in metrics.items()}


def _score_baseline(cfg: SuperADConfig, cache: OpenCache, split: str, method: str) -> dict[str, float]:
    result = run_baseline(
        method,
        cache.scoring_scenes(split),
        workers=cfg.eval.workers,
        human_filter=cfg.eval.human_filter,
        split=None,
        config=scorer_config(cfg),
    )
    return result.headline()


def baseline_scores(cfg: SuperADConfig, cache: OpenCache, split: str) -> dict[str, dict[str, float]]:
    """Method -> metrics for ``baseline_methods`` on ``split``, scored once per cache.

    A cached file is read without locking (read-only data folders work). A missing or corrupt one is
    scored under a lock file, so concurrent callers (sweep workers) score it once; where the folder is
    not writable the scores are computed and used without being kept. A method whose lock another
    caller holds is waited for last, after the free ones: two workers that start together score
    different baselines side by side instead of one waiting while the other scores them all.
    """
    methods = baseline_methods(cfg, cache, split)
    out: dict[str, dict[str, float]] = {}
    busy: list[str] = []
    for method in methods:
        scores = _baseline(cfg, cache, split, method, wait=False)
        if scores is None:
            busy.append(method)
        else:
            out[method] = scores
    for method in busy:
        out[method] = _baseline(cfg, cache, split, method, wait=True)  # type: ignore[assignment]
    return {method: out[method] for method in methods}


def _baseline(
    cfg: SuperADConfig, cache: OpenCache, split: str, method: str, *, wait: bool
) -> dict[str, float] | None:
    """One baseline's metrics: cached, or scored under its lock; None when ``wait`` is off and another
    caller holds the lock."""
    path = baseline_cache_file(cfg, cache, split, method)
    cached = read_baseline_file(path)
    if cached is not None:
        return cached
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        lock = open(path.with_suffix(".lock"), "w")
    except OSError as err:
        reason = err.strerror or err
        log.warning(
            "%s: cannot keep baselines there (%s); scoring %s for this run only",
            path.parent,
            reason,
            method,
        )
        return _score_baseline(cfg, cache, split, method)
    with lock:
        try:
            fcntl.flock(lock, fcntl.LOCK_EX if wait else fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            return None
        cached = read_baseline_file(path)  # another worker may have written it while we waited
        if cached is None:
            cached = _score_baseline(cfg, cache, split, method)
            write_text_atomic(path, json.dumps(cached, indent=2, sort_keys=True))
        return cached
