"""NAVSIM's `score_proposals`: every sub-metric for a batch of simulated proposals, and the aggregates.

`score_proposals` returns (P,) arrays keyed by metric name. EP is normalised across the proposals of
the call (as NAVSIM: PDM-Closed + prediction, the 15 PDM-Closed candidates, or the human alone).
"""

from __future__ import annotations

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


def score_proposals(
    states: np.ndarray,
    scene_map: SceneMap,
    obs: ScoringObservation,
    cfg: ScorerConfig,
    protocol: Protocol,
    history: np.ndarray | None = None,
) -> dict[str, np.ndarray]:
    """Sub-metrics (P,) of simulated proposals (P, T, 11).

    `history` (H, 11) are the ego's past states on the dt grid, prepended for HC; None gives HC = 1
    (NAVSIM's behaviour when no past trajectory is passed: the human-filter and PDM-Closed runs).
    Keys: nc dac ddc tlc ttc lk progress ep multiplier and, for v2, hc and `pdm_score` (the scorer's
    own aggregate without EC, /14); for v1, c and `pdm_score` (= PDMS).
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
    dt = cfg.simulator.dt
    if v1:
        mult = out["nc"] * out["dac"]
        out["ep"] = normalised_progress(out["progress"], mult, cfg.progress_distance_threshold, v1=True)
        out["c"] = comfort_v1(states, dt)
        w = cfg.progress_weight + cfg.ttc_weight + cfg.comfort_weight + cfg.driving_direction_weight_v1
        weighted = (
            cfg.progress_weight * out["ep"]
            + cfg.ttc_weight * out["ttc"]
            + cfg.comfort_weight * out["c"]
            + cfg.driving_direction_weight_v1 * out["ddc"]
        )
        out["multiplier"] = mult
        out["pdm_score"] = mult * weighted / w
        return out
    out["tlc"] = traffic_light_compliance(geo, obs)
    out["lk"] = lane_keeping(geo, flags, scene_map, cfg)
    mult = out["nc"] * out["dac"] * out["tlc"] * out["ddc"]
    out["ep"] = normalised_progress(out["progress"], mult, cfg.progress_distance_threshold)
    if history is None:
        out["hc"] = np.ones(states.shape[0])
    else:
        padded = np.concatenate(
            [np.broadcast_to(history, (states.shape[0],) + history.shape), states], axis=1
        )
        out["hc"] = history_comfort(padded, dt, cfg.vehicle.rear_axle_to_center)
    out["multiplier"] = mult
    out["pdm_score"] = mult * weighted_v2(out, cfg, ec=None)
    return out


def weighted_v2(m: dict[str, np.ndarray] | dict[str, float], cfg: ScorerConfig, ec: object) -> np.ndarray:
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
