"""The batched NAVSIM-mode IDM rollout equals the per-scene loop it replaced, bit for bit, on busy scenes."""

from __future__ import annotations

import numpy as np
import pytest
from tests.eval.old_navsim_rollouts import old_navsim_idm_rollouts
from tests.eval.rollout_scenes import rollout_batch, without_objects

from superad_eval.config import PDMClosedConfig, ScorerConfig, VehicleParameters
from superad_eval.geometry import box_corners
from superad_eval.handbuilt import demo_scenes
from superad_eval.pdm_navsim import (
    VertexPath,
    navsim_forecast,
    rectangle_distance,
    rectangle_distance_pairs,
    vertex_headings,
)
from superad_eval.pdm_navsim_rollouts import _PathBank, navsim_idm_rollouts_batch
from superad_eval.scene_evaluator import SceneEvaluator, plan_pdm_closed_batch
from superad_eval.scene_map import SceneMap

CFG, VEH, DT = PDMClosedConfig(), VehicleParameters(), 0.1


@pytest.mark.parametrize("seed,bend", [(0, False), (1, False), (2, False), (3, True)])
def test_batched_rollouts_equal_the_per_scene_loop_bit_for_bit(seed: int, bend: bool) -> None:
    scenes = rollout_batch(seed, bend)
    maps = [SceneMap(s, 100.0) for s in scenes]
    forecasts = [navsim_forecast(s, VEH, m, CFG.num_poses, DT) for s, m in zip(scenes, maps)]
    batched = navsim_idm_rollouts_batch(scenes, maps, forecasts, CFG, VEH, DT)
    led = 0
    for i, (s, m, f, got) in enumerate(zip(scenes, maps, forecasts, batched)):
        np.testing.assert_array_equal(got, old_navsim_idm_rollouts(s, m, f, CFG, VEH, DT))
        if i == 3:
            continue
        # The objects lead some proposals (the leader search is exercised): without them they differ.
        empty = without_objects(s)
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


def test_pairwise_rectangle_distance_equals_the_dense_one_bit_for_bit() -> None:
    rng = np.random.default_rng(5)
    k = 5000
    out = []
    for spread, offset in ((8.0, 0.0), (40.0, 0.0), (8.0, 4.0e4)):  # overlapping, apart, far from origin
        a = box_corners(
            offset + rng.uniform(-spread, spread, k),
            rng.uniform(-spread, spread, k),
            rng.uniform(-4, 4, k),
            rng.uniform(0.05, 3, k),
            rng.uniform(0.05, 2, k),
        )
        b = box_corners(
            offset + rng.uniform(-spread, spread, k),
            rng.uniform(-spread, spread, k),
            rng.uniform(-4, 4, k),
            rng.uniform(0.05, 3, k),
            rng.uniform(0.05, 2, k),
        )
        got = rectangle_distance_pairs(a, b)
        np.testing.assert_array_equal(got, rectangle_distance(a, b))
        out.append(got)
    # Touching and axis-aligned boxes, and a box against itself.
    sq = box_corners(np.array([0.0, 2.0, 0.0]), np.zeros(3), np.zeros(3), np.ones(3), np.ones(3))
    np.testing.assert_array_equal(
        rectangle_distance_pairs(sq, sq[[1, 0, 0]]), rectangle_distance(sq, sq[[1, 0, 0]])
    )
    assert (out[0] == 0).mean() > 0.05 and (out[1] > 0).mean() > 0.95
