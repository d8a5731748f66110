"""The batched spec-mode IDM rollout equals the per-scene rollout it replaced, bit for bit, on busy scenes."""

from __future__ import annotations

import numpy as np
import pytest
from tests.eval.old_spec_rollouts import old_idm_rollouts
from tests.eval.rollout_scenes import rollout_batch, without_objects

from superad_eval.config import PDMClosedConfig, ScorerConfig
from superad_eval.observation import constant_velocity_observation
from superad_eval.pdm_spec_rollouts import idm_rollouts_batch
from superad_eval.scene_map import SceneMap

CFG, SCORER = PDMClosedConfig(), ScorerConfig.for_mode("spec")


@pytest.mark.parametrize("seed,bend", [(0, False), (1, False), (2, True)])
def test_batched_spec_rollouts_equal_the_per_scene_rollout_bit_for_bit(seed: int, bend: bool) -> None:
    scenes = rollout_batch(seed, bend)
    maps = [SceneMap(s, 100.0) for s in scenes]
    obs = [constant_velocity_observation(s, m, num_steps=CFG.num_poses, dt=0.1) for s, m in zip(scenes, maps)]
    batched = idm_rollouts_batch(scenes, maps, obs, CFG, SCORER)
    led = 0
    for i, (s, m, o, got) in enumerate(zip(scenes, maps, obs, batched)):
        np.testing.assert_array_equal(got, old_idm_rollouts(s, m, o, CFG, SCORER))
        if i != 3:
            # The objects lead some proposals (the leader search is exercised): without them they differ.
            e = without_objects(s)
            oe = constant_velocity_observation(e, m, num_steps=CFG.num_poses, dt=0.1)
            led += int(not np.array_equal(got, old_idm_rollouts(e, m, oe, CFG, SCORER)))
    assert led >= len(scenes) // 2
    assert any(len(o.red_geoms) for o in obs)  # red lights among the candidates too
