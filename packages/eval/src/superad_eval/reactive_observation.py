"""What a plan is scored against under reactive traffic (NAVSIM `AbstractTrafficAgentsPolicy.
simulate_environment` with the IDM policy): frame 0 is the logged t = 0 scene, later frames merge the
IDM-driven vehicles with the log replay of every other object type.

Unlike log replay, objects overlapping the ego at t = 0 are kept (NAVSIM's reactive path does not drop
them), and a vehicle first seen after t = 0 never appears (only t = 0 vehicles are simulated, and log
replay covers the non-vehicle types only).
"""

from __future__ import annotations

import numpy as np

from superad_eval.config import ScorerConfig
from superad_eval.idm_traffic import simulate_idm_traffic
from superad_eval.interpolation import Observation, interpolate_objects
from superad_eval.observation import ScoringObservation, frames_of_steps, red_lights, to_scoring_observation
from superad_eval.scene_map import SceneMap
from superad_eval.types import ScoringScene


def reactive_observation(
    scene: ScoringScene,
    scene_map: SceneMap,
    ego_states: np.ndarray,
    cfg: ScorerConfig,
    objects: Observation | None = None,
) -> ScoringObservation:
    """The scoring observation over len(ego_states) frames at `cfg.simulator.dt` with the scene's t = 0
    vehicles reacting to the simulated ego states (T + 1, 11) (global frame).

    `objects` is the scene's log interpolation on the same grid (`interpolate_objects`), passed in when
    the caller already has it; it supplies frame 0 and the non-vehicle objects.
    """
    sim = cfg.simulator
    if not np.isclose(cfg.reactive.dt, sim.dt):
        raise ValueError(
            f"ScorerConfig.reactive.dt ({cfg.reactive.dt}) must equal the simulator step ({sim.dt}): the "
            "agents react to the ego state of every scoring step"
        )
    num_steps = len(ego_states) - 1
    log = objects if objects is not None else interpolate_objects(scene, num_steps, sim.dt)
    if log.boxes.shape[0] != num_steps + 1:
        raise ValueError(
            f"ScoringScene {scene.token!r}: the log interpolation has {log.boxes.shape[0]} frames, the ego "
            f"states {num_steps + 1}"
        )
    traffic = simulate_idm_traffic(scene, ego_states, cfg.reactive, cfg.vehicle, cfg.mode)
    boxes, vel, present = log.boxes.copy(), log.velocities.copy(), log.present.copy()
    vehicles = np.array([t == "vehicle" for t in scene.object_types], dtype=bool)
    present[1:, vehicles] = False
    cols = traffic.columns
    boxes[1:, cols] = traffic.boxes[1:]
    vel[1:, cols] = traffic.velocities[1:]
    present[1:, cols] = traffic.present[1:]
    merged = Observation(boxes, vel, present, log.first_velocity, log.is_agent, log.ids)
    return to_scoring_observation(merged, red_lights(scene, scene_map, frames_of_steps(num_steps, sim.dt)))
