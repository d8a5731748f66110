"""The batched NAVSIM-mode IDM rollout equals the per-scene loop it replaced, bit for bit, on busy scenes."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from tests.eval.old_navsim_rollouts import old_navsim_idm_rollouts

from superad_eval.config import PDMClosedConfig, ScorerConfig, VehicleParameters
from superad_eval.handbuilt import demo_scenes, traffic_scene
from superad_eval.pdm_navsim import VertexPath, navsim_forecast, vertex_headings
from superad_eval.pdm_navsim_rollouts import _PathBank, navsim_idm_rollouts_batch
from superad_eval.scene_evaluator import SceneEvaluator, plan_pdm_closed_batch
from superad_eval.scene_map import SceneMap
from superad_eval.types import ScoringScene

CFG, VEH, DT = PDMClosedConfig(), VehicleParameters(), 0.1


def _bent(scene: ScoringScene) -> ScoringScene:
    """The scene with a weaving 200-vertex centerline (y = 1.5 sin(x / 25)), so paths cross the lanes'
    objects at all angles and the corridors have many segments and joins."""
    x = np.linspace(-60.0, 300.0, 200)
    return dataclasses.replace(scene, centerline=np.stack([x, 1.5 * np.sin(x / 25.0)], axis=1))


@pytest.mark.parametrize("seed,bend", [(0, False), (1, False), (2, False), (3, True)])
def test_batched_rollouts_equal_the_per_scene_loop_bit_for_bit(seed: int, bend: bool) -> None:
    scenes = list(demo_scenes(16, seed=seed, n_agents=48).values())  # busy: 48 objects each
    rng = np.random.default_rng(seed)
    for i in (5, 6, 7):  # red at t = 0 ahead: red lights among the leader candidates
        scenes[i] = traffic_scene(
            f"red-{i}",
            rng,
            44,
            ego_speed=9.0,
            intersection_x=(30.0 + 5 * i, 50.0 + 5 * i),
            red_light_frames=range(0, 9),
        )
    if bend:
        scenes = [_bent(s) for s in scenes]
    maps = [SceneMap(s, 100.0) for s in scenes]
    forecasts = [navsim_forecast(s, VEH, m, CFG.num_poses, DT) for s, m in zip(scenes, maps)]
    batched = navsim_idm_rollouts_batch(scenes, maps, forecasts, CFG, VEH, DT)
    led = 0
    for s, m, f, got in zip(scenes, maps, forecasts, batched):
        np.testing.assert_array_equal(got, old_navsim_idm_rollouts(s, m, f, CFG, VEH, DT))
        # The objects lead some proposals (the leader search is exercised): without them they differ.
        empty = dataclasses.replace(
            s,
            object_ids=(),
            object_types=(),
            object_boxes=s.object_boxes[:, :0],
            object_velocities=s.object_velocities[:, :0],
            object_present=s.object_present[:, :0],
        )
        fe = navsim_forecast(empty, VEH, m, CFG.num_poses, DT)
        led += int(not np.array_equal(got, old_navsim_idm_rollouts(empty, m, fe, CFG, VEH, DT)))
    assert led >= len(scenes) // 2
    assert any(len(f.observation.red_geoms) for f in forecasts)


def test_path_bank_equals_numpy_interp_bit_for_bit() -> None:
    rng = np.random.default_rng(3)
    paths = []
    for k in (5, 40, 17):
        pts = np.cumsum(rng.uniform(0.1, 3.0, size=(k, 2)), axis=0)
        paths.append(VertexPath(pts, vertex_headings(pts)))
    bank = _PathBank(paths)
    for i, p in enumerate(paths):
        q = np.concatenate([rng.uniform(-1.0, p.length + 1.0, 500), p.s, [0.0, p.length, 1e-5]])
        got = bank.interpolate(np.full(len(q), i), q)
        np.testing.assert_array_equal(got, p.interpolate(q))


def test_batch_planning_equals_planning_each_scene_alone() -> None:
    scenes = list(demo_scenes(6, seed=4, n_agents=45).values())
    cfg = ScorerConfig()
    alone = [SceneEvaluator(s, config=cfg).pdm_closed_poses for s in scenes]
    evs = [SceneEvaluator(s, config=cfg) for s in scenes]
    plan_pdm_closed_batch(evs)
    for a, ev in zip(alone, evs):
        np.testing.assert_array_equal(a, ev.pdm_closed_poses)
