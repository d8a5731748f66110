"""`expert_scene` is `generate_scene` without sensors: the same scoring scene and expert plan."""

from __future__ import annotations

import numpy as np
import pytest

from superad_eval.io import load_scoring_scenes, save_scoring_scenes
from superad_scenes import profile
from superad_scenes.generate import expert_scene, generate_scene


@pytest.mark.parametrize(("split", "index"), [("navtest", 1), ("navhard", 1), ("navhard", 2), ("navsafe", 0)])
def test_expert_scene_equals_generate_scene(split: str, index: int, tmp_path) -> None:
    cfg = profile("smoke")
    sample, scoring = generate_scene(split, index, 0, cfg)
    fast = expert_scene(split, index, 0, cfg)
    np.testing.assert_array_equal(fast.trajectory, sample.trajectory)
    np.testing.assert_array_equal(fast.lane_follow, sample.lane_follow)
    a, b = tmp_path / "a.npz", tmp_path / "b.npz"
    save_scoring_scenes(a, [scoring])
    save_scoring_scenes(b, [fast.scoring])
    assert a.read_bytes() == b.read_bytes()
    assert list(load_scoring_scenes(b)) == [sample.token]
