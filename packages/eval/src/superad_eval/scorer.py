"""NAVSIM's `score_proposals`: every sub-metric for a batch of simulated proposals, and the aggregates.

`score_proposals` returns (P,) arrays keyed by metric name. EP is normalised across the proposals of
the call (as NAVSIM: PDM-Closed + prediction, the 15 PDM-Closed candidates, or the human alone).
"""

from __future__ import annotations

from collections.abc import Mapping

import numpy as np

from superad_eval.comfort import comfort_v1, history_comfort
from superad_eval.config import Protocol, ScorerConfig
from superad_eval.metrics import (
    drivable_area_compliance,
    driving_direction_compliance,
    ego_geometry,
    lane_keeping,
    no_at_fault_collision,
    normalised_progress,
    raw_progress,
    time_to_collision,
    traffic_light_compliance,
)
from superad_eval.observation import ScoringObservation
from superad_eval.scene_map import SceneMap

#: Per-scene sub-metric columns of each protocol, in the paper's order (EC is added by aggregation).
V2_METRICS = ("nc", "dac", "ddc", "tlc", "ep", "ttc", "lk", "hc", "ec")
V1_METRICS = ("nc", "dac", "ep", "ttc", "c", "ddc")
#: v2 metrics the human filter may reset to 1 (EP and HC of the human are 1 by construction).
HUMAN_FILTERED = ("nc", "dac", "ddc", "tlc", "ep", "ttc", "lk", "hc")


def proposal_metrics(
    states: np.ndarray,
    scene_map: SceneMap,
    obs: ScoringObservation,
    cfg: ScorerConfig,
    protocol: Protocol,
) -> dict[str, np.ndarray]:
    """The per-proposal metrics (P,) that do not depend on the other proposals or on the history.

    Keys: nc dac ddc ttc progress, plus tlc lk (v2) or c (v1). EP and HC are added by the caller.
    """
    geo = ego_geometry(states, cfg)
    flags = scene_map.area_flags(geo.corners, geo.centers, geo.rear_axles)
    v1 = protocol == Protocol.PDMS
    out: dict[str, np.ndarray] = {
        "nc": no_at_fault_collision(geo, flags, obs, cfg),
        "dac": drivable_area_compliance(flags),
        "ddc": driving_direction_compliance(geo, flags, cfg, exclude_intersections=not v1),
        "ttc": time_to_collision(geo, flags, obs, cfg),
        "progress": raw_progress(geo, scene_map),
    }
    if v1:
        out["c"] = comfort_v1(states, cfg.simulator.dt)
    else:
        out["tlc"] = traffic_light_compliance(geo, obs)
        out["lk"] = lane_keeping(geo, flags, scene_map, cfg)
    return out


def multiplier(m: dict[str, np.ndarray], protocol: Protocol) -> np.ndarray:
    """The multiplicative part used for EP masking: NC DAC (v1) or NC DAC TLC DDC (v2)."""
    if protocol == Protocol.PDMS:
        return m["nc"] * m["dac"]
    return m["nc"] * m["dac"] * m["tlc"] * m["ddc"]


def complete_metrics(
    m: dict[str, np.ndarray],
    cfg: ScorerConfig,
    protocol: Protocol,
    hc: np.ndarray | None = None,
) -> dict[str, np.ndarray]:
    """Add EP (normalised across these proposals), HC (v2; 1 when None), `multiplier` and `pdm_score`."""
    out = dict(m)
    mult = multiplier(m, protocol)
    v1 = protocol == Protocol.PDMS
    out["ep"] = normalised_progress(m["progress"], mult, cfg.progress_distance_threshold, v1=v1)
    out["multiplier"] = mult
    if v1:
        out["pdm_score"] = mult * weighted_v1(out, cfg)
        return out
    out["hc"] = np.ones(len(mult)) if hc is None else hc
    out["pdm_score"] = mult * weighted_v2(out, cfg, ec=None)
    return out


def padded_history_comfort(states: np.ndarray, history: np.ndarray, cfg: ScorerConfig) -> np.ndarray:
    """HC (P,) of simulated states (P, T, 11) preceded by the ego history (H, 11) on one uniform axis."""
    hist = np.broadcast_to(history, (states.shape[0],) + history.shape)
    padded = np.concatenate([hist, states], axis=1)
    return history_comfort(padded, cfg.simulator.dt, cfg.vehicle.rear_axle_to_center)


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
    Keys: nc dac ddc ttc progress ep multiplier pdm_score, plus tlc lk hc (v2) or c (v1); v2's
    `pdm_score` is the scorer's own aggregate without EC (/14), v1's is the PDMS.
    """
    m = proposal_metrics(states, scene_map, obs, cfg, protocol)
    hc = None
    if history is not None and protocol == Protocol.EPDMS:
        hc = padded_history_comfort(states, history, cfg)
    return complete_metrics(m, cfg, protocol, hc)


def weighted_v1(m: Mapping[str, np.ndarray] | Mapping[str, float], cfg: ScorerConfig) -> np.ndarray:
    """v1 weighted average (5 EP + 5 TTC + 2 C + 0 DDC) / 12."""
    w = cfg.progress_weight + cfg.ttc_weight + cfg.comfort_weight + cfg.driving_direction_weight_v1
    num = (
        cfg.progress_weight * np.asarray(m["ep"])
        + cfg.ttc_weight * np.asarray(m["ttc"])
        + cfg.comfort_weight * np.asarray(m["c"])
        + cfg.driving_direction_weight_v1 * np.asarray(m["ddc"])
    )
    return num / w


def weighted_v2(
    m: Mapping[str, np.ndarray] | Mapping[str, float], cfg: ScorerConfig, ec: object
) -> np.ndarray:
    """v2 weighted average (5 EP + 5 TTC + 2 LK + 2 HC [+ 2 EC]) / (14 [+ 2]); EC None / NaN drops out."""
    num = (
        cfg.progress_weight * np.asarray(m["ep"])
        + cfg.ttc_weight * np.asarray(m["ttc"])
        + cfg.lane_keeping_weight * np.asarray(m["lk"])
        + cfg.history_comfort_weight * np.asarray(m["hc"])
    )
    den = cfg.progress_weight + cfg.ttc_weight + cfg.lane_keeping_weight + cfg.history_comfort_weight
    if ec is not None and not np.isnan(ec):  # type: ignore[arg-type]
        num = num + cfg.two_frame_extended_comfort_weight * np.asarray(ec)
        den += cfg.two_frame_extended_comfort_weight
    return num / den


def apply_human_filter(agent: dict[str, float], human: dict[str, float]) -> dict[str, float]:
    """NAVSIM's false-positive filter (post-#151 fix): a metric the human scores exactly 0 becomes 1."""
    out = dict(agent)
    for k in HUMAN_FILTERED:
        if k in human and human[k] == 0.0:
            out[k] = 1.0
    return out
