"""NAVSIM's `score_proposals`: every sub-metric for a batch of simulated proposals, and the aggregates.

`score_proposals` returns (P,) arrays keyed by metric name. EP is normalised across the proposals of
the call (as NAVSIM: PDM-Closed + prediction, the 15 PDM-Closed candidates, or the human alone). Which
metrics exist, how they combine and which the human filter covers is `ScorerConfig.metric_set`
(`superad_eval.metric_set`).
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from superad_eval.comfort import history_comfort
from superad_eval.config import Protocol, ScorerConfig
from superad_eval.metric_set import MetricSet, ProposalBatch, Stage, batched_metric
from superad_eval.metrics import SceneRows, ego_geometry, normalised_progress, raw_progress_batch
from superad_eval.observation import ScoringObservation
from superad_eval.scene_map import SceneMap, area_flags_batch


def proposal_metrics_batch(
    states: Sequence[np.ndarray],
    scene_maps: Sequence[SceneMap],
    observations: Sequence[ScoringObservation],
    cfg: ScorerConfig,
    protocol: Protocol,
) -> list[dict[str, np.ndarray]]:
    """`proposal_metrics` of several scenes (states (P_i, T, 11) of scene i, one T) in one pass: the
    built-in metrics run once on all rows (`metric_set.batched_metric`), any other row scene by scene.
    The values are those of one scene at a time (each row only meets its own scene's map and objects)."""
    counts = [len(s) for s in states]
    if not counts:
        return []
    scene_of = np.repeat(np.arange(len(counts)), counts)
    offsets = np.concatenate([[0], np.cumsum(counts)])
    all_states = np.concatenate(states)
    geo = ego_geometry(all_states, cfg)
    flags = area_flags_batch(scene_maps, scene_of, geo.corners, geo.centers, geo.rear_axles)
    rows = SceneRows.of(scene_of, observations)
    batch = ProposalBatch(all_states, geo, flags, rows, offsets, tuple(scene_maps), cfg, protocol)
    out: dict[str, np.ndarray] = {}
    for row in cfg.metric_set.of(protocol):
        if row.compute is None:
            continue
        whole = batched_metric(row.compute)
        if whole is not None:
            out[row.key] = np.asarray(whole(batch), dtype=np.float64)
            continue
        parts = []
        for i, n in enumerate(counts):
            v = np.asarray(row.compute(batch.scene(i)), dtype=np.float64)
            if v.shape != (n,):
                raise ValueError(f"metric {row.key!r}: compute returned shape {v.shape}, want ({n},)")
            parts.append(v)
        out[row.key] = np.concatenate(parts)
    out["progress"] = raw_progress_batch(geo, scene_maps, scene_of)
    return [{k: v[offsets[i] : offsets[i + 1]] for k, v in out.items()} for i in range(len(counts))]


def proposal_metrics(
    states: np.ndarray,
    scene_map: SceneMap,
    obs: ScoringObservation,
    cfg: ScorerConfig,
    protocol: Protocol,
) -> dict[str, np.ndarray]:
    """The per-proposal metrics (P,) that do not depend on the other proposals or on the history.

    Keys: every PROPOSAL row of the protocol (built in: nc dac ddc ttc, plus tlc lk (v2) or c (v1)) and
    `progress` (raw, m). EP and HC are added by `complete_metrics`.
    """
    return proposal_metrics_batch([states], [scene_map], [obs], cfg, protocol)[0]


def complete_metrics(
    m: dict[str, np.ndarray],
    cfg: ScorerConfig,
    protocol: Protocol,
    hc: np.ndarray | None = None,
) -> dict[str, np.ndarray]:
    """Add the PROGRESS row (EP, normalised across these proposals), the HISTORY row (HC; 1 when `hc` is
    None), `multiplier` and `pdm_score` (the score without the FRAME_PAIR row: v2's /14 aggregate, v1's
    PDMS).

    Values are (P,) arrays of one scorer call, or (S, P) for S calls at once (EP normalised within each
    row; every other step is elementwise, so each row gets the floats of its own call)."""
    metrics: MetricSet = cfg.metric_set
    out = dict(m)
    mult = metrics.multiplier(m, protocol)
    ep = metrics.stage_row(protocol, Stage.PROGRESS)
    if ep is not None:
        v1 = protocol == Protocol.PDMS
        out[ep.key] = normalised_progress(m["progress"], mult, cfg.progress_distance_threshold, v1=v1)
    hist = metrics.stage_row(protocol, Stage.HISTORY)
    if hist is not None:
        out[hist.key] = np.ones(np.shape(m["progress"])) if hc is None else hc
    out["multiplier"] = mult
    out["pdm_score"] = mult * metrics.weighted_average(out, protocol)
    return out


def padded_history_comfort(states: np.ndarray, history: np.ndarray, cfg: ScorerConfig) -> np.ndarray:
    """HC (P,) of simulated states (P, T, 11) preceded by the ego history (H, 11) on one uniform axis."""
    hist = np.broadcast_to(history, (states.shape[0],) + history.shape)
    padded = np.concatenate([hist, states], axis=1)
    return history_comfort(padded, cfg.simulator.dt, cfg.vehicle.rear_axle_to_center)


def padded_history_comfort_batch(
    states: Sequence[np.ndarray], histories: Sequence[np.ndarray], cfg: ScorerConfig
) -> list[np.ndarray]:
    """`padded_history_comfort(states[i], histories[i], cfg)` (P_i,) for every i: the calls whose states
    (P, T, 11) and history (H, 11) have the same shapes as one `history_comfort` on (G, P, H + T, 11),
    which gives every call its own floats (see `superad_eval.comfort`)."""
    out: list[np.ndarray | None] = [None] * len(states)
    groups: dict[tuple[tuple[int, ...], tuple[int, ...]], list[int]] = {}
    for i, (st, h) in enumerate(zip(states, histories)):
        groups.setdefault((st.shape, h.shape), []).append(i)
    for (shape, hshape), idx in groups.items():
        padded = np.empty((len(idx), shape[0], hshape[0] + shape[1], shape[2]))
        for r, i in enumerate(idx):
            padded[r, :, : hshape[0]] = histories[i]
            padded[r, :, hshape[0] :] = states[i]
        got = history_comfort(padded, cfg.simulator.dt, cfg.vehicle.rear_axle_to_center)
        for r, i in enumerate(idx):
            out[i] = got[r]
    return out  # type: ignore[return-value]


def score_proposals(
    states: np.ndarray,
    scene_map: SceneMap,
    obs: ScoringObservation,
    cfg: ScorerConfig,
    protocol: Protocol,
    history: np.ndarray | None = None,
) -> dict[str, np.ndarray]:
    """NAVSIM's `score_proposals`: sub-metrics (P,) of simulated proposals (P, T, 11), EP normalised
    across them.

    `history` (H, 11) are the ego's past states on the dt grid, prepended for HC; None gives HC = 1
    (NAVSIM's behaviour when no past trajectory is passed: the human-filter and PDM-Closed runs).
    Keys: every row of the protocol but the FRAME_PAIR one, `progress`, `multiplier` and `pdm_score`.
    """
    m = proposal_metrics(states, scene_map, obs, cfg, protocol)
    hc = None
    if history is not None and cfg.metric_set.stage_row(protocol, Stage.HISTORY) is not None:
        hc = padded_history_comfort(states, history, cfg)
    return complete_metrics(m, cfg, protocol, hc)


def apply_human_filter(
    agent: dict[str, float], human: dict[str, float], keys: tuple[str, ...]
) -> dict[str, float]:
    """NAVSIM's false-positive filter (post-#151 fix): a metric of `keys` the human scores exactly 0
    becomes 1."""
    out = dict(agent)
    for k in keys:
        if k in human and human[k] == 0.0:
            out[k] = 1.0
    return out
