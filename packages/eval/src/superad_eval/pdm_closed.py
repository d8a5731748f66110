"""PDM-Closed (Dauner et al.): IDM along offset centerlines, proposals scored by the same scorer.

It is the EP reference of every scene and a baseline agent. For each lateral offset path (-1, 0, +1 m
around the route centerline) and each speed-limit fraction (0.2 .. 1.0) an IDM rolls the ego along the
path for 5 s at 0.1 s, braking for the nearest object of a constant-velocity forecast of the t = 0
detections (and for red on-route lane connectors) that overlaps the path corridor. The 15 proposals
are simulated with the LQR + bicycle model and scored against that forecast; the best score wins and
its (unsimulated) IDM poses are the reference trajectory.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from superad_eval.config import EvalMode, PDMClosedConfig, Protocol, ScorerConfig
from superad_eval.observation import ScoringObservation, constant_velocity_observations
from superad_eval.pdm_navsim import navsim_forecasts
from superad_eval.pdm_navsim_rollouts import navsim_idm_rollouts_batch
from superad_eval.pdm_spec_rollouts import idm_rollouts_batch
from superad_eval.proposal_argmax import best_proposals
from superad_eval.scene_map import SceneMap
from superad_eval.simulation import simulate
from superad_eval.types import ScoringScene


@dataclass(frozen=True)
class PDMClosedCandidates:
    """PDM-Closed's proposals for one scene before simulation, and what selecting among them needs."""

    proposals: np.ndarray
    """float64 (15, num_poses + 1, 3): global rear-axle IDM poses at 0.1 s."""
    observation: ScoringObservation
    """The constant-velocity forecast over the scored horizon (41 frames)."""


def pdm_closed_candidates(
    scene: ScoringScene, scene_map: SceneMap, scorer_cfg: ScorerConfig, cfg: PDMClosedConfig | None = None
) -> PDMClosedCandidates:
    """The IDM proposals of a scene and the forecast they are scored against."""
    return pdm_closed_candidates_batch([scene], [scene_map], scorer_cfg, cfg)[0]


def pdm_closed_candidates_batch(
    scenes: Sequence[ScoringScene],
    scene_maps: Sequence[SceneMap],
    scorer_cfg: ScorerConfig,
    cfg: PDMClosedConfig | None = None,
) -> list[PDMClosedCandidates]:
    """`pdm_closed_candidates` of many scenes; in navsim mode their IDM rollouts step together (the
    same poses as one scene at a time, bit for bit)."""
    cfg = cfg or PDMClosedConfig()
    sim_cfg = scorer_cfg.simulator
    if scorer_cfg.mode == EvalMode.NAVSIM:
        forecasts = navsim_forecasts(scenes, scorer_cfg.vehicle, scene_maps, cfg.num_poses, sim_cfg.dt)
        observations = [f.observation for f in forecasts]
        proposals = navsim_idm_rollouts_batch(
            scenes, scene_maps, forecasts, cfg, scorer_cfg.vehicle, sim_cfg.dt
        )
    else:
        observations = constant_velocity_observations(scenes, scene_maps, cfg.num_poses, sim_cfg.dt)
        proposals = idm_rollouts_batch(scenes, scene_maps, observations, cfg, scorer_cfg)
    n1 = sim_cfg.num_steps + 1
    return [PDMClosedCandidates(p, _first_frames(o, n1)) for p, o in zip(proposals, observations)]


def _first_frames(obs: ScoringObservation, n1: int) -> ScoringObservation:
    """The forecast cut to the scored horizon (n1 frames)."""
    return ScoringObservation(
        **{
            **obs.__dict__,
            "corners": obs.corners[:n1],
            "centers": obs.centers[:n1],
            "radius": obs.radius[:n1],
            "present": obs.present[:n1],
            "velocities": obs.velocities[:n1],
            "red_active": obs.red_active[:n1],
        }
    )


def select_proposals_batch(
    candidates: Sequence[PDMClosedCandidates],
    states: Sequence[np.ndarray],
    scene_maps: Sequence[SceneMap],
    scorer_cfg: ScorerConfig,
    protocol: Protocol = Protocol.EPDMS,
) -> list[np.ndarray]:
    """Per scene, the best-scoring proposal's poses (num_poses + 1, 3) given its simulated states
    (15, 41, 11); ties go to the first (centerline, slowest). The metrics of all scenes' proposals are
    computed in one batch; EP is normalised within each scene, as NAVSIM's per-scene call does."""
    observations = [c.observation for c in candidates]
    # Only the argmax is kept, so only the proposals that can still win it are scored (proposal_argmax).
    best = best_proposals(states, scene_maps, observations, scorer_cfg, protocol)
    return [cand.proposals[b] for cand, b in zip(candidates, best)]


def select_proposal(
    candidates: PDMClosedCandidates,
    states: np.ndarray,
    scene_map: SceneMap,
    scorer_cfg: ScorerConfig,
    protocol: Protocol = Protocol.EPDMS,
) -> np.ndarray:
    """`select_proposals_batch` of one scene."""
    return select_proposals_batch([candidates], [states], [scene_map], scorer_cfg, protocol)[0]


def pdm_closed_reference(
    scene: ScoringScene,
    scene_map: SceneMap,
    scorer_cfg: ScorerConfig,
    protocol: Protocol = Protocol.EPDMS,
    cfg: PDMClosedConfig | None = None,
) -> np.ndarray:
    """PDM-Closed's chosen trajectory: global rear-axle poses (num_poses + 1, 3) at 0.1 s from t = 0."""
    cand = pdm_closed_candidates(scene, scene_map, scorer_cfg, cfg)
    n1 = scorer_cfg.simulator.num_steps + 1
    states = simulate(cand.proposals[:, :n1], scene.ego_state, scorer_cfg.simulator, scorer_cfg.vehicle)
    return select_proposal(cand, states, scene_map, scorer_cfg, protocol)
