"""The batched spec-mode IDM rollout equals the per-scene rollout it replaced, bit for bit, on busy scenes."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from tests.eval.old_spec_rollouts import old_idm_rollouts, old_starting_speed_limit
from tests.eval.rollout_scenes import rollout_batch, without_objects

from superad_eval.config import PDMClosedConfig, ScorerConfig
from superad_eval.observation import (
    constant_velocity_observation,
    constant_velocity_observations,
    stacked_rows,
)
from superad_eval.pdm_spec_rollouts import idm_rollouts_batch, starting_speed_limits
from superad_eval.scene_map import SceneMap

CFG, SCORER = PDMClosedConfig(), ScorerConfig.for_mode("spec")


@pytest.mark.parametrize(
    "seed,bend,joint", [(0, False, False), (1, False, True), (2, True, False), (2, True, True)]
)
def test_batched_spec_rollouts_equal_the_per_scene_rollout_bit_for_bit(
    seed: int, bend: bool, joint: bool
) -> None:
    scenes = rollout_batch(seed, bend)
    maps = [SceneMap(s, 100.0) for s in scenes]
    if joint:  # the forecasts as PDM-Closed builds them: rows of one buffer (the 48-object scenes)
        scenes, maps = zip(*[(s, m) for s, m in zip(scenes, maps) if s.object_boxes.shape[1] == 48])
        obs = constant_velocity_observations(scenes, maps, num_steps=CFG.num_poses, dt=0.1)
        assert stacked_rows([o.corners for o in obs]) is not None
    else:
        obs = [constant_velocity_observation(s, m, CFG.num_poses, 0.1) for s, m in zip(scenes, maps)]
        assert any(len(o.red_geoms) for o in obs)  # red lights among the candidates too
    batched = idm_rollouts_batch(scenes, maps, obs, CFG, SCORER)
    led = 0
    for s, m, o, got in zip(scenes, maps, obs, batched):
        np.testing.assert_array_equal(got, old_idm_rollouts(s, m, o, CFG, SCORER))
        if s.object_boxes.shape[1]:
            # The objects lead some proposals (the leader search is exercised): without them they differ.
            e = without_objects(s)
            oe = constant_velocity_observation(e, m, num_steps=CFG.num_poses, dt=0.1)
            led += int(not np.array_equal(got, old_idm_rollouts(e, m, oe, CFG, SCORER)))
    assert led >= len(scenes) // 2


def _with_speed_limits(scene, rng):  # type: ignore[no-untyped-def]
    """The scene with a random speed limit on most of its lanes (one in three left without)."""
    polys = tuple(
        dataclasses.replace(p, speed_limit=float(rng.choice([np.nan, 8.0, 13.4, 22.0])))
        if p.centerline is not None
        else p
        for p in scene.map_polygons
    )
    return dataclasses.replace(scene, map_polygons=polys)


@pytest.mark.parametrize("seed,bend", [(0, False), (2, True)])
def test_starting_speed_limits_equal_the_per_scene_lookup(seed: int, bend: bool) -> None:
    rng = np.random.default_rng(seed)
    scenes = [_with_speed_limits(s, rng) for s in rollout_batch(seed, bend)]
    maps = [SceneMap(s, 100.0) for s in scenes]
    got = starting_speed_limits(scenes, maps, CFG.fallback_speed_limit)
    assert got == [old_starting_speed_limit(s, m, CFG.fallback_speed_limit) for s, m in zip(scenes, maps)]
    assert len(set(got)) > 2  # lanes with limits hold the rear axle
