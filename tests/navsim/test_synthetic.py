"""navhard two-stage over the fixture: stage-1 originals plus the synthetic stage-2 scenes that follow
them, paired by NAVSIM's rule and scored through superad-eval's two-stage aggregation."""

from pathlib import Path

import numpy as np
import pytest

from superad_eval import score_scenes
from superad_navsim.fixture import FIXTURE_SPLIT, SYNTHETIC_DIR, SYNTHETIC_OFFSETS, fixture_local_pose
from superad_navsim.scene_filter import read_scene_filter_yaml
from superad_navsim.scenes import NavsimPaths, load_scenes
from superad_navsim.scoring import to_scoring_scene
from superad_navsim.synthetic import load_synthetic_scenes


@pytest.fixture(scope="module")
def two_stage(navsim_root: Path, tmp_path_factory: pytest.TempPathFactory):
    paths = NavsimPaths.from_root(navsim_root)
    syn_dir = navsim_root / SYNTHETIC_DIR / FIXTURE_SPLIT
    syn_tokens = sorted(p.stem for p in syn_dir.glob("*.pkl"))
    yaml = tmp_path_factory.mktemp("filter") / "navhard_two_stage.yaml"
    yaml.write_text(
        "_target_: navsim.common.dataclasses.SceneFilter\nnum_history_frames: 4\nnum_future_frames: 8\n"
        "has_route: true\ninclude_synthetic_scenes: true\nsynthetic_scene_tokens:\n"
        + "".join(f"  - '{t}'\n" for t in syn_tokens)
    )
    flt = read_scene_filter_yaml(yaml)
    stage_one = load_scenes(paths, FIXTURE_SPLIT, flt)
    return stage_one, load_synthetic_scenes(syn_dir, flt, stage_one), flt


def test_stage_two_scenes_pair_with_the_stage_one_scene_they_follow(two_stage) -> None:
    stage_one, stage_two, _ = two_stage
    assert [len(s.frames) for s in stage_one] == [12]  # frames 0..11 of the 20-frame log
    assert len(stage_two) == len(SYNTHETIC_OFFSETS)
    for s, dy in zip(
        sorted(stage_two, key=lambda s: fixture_local_pose(s.current.ego_pose)[1]), sorted(SYNTHETIC_OFFSETS)
    ):
        assert (s.stage, s.parent_token) == (2, stage_one[0].token)
        # It starts where and when the stage-1 scene ends (frame 11: t = 5.5 s, local x = -35 m).
        assert s.current.timestamp_us == stage_one[0].frames[-1].timestamp_us
        assert np.allclose(fixture_local_pose(s.current.ego_pose), [-35.0, dy, 0.0], atol=1e-9)


def test_no_synthetic_scenes_unless_the_filter_asks(navsim_root: Path, two_stage) -> None:
    from dataclasses import replace

    stage_one, _, flt = two_stage
    off = replace(flt, include_synthetic_scenes=False)
    assert load_synthetic_scenes(navsim_root / SYNTHETIC_DIR / FIXTURE_SPLIT, off, stage_one) == []


def test_two_stage_aggregation_weights_stage_two_by_the_plan_endpoint(two_stage, fixture_map) -> None:
    stage_one, stage_two, _ = two_stage
    scenes = {s.token: to_scoring_scene(s, fixture_map) for s in stage_one + stage_two}
    s1 = scenes[stage_one[0].token]
    assert all((scenes[s.token].stage, scenes[s.token].parent_token) == (2, s1.token) for s in stage_two)
    # Stage 1 follows the logged (lane-following) trajectory; the centred stage-2 scene drives straight
    # on along its lane, the off-centre one veers off the road (DAC 0), so the weights decide S2.
    plans = {s1.token: s1.human_trajectory.poses}
    for s in stage_two:
        veer = 0.0 if abs(fixture_local_pose(s.current.ego_pose)[1]) < 1e-9 else 30.0
        plans[s.token] = np.array([[5.0 * (i + 1), veer * (i + 1) / 8, 0.0] for i in range(8)])
    result = score_scenes(scenes, plans, split="navhard")
    assert result.two_stage is not None and list(result.units) == [s1.token]
    assert {t: r.stage for t, r in result.tokens.items()} == {s1.token: 1, **{s.token: 2 for s in stage_two}}
    # Independent reference: the stage-1 plan (the logged trajectory) ends on the logged frame-11 pose,
    # so the stage-2 starts lie 0 and 0.5 m from it; NAVSIM's Gaussian weights exp(-d^2 / (2 * 0.1)).
    d = {s.token: abs(fixture_local_pose(s.current.ego_pose)[1]) for s in stage_two}
    w = {t: np.exp(-(v**2) / 0.2) for t, v in d.items()}
    total = sum(w.values())
    s2 = sum(w[t] / total * result.tokens[t].score for t in w)
    score1 = result.tokens[s1.token].score
    assert score1 == pytest.approx(1.0)
    assert sorted(result.tokens[t].score for t in w) == pytest.approx([0.0, 1.0])
    assert result.two_stage["stage_two"]["score"] == pytest.approx(s2, abs=1e-9)
    assert result.two_stage["combined"]["score"] == pytest.approx(score1 * s2, abs=1e-9)
    assert result.units[s1.token]["score"] == pytest.approx(score1 * s2, abs=1e-9)


def test_stage_two_scene_sample_is_refused_not_half_built(two_stage, fixture_map) -> None:
    from superad_navsim.sample import to_scene_sample

    _, stage_two, _ = two_stage
    with pytest.raises(ValueError, match="stage-2 synthetic"):
        to_scene_sample(stage_two[0], fixture_map, "navhard")
