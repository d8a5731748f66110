"""PDM-Closed's choice among its proposals, scoring only the proposals that can still win it.

PDM-Closed keeps only `argmax(pdm_score)` of each scene's proposals (ties: the first index), so a
proposal whose score provably stays below the winner's (or ties it at a later index) need not be
scored. With the built-in metrics every per-proposal metric lies in [0, 1], the multipliers are
products of such values and the weights are >= 0, so rounding being monotone:

- a proposal not scored yet gets every per-proposal metric 1, and then `complete_metrics` gives it an
  upper bound U of its exact score (the same float operations on values >= the exact ones), while the
  scored proposals get their exact scores, provided the EP normaliser `best = max(raw * multiplier)` is
  the exact one. It is once a scored proposal's raw * multiplier reaches the raw progress of every
  unscored one (raw * m <= raw for m in [0, 1]; raw progress is floored at 0). Raw progress needs only
  the first and last box centres, so it is computed for every proposal first, as
  `proposal_metrics_batch` computes it;
- the first round scores each scene's proposal of most raw progress; every later round scores, per
  scene, the unscored proposals of more raw progress than the normaliser reached so far, or, once it is
  exact, those whose bound beats the best exact score b (or ties it at an index before b);
- when no scene has such a proposal left, argmax over (exact scores, bounds) is b: every unscored
  proposal's exact score is <= its bound, which loses to b or ties it at a later index.

Each metric value of a row depends only on that row (the batched metrics' prefilters are conservative,
their exact tests elementwise), so scoring a subset of rows gives the values of the full batch. A scene
whose bounds are not finite gets every proposal scored (and then numpy's argmax as before); a metric
set with a metric that is not built in takes the plain path. `tests/eval/test_proposal_argmax.py`
compares the choice with the full argmax.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from superad_eval.config import Protocol, ScorerConfig
from superad_eval.metric_set import DEFAULT_METRICS, Stage
from superad_eval.metrics import ego_geometry, raw_progress_batch
from superad_eval.observation import ScoringObservation
from superad_eval.scene_map import SceneMap
from superad_eval.scorer import complete_metrics, proposal_metrics_batch

#: The built-in per-proposal functions (values in [0, 1]); a metric set with any other one is scored whole.
_BUILT_IN = frozenset(m.compute for m in DEFAULT_METRICS.metrics if m.compute is not None)


def best_proposals(
    states: Sequence[np.ndarray],
    scene_maps: Sequence[SceneMap],
    observations: Sequence[ScoringObservation],
    cfg: ScorerConfig,
    protocol: Protocol,
) -> list[int]:
    """Per scene, `int(argmax(complete_metrics(proposal_metrics(...))["pdm_score"]))` of its simulated
    proposals (P_i, T, 11), scoring only the proposals that can change that index (module docstring)."""
    rows = [r for r in cfg.metric_set.of(protocol) if r.stage == Stage.PROPOSAL]
    if not states or any(r.compute not in _BUILT_IN for r in rows):
        raws = proposal_metrics_batch(states, scene_maps, observations, cfg, protocol)
        return [int(np.argmax(s)) for s, _ in _complete(raws, cfg, protocol)]
    keys = [r.key for r in rows]
    progress = _raw_progress(states, scene_maps, cfg)
    # Every scene's metrics: exact where scored, 1 (their upper bound) elsewhere.
    metrics = [{"progress": p, **{k: np.ones(len(p)) for k in keys}} for p in progress]
    scored = [np.zeros(len(p), dtype=bool) for p in progress]
    todo = [np.array([np.argmax(p)]) if len(p) else np.zeros(0, dtype=np.int64) for p in progress]
    while any(len(t) for t in todo):
        _score(todo, states, scene_maps, observations, cfg, protocol, keys, metrics, scored)
        todo = [
            _next_rows(score, mult, m["progress"], done)
            for (score, mult), m, done in zip(_complete(metrics, cfg, protocol), metrics, scored)
        ]
    return [int(np.argmax(score)) for score, _ in _complete(metrics, cfg, protocol)]


def _next_rows(score: np.ndarray, mult: np.ndarray, progress: np.ndarray, scored: np.ndarray) -> np.ndarray:
    """The unscored proposals of one scene that may still change its argmax (module docstring), given
    its (exact or bound) scores, multipliers and raw progress (P,) and which proposals are scored."""
    if scored.all():
        return np.zeros(0, dtype=np.int64)
    if not (np.all(np.isfinite(score)) and np.all(np.isfinite(progress))):
        return np.flatnonzero(~scored)
    reached = np.max(np.where(scored, progress * mult, -np.inf))
    raises = ~scored & (progress > reached)  # could raise the EP normaliser
    if raises.any():
        return np.flatnonzero(raises)
    on = np.flatnonzero(scored)
    b = int(on[np.argmax(score[on])])  # the first best exact score
    idx = np.arange(len(score))
    return np.flatnonzero(~scored & ((score > score[b]) | ((score == score[b]) & (idx < b))))


def _raw_progress(
    states: Sequence[np.ndarray], scene_maps: Sequence[SceneMap], cfg: ScorerConfig
) -> list[np.ndarray]:
    """Raw progress (P_i,) of every scene's proposals: `proposal_metrics_batch`'s "progress" (the box
    centres of the first and last state on the scene's centerline, elementwise)."""
    counts = [len(s) for s in states]
    ends = np.concatenate([s[:, [0, -1]] for s in states])
    scene_of = np.repeat(np.arange(len(states)), counts)
    got = raw_progress_batch(ego_geometry(ends, cfg), scene_maps, scene_of)
    return np.split(got, np.cumsum(counts)[:-1])


def _complete(
    metrics: Sequence[dict[str, np.ndarray]], cfg: ScorerConfig, protocol: Protocol
) -> list[tuple[np.ndarray, np.ndarray]]:
    """(pdm_score, multiplier) (P_i,) of `complete_metrics` of each scene's metrics, the scenes with the
    same proposal count stacked into one (S, P) call (EP is normalised along each row and every other
    step is elementwise, so each row gets the floats of its own call)."""
    out: list[tuple[np.ndarray, np.ndarray]] = [(np.zeros(0), np.zeros(0))] * len(metrics)
    by_count: dict[int, list[int]] = {}
    for i, m in enumerate(metrics):
        by_count.setdefault(len(m["progress"]), []).append(i)
    for idx in by_count.values():
        stacked = {k: np.stack([metrics[i][k] for i in idx]) for k in metrics[idx[0]]}
        done = complete_metrics(stacked, cfg, protocol)
        score = done["pdm_score"]
        mult = np.broadcast_to(done["multiplier"], score.shape)  # a scalar 1 without multiplier rows
        for row, i in enumerate(idx):
            out[i] = (score[row], mult[row])
    return out


def _score(
    rows: Sequence[np.ndarray],
    states: Sequence[np.ndarray],
    scene_maps: Sequence[SceneMap],
    observations: Sequence[ScoringObservation],
    cfg: ScorerConfig,
    protocol: Protocol,
    keys: Sequence[str],
    metrics: list[dict[str, np.ndarray]],
    scored: list[np.ndarray],
) -> None:
    """Score proposals `rows[i]` (int arrays) of every scene i in one `proposal_metrics_batch` call, into
    `metrics[i]`, and mark them in `scored[i]`."""
    todo = [i for i, r in enumerate(rows) if len(r)]
    got = proposal_metrics_batch(
        [states[i][rows[i]] for i in todo],
        [scene_maps[i] for i in todo],
        [observations[i] for i in todo],
        cfg,
        protocol,
    )
    for i, m in zip(todo, got):
        for k in keys:
            metrics[i][k][rows[i]] = m[k]
        scored[i][rows[i]] = True
