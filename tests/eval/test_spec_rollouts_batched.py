"""The batched spec-mode IDM rollout equals the per-scene rollout it replaced, bit for bit, on busy scenes."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from tests.eval.old_spec_rollouts import old_idm_rollouts

from superad_eval.config import PDMClosedConfig, ScorerConfig
from superad_eval.handbuilt import demo_scenes, traffic_scene
from superad_eval.observation import constant_velocity_observation
from superad_eval.pdm_spec_rollouts import idm_rollouts_batch
from superad_eval.scene_map import SceneMap
from superad_eval.types import ScoringScene

CFG, SCORER = PDMClosedConfig(), ScorerConfig.for_mode("spec")


def _bent(scene: ScoringScene) -> ScoringScene:
    """A weaving 200-vertex centerline (y = 1.5 sin(x / 25)): projections land on many segments."""
    x = np.linspace(-60.0, 300.0, 200)
    return dataclasses.replace(scene, centerline=np.stack([x, 1.5 * np.sin(x / 25.0)], axis=1))


def _empty(scene: ScoringScene) -> ScoringScene:
    return dataclasses.replace(
        scene,
        object_ids=(),
        object_types=(),
        object_boxes=scene.object_boxes[:, :0],
        object_velocities=scene.object_velocities[:, :0],
        object_present=scene.object_present[:, :0],
    )


@pytest.mark.parametrize("seed,bend", [(0, False), (1, False), (2, True)])
def test_batched_spec_rollouts_equal_the_per_scene_rollout_bit_for_bit(seed: int, bend: bool) -> None:
    scenes = list(demo_scenes(16, seed=seed, n_agents=48).values())  # busy: 48 objects each
    if bend:
        scenes = [_bent(s) for s in scenes]
    scenes[3] = _empty(scenes[3])  # a scene without objects in the same batch
    rng = np.random.default_rng(seed)
    for i in (5, 6, 7):  # red at t = 0 ahead: red lights among the leader candidates
        red = traffic_scene(
            f"red-{i}",
            rng,
            44,
            ego_speed=9.0,
            intersection_x=(30.0 + 5 * i, 50.0 + 5 * i),
            red_light_frames=range(0, 9),
        )
        scenes[i] = _bent(red) if bend else red
    maps = [SceneMap(s, 100.0) for s in scenes]
    obs = [constant_velocity_observation(s, m, num_steps=CFG.num_poses, dt=0.1) for s, m in zip(scenes, maps)]
    batched = idm_rollouts_batch(scenes, maps, obs, CFG, SCORER)
    led = 0
    for i, (s, m, o, got) in enumerate(zip(scenes, maps, obs, batched)):
        np.testing.assert_array_equal(got, old_idm_rollouts(s, m, o, CFG, SCORER))
        if i != 3:
            # The objects lead some proposals (the leader search is exercised): without them they differ.
            e = _empty(s)
            oe = constant_velocity_observation(e, m, num_steps=CFG.num_poses, dt=0.1)
            led += int(not np.array_equal(got, old_idm_rollouts(e, m, oe, CFG, SCORER)))
    assert led >= len(scenes) // 2
    assert any(len(o.red_geoms) for o in obs)  # red lights among the candidates too
