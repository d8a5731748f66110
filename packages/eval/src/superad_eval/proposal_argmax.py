"""PDM-Closed's choice among its proposals without scoring TTC for the proposals that cannot win.

PDM-Closed keeps only `argmax(pdm_score)` of each scene's proposals (ties: the first index), and TTC,
the costliest metric, is a weighted term in {0, 1} that nothing else reads: the multiplier rows and EP
(normalised over the multipliers and raw progress of all proposals) do not depend on it. So:

1. every metric but TTC is computed for every proposal, and U = the score with TTC = 1, the same float
   operations as the exact score of a proposal whose TTC is 1. The score is mult * (sum w_k v_k) / den
   with weights and multipliers >= 0, and rounding is monotone, so U bounds the exact score S from
   above (S = U where TTC = 1);
2. TTC is computed for b1 = argmax(U) (first index) alone, giving its exact score S_b1;
3. every proposal q that could still be chosen is one with U_q > S_b1, or U_q == S_b1 and q < b1 (it
   would win the tie); TTC is computed for those;
4. the argmax over the scores with TTC = 0 where it was not computed is the argmax over the exact
   scores: an unscored q has a score <= U_q, which loses to b1 (or ties it at a later index), and the
   winner among the scored proposals scores >= S_b1 at an index <= b1 when it ties b1.

Each metric value of a row depends only on that row (the batched metrics' prefilters are conservative
and the exact tests elementwise), so TTC computed on a subset of rows is the TTC of the full batch.
A scene whose bound is not finite, or has a negative multiplier, gets TTC for every proposal.
`tests/eval/test_proposal_argmax.py` compares the choice with the full argmax.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import replace

import numpy as np

from superad_eval.config import Protocol, ScorerConfig
from superad_eval.metric_set import DEFAULT_METRICS, Metric, MetricSet, Role
from superad_eval.observation import ScoringObservation
from superad_eval.scene_map import SceneMap
from superad_eval.scorer import complete_metrics, proposal_metrics_batch

#: The built-in TTC function (values in {0, 1}); only rows computed by it are deferred.
_TTC_COMPUTE = next(m.compute for m in DEFAULT_METRICS.metrics if m.key == "ttc")


def best_proposals(
    states: Sequence[np.ndarray],
    scene_maps: Sequence[SceneMap],
    observations: Sequence[ScoringObservation],
    cfg: ScorerConfig,
    protocol: Protocol,
) -> list[int]:
    """Per scene, `int(argmax(complete_metrics(proposal_metrics(...))["pdm_score"]))` of its simulated
    proposals (P_i, T, 11), with TTC computed only where it can change that index (module docstring)."""
    split = _split_configs(cfg, protocol)
    if split is None:
        raws = proposal_metrics_batch(states, scene_maps, observations, cfg, protocol)
        return [_argmax(raw, cfg, protocol) for raw in raws]
    cheap_cfg, deferred_cfg, deferred = split
    raws = proposal_metrics_batch(states, scene_maps, observations, cheap_cfg, protocol)
    keys = [row.key for row in deferred]
    values = [{k: np.zeros(len(s)) for k in keys} for s in states]  # 0 where not computed
    done = [np.zeros(len(s), dtype=bool) for s in states]
    bound = _complete(
        [{**raw, **{k: np.ones(len(s)) for k in keys}} for raw, s in zip(raws, states)], cfg, protocol
    )
    first = []
    for (upper, mult), s in zip(bound, states):
        ok = np.all(np.isfinite(upper)) and np.all(mult >= 0.0)
        first.append(np.array([np.argmax(upper)]) if ok else np.arange(len(s)))
    _compute_deferred(first, states, scene_maps, observations, deferred_cfg, protocol, values, done)
    exact = _complete([{**raw, **v} for raw, v in zip(raws, values)], cfg, protocol)
    alive = []
    for i, ((upper, _), (score, _)) in enumerate(zip(bound, exact)):
        if done[i].all():
            alive.append(np.zeros(0, dtype=np.int64))
            continue
        b1 = int(first[i][0])
        idx = np.arange(len(upper))
        can_win = (upper > score[b1]) | ((upper == score[b1]) & (idx < b1))
        alive.append(np.flatnonzero(can_win & ~done[i]))
    if any(len(a) for a in alive):
        _compute_deferred(alive, states, scene_maps, observations, deferred_cfg, protocol, values, done)
        exact = _complete([{**raw, **v} for raw, v in zip(raws, values)], cfg, protocol)
    return [int(np.argmax(score)) for score, _ in exact]


def _argmax(raw: dict[str, np.ndarray], cfg: ScorerConfig, protocol: Protocol) -> int:
    """The first best-scoring proposal of one scene's metrics."""
    return int(np.argmax(complete_metrics(raw, cfg, protocol)["pdm_score"]))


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


def _split_configs(
    cfg: ScorerConfig, protocol: Protocol
) -> tuple[ScorerConfig, ScorerConfig, tuple[Metric, ...]] | None:
    """(cfg scoring every row but the deferred ones, cfg scoring those alone, the deferred rows), or
    None when the protocol has no deferrable row (or the two metric sets would not validate)."""
    rows = cfg.metric_set.of(protocol)
    deferred = tuple(row for row in rows if row.compute is _TTC_COMPUTE and row.role == Role.WEIGHTED)
    if not deferred:
        return None
    try:
        rest = MetricSet(tuple(m for m in cfg.metric_set.metrics if m not in deferred))
        only = MetricSet(deferred)
    except ValueError:
        return None
    return replace(cfg, metric_set=rest), replace(cfg, metric_set=only), deferred


def _compute_deferred(
    rows: Sequence[np.ndarray],
    states: Sequence[np.ndarray],
    scene_maps: Sequence[SceneMap],
    observations: Sequence[ScoringObservation],
    deferred_cfg: ScorerConfig,
    protocol: Protocol,
    values: list[dict[str, np.ndarray]],
    done: list[np.ndarray],
) -> None:
    """Compute the deferred metrics of proposals `rows[i]` (int arrays) of every scene i in one batch,
    into `values[i]`, and mark them in `done[i]`."""
    todo = [i for i, r in enumerate(rows) if len(r)]
    if not todo:
        return
    got = proposal_metrics_batch(
        [states[i][rows[i]] for i in todo],
        [scene_maps[i] for i in todo],
        [observations[i] for i in todo],
        deferred_cfg,
        protocol,
    )
    for i, m in zip(todo, got):
        for k, v in values[i].items():
            v[rows[i]] = m[k]
        done[i][rows[i]] = True
