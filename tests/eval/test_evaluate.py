"""End-to-end scoring: human filter, invariance, one- and two-stage aggregation, errors and the CLI."""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path

import numpy as np
import pytest

from superad_eval import Trajectory, save_predictions, save_scoring_scenes
from superad_eval.cli import main
from superad_eval.evaluate import run_baseline, score_scenes, stage_two_weights, two_stage_groups
from superad_eval.handbuilt import (
    ObjectSpec,
    demo_scenes,
    straight_poses,
    straight_road_scene,
    straight_trajectory,
    transform_scene,
)
from superad_eval.results import ResultsTable
from superad_eval.scene_evaluator import SceneEvaluator

V2 = ("nc", "dac", "ddc", "tlc", "ep", "ttc", "lk", "hc")


# ---------------------------------------------------------------- human filter


def test_human_filter_resets_metrics_the_human_also_fails() -> None:
    # Both the agent and the human (straight at 10 m/s) run the red light at x in [30, 50].
    scene = straight_road_scene(intersection_x=(30.0, 50.0), red_light_frames=range(9))
    traj = straight_trajectory(10.0)
    on = SceneEvaluator(scene).evaluate(traj)
    off = SceneEvaluator(scene, human_filter=False).evaluate(traj)
    assert on.human_metrics is not None and on.human_metrics["tlc"] == 0.0
    assert off.metrics["tlc"] == 0.0 and on.raw_metrics["tlc"] == 0.0
    assert on.metrics["tlc"] == 1.0
    assert off.human_metrics is None
    res_on = score_scenes({scene.token: scene}, {scene.token: traj})
    res_off = score_scenes({scene.token: scene}, {scene.token: traj}, human_filter=False)
    assert res_off.score == 0.0
    assert res_on.score == pytest.approx((5 * on.metrics["ep"] + 5 + 2 + 2) / 14)


def test_human_filter_ignores_partial_failures_and_synthetic_scenes() -> None:
    cone = ObjectSpec("cone", "traffic_cone", 30.0, 0.0, length=0.5, width=0.5)
    scene = straight_road_scene(objects=[cone])
    r = SceneEvaluator(scene).evaluate(straight_trajectory(10.0))
    assert r.human_metrics["nc"] == 0.5 and r.metrics["nc"] == 0.5  # 0.5 never triggers the filter
    red = straight_road_scene(
        intersection_x=(30.0, 50.0), red_light_frames=range(9), stage=2, parent_token="p"
    )
    r2 = SceneEvaluator(red).evaluate(straight_trajectory(10.0))
    assert r2.human_metrics is None and r2.metrics["tlc"] == 0.0


def test_human_filter_head_on_collision_both_fail() -> None:
    car = ObjectSpec("car", "vehicle", 40.0, 0.0, heading=np.pi, vx=-10.0)
    scene = straight_road_scene(objects=[car])
    r = SceneEvaluator(scene).evaluate(straight_trajectory(10.0))
    assert r.raw_metrics["nc"] == 0.0 and r.raw_metrics["ttc"] == 0.0
    assert r.metrics["nc"] == 1.0 and r.metrics["ttc"] == 1.0


# ---------------------------------------------------------------- invariance


def _swerve() -> Trajectory:
    t = np.arange(1, 9) * 0.5
    return Trajectory(np.stack([9 * t, 1.5 * np.sin(t), 0.15 * np.cos(t)], axis=1))


@pytest.mark.parametrize(("angle", "offset"), [(0.7, (1234.5, -987.6)), (-2.9, (-50.0, 3.0))])
def test_scores_invariant_to_rotating_and_translating_the_world(
    angle: float, offset: tuple[float, float]
) -> None:
    objects = [
        ObjectSpec("lead", "vehicle", 35.0, 0.1, vx=4.0),
        ObjectSpec("onc", "vehicle", 80.0, 4.0, heading=np.pi, vx=-9.0),
        ObjectSpec("cone", "traffic_cone", 20.0, 2.3, length=0.4, width=0.4),
        ObjectSpec("ped", "pedestrian", 15.0, -3.0, vy=0.5, length=0.6, width=0.6),
    ]
    base = straight_road_scene(objects=objects, intersection_x=(45.0, 60.0), red_light_frames=[6, 7, 8])
    moved = transform_scene(base, angle, offset)
    assert not np.allclose(moved.ego_state[:2], base.ego_state[:2])
    ev_a, ev_b = SceneEvaluator(base), SceneEvaluator(moved)
    for traj in (straight_trajectory(10.0), straight_trajectory(6.0, lateral=1.0), _swerve(), None):
        if traj is None:
            ta, tb = ev_a.pdm_closed_trajectory(), ev_b.pdm_closed_trajectory()
            np.testing.assert_allclose(ta.poses, tb.poses, atol=1e-6)
        else:
            ta = tb = traj
        a, b = ev_a.evaluate(ta), ev_b.evaluate(tb)
        for k in V2:
            assert a.metrics[k] == pytest.approx(b.metrics[k], abs=1e-6), k
        assert a.progress == pytest.approx(b.progress, abs=1e-6)


# ---------------------------------------------------------------- aggregation


def test_one_stage_ec_pairing_and_denominator() -> None:
    scenes = {
        "a0": straight_road_scene("a0", log_name="A", timestamp_s=10.0),
        "a1": straight_road_scene("a1", log_name="A", timestamp_s=10.5),
        "a2": straight_road_scene("a2", log_name="A", timestamp_s=11.5),  # 1 s gap: no pair
        "b0": straight_road_scene("b0", log_name="B", timestamp_s=10.25),  # another log
    }
    steady = straight_trajectory(10.0)
    t = np.arange(1, 9) * 0.5
    braking = Trajectory(np.stack([10 * t - 1.2 * t**2, 0 * t, 0 * t], axis=1))
    res = score_scenes(scenes, {"a0": steady, "a1": braking, "a2": steady, "b0": steady})
    ec = {k: r.metrics["ec"] for k, r in res.tokens.items()}
    assert math.isnan(ec["a0"]) and math.isnan(ec["a2"]) and math.isnan(ec["b0"])
    assert ec["a1"] == 0.0  # braking now vs. steady 0.5 s earlier: |a| differs by ~2.4 m/s^2
    for k, r in res.tokens.items():
        m = r.metrics
        mult = m["nc"] * m["dac"] * m["ddc"] * m["tlc"]
        if math.isnan(m["ec"]):
            expect = mult * (5 * m["ep"] + 5 * m["ttc"] + 2 * m["lk"] + 2 * m["hc"]) / 14
        else:
            expect = mult * (5 * m["ep"] + 5 * m["ttc"] + 2 * m["lk"] + 2 * m["hc"] + 2 * m["ec"]) / 16
        assert r.score == pytest.approx(expect), k
    assert res.score == pytest.approx(np.mean([r.score for r in res.tokens.values()]))
    same = score_scenes(scenes, {k: steady for k in scenes})
    assert same.tokens["a1"].metrics["ec"] == 1.0


def test_stage_two_gaussian_weights_and_uniform_fallback() -> None:
    w = stage_two_weights(np.zeros(2), np.array([[0.0, 0.0], [1.0, 0.0], [0.5, 0.0]]))
    raw = np.array([1.0, math.exp(-1 / 0.2), math.exp(-0.25 / 0.2)])
    np.testing.assert_allclose(w, raw / raw.sum())
    far = stage_two_weights(np.zeros(2), np.array([[10.0, 0.0], [0.0, 12.0]]))
    np.testing.assert_allclose(far, [0.5, 0.5])


def _two_stage_scenes() -> dict[str, object]:
    s = {
        "orig": straight_road_scene("orig", log_name="L", timestamp_s=20.0, previous_token="prev"),
        "prev": straight_road_scene("prev", log_name="L", timestamp_s=19.5),
    }
    # Stage-2 scenes start where 4 s plans ended (about 40 m ahead for 10 m/s).
    for k, x0 in enumerate((40.0, 41.0, 60.0)):
        ego = np.array([x0, 0.0, 0.0, 10.0, 0.0, 0.0, 0.0])
        past = np.array([[x0 - 10 * d, 0, 0, 10, 0, 0, 0] for d in (1.5, 1.0, 0.5, 0.0)])
        for side, t0, parent in (("n", 24.0, "orig"), ("p", 23.5, "prev")):
            tok = f"s2{side}{k}"
            s[tok] = straight_road_scene(
                tok,
                log_name="L",
                timestamp_s=t0,
                stage=2,
                parent_token=parent,
                previous_token=f"s2p{k}" if side == "n" else "",
                ego_state=ego if side == "n" else ego - np.array([5.0, 0, 0, 0, 0, 0, 0]),
                past_ego_states=past if side == "n" else past - np.array([5.0, 0, 0, 0, 0, 0, 0]),
                human_trajectory=None,
            )
    return s


def test_two_stage_groups_and_combination() -> None:
    scenes = _two_stage_scenes()
    groups = two_stage_groups(scenes, list(scenes))
    assert len(groups) == 1 and groups[0].orig == "orig" and groups[0].prev == "prev"
    assert sorted(groups[0].pairs) == [("s2n0", "s2p0"), ("s2n1", "s2p1"), ("s2n2", "s2p2")]
    preds = {k: straight_trajectory(10.0) for k in scenes}
    preds["s2n2"] = straight_trajectory(10.0, lateral=-3.0)  # drives off the road: score 0
    res = score_scenes(scenes, preds, split="navhard")
    assert res.two_stage is not None
    sc = {k: r.score for k, r in res.tokens.items()}
    assert sc["s2n2"] == 0.0
    end_now = res.tokens["orig"].raw.endpoint
    np.testing.assert_allclose(end_now, [40.0, 0.0])
    w_now = stage_two_weights(end_now, np.array([[40.0, 0], [41.0, 0], [60.0, 0]]))
    w_prev = stage_two_weights(res.tokens["prev"].raw.endpoint, np.array([[35.0, 0], [36.0, 0], [55.0, 0]]))
    s2_now = sum(w * sc[f"s2n{k}"] for k, w in enumerate(w_now))
    s2_prev = sum(w * sc[f"s2p{k}"] for k, w in enumerate(w_prev))
    expect = 0.5 * (sc["orig"] * s2_now + sc["prev"] * s2_prev)
    assert res.score == pytest.approx(expect)
    assert res.two_stage["combined"]["score"] == pytest.approx(expect)
    # EC is shared within each (now, prev) pair.
    assert res.tokens["orig"].metrics["ec"] == res.tokens["prev"].metrics["ec"]
    assert res.tokens["s2n1"].metrics["ec"] == res.tokens["s2p1"].metrics["ec"]


def test_navsafe_aggregation_follows_the_data() -> None:
    """navsafe is two-stage on NAVSIM but one-stage in the procedural world: the scenes decide."""
    two = _two_stage_scenes()
    preds = {k: straight_trajectory(10.0) for k in two}
    preds["s2n2"] = straight_trajectory(10.0, lateral=-3.0)
    assert score_scenes(two, preds, split="navsafe").score == pytest.approx(
        score_scenes(two, preds, split="navhard").score
    )
    one = {k: v for k, v in two.items() if v.stage == 1}
    one_preds = {k: preds[k] for k in one}
    res = score_scenes(one, one_preds, split="navsafe")
    assert res.two_stage is None
    assert res.score == pytest.approx(score_scenes(one, one_preds, split="navtest").score)


# ---------------------------------------------------------------- errors


def test_unknown_token_nan_and_wrong_pose_count_are_rejected() -> None:
    scene = straight_road_scene("tok")
    with pytest.raises(ValueError, match="unknown scene tokens.*'nope'"):
        score_scenes({"tok": scene}, {"nope": straight_trajectory(5.0)})
    bad = straight_poses(5.0, steps=9, dt=0.5)[1:].copy()
    bad[4, 0] = np.nan
    with pytest.raises(ValueError, match="token 'tok'.*non-finite"):
        score_scenes({"tok": scene}, {"tok": bad})
    with pytest.raises(ValueError, match="token 'tok'.*8 poses"):
        score_scenes({"tok": scene}, {"tok": np.zeros((6, 3))})
    with pytest.raises(ValueError, match="unknown agent"):
        run_baseline("teleport", {"tok": scene})


def test_pdms_v1_end_to_end() -> None:
    scene = straight_road_scene(num_frames=11)
    res = score_scenes({scene.token: scene}, {scene.token: straight_trajectory(10.0)}, protocol="pdms")
    m = res.tokens[scene.token].metrics
    assert set(m) == {"nc", "dac", "ep", "ttc", "c", "ddc"}
    assert res.score == pytest.approx(m["nc"] * m["dac"] * (5 * m["ep"] + 5 * m["ttc"] + 2 * m["c"]) / 12)
    assert res.columns()[-1] == "PDMS"


# ---------------------------------------------------------------- baselines, workers, CLI


def test_baselines_and_worker_processes_agree() -> None:
    scenes = demo_scenes(4, seed=3, n_agents=12)
    one = run_baseline("constant_velocity", scenes)
    two = run_baseline("constant_velocity", scenes, workers=2)
    assert [r.score for r in one.tokens.values()] == [r.score for r in two.tokens.values()]
    pdm = run_baseline("pdm_closed", scenes)
    human = run_baseline("human", scenes)
    for res in (one, pdm, human):
        assert 0.0 <= res.score <= 1.0 and len(res.tokens) == 4
    # PDM-Closed is its own EP reference: its EP is ~1 everywhere.
    assert min(r.metrics["ep"] for r in pdm.tokens.values()) > 0.98


def test_cli_score_and_baseline(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    scenes = demo_scenes(4, seed=1, n_agents=8)
    save_scoring_scenes(tmp_path / "cache" / "scoring" / "part.npz", scenes)
    preds = {t: straight_trajectory(8.0) for t in scenes}
    save_predictions(tmp_path / "preds.npz", preds)
    rc = main(
        [
            "score", "--scenes", str(tmp_path / "cache"), "--predictions", str(tmp_path / "preds.npz"),
            "--split", "navtest", "--out", str(tmp_path / "res.csv"), "--summary", str(tmp_path / "sum.md"),
            "--quiet",
        ]
    )  # fmt: skip
    assert rc == 0
    out = capsys.readouterr().out
    assert "EPDMS" in out and "all" in out
    table = ResultsTable.read_csv(tmp_path / "res.csv")
    assert table.columns[:4] == ("token", "log_name", "scenario_type", "stage")
    assert table.columns[4:] == ("NC", "DAC", "DDC", "TLC", "EP", "TTC", "LK", "HC", "EC", "EPDMS")
    assert sorted(table.column("token")) == sorted(scenes)
    direct = score_scenes(scenes, preds)
    assert table.column("EPDMS") == pytest.approx([direct.tokens[t].score for t in table.column("token")])
    assert (tmp_path / "sum.md").read_text().startswith("| subset | count | NC |")
    rc = main(
        [
            "baseline",
            "--agent",
            "human",
            "--scenes",
            str(tmp_path / "cache"),
            "--out",
            str(tmp_path / "b.csv"),
            "--quiet",
        ]
    )
    assert rc == 0
    assert len(ResultsTable.read_csv(tmp_path / "b.csv").rows) == 4
    # Unknown tokens: a clear error and exit status 2.
    save_predictions(tmp_path / "bad.npz", {"ghost": straight_trajectory(1.0)})
    rc = main(
        [
            "score",
            "--scenes",
            str(tmp_path / "cache"),
            "--predictions",
            str(tmp_path / "bad.npz"),
            "--out",
            str(tmp_path / "x.csv"),
        ]
    )
    assert rc == 2
    assert "ghost" in capsys.readouterr().err


def test_attached_pdm_references_round_trip_and_give_identical_scores(tmp_path: Path) -> None:
    from superad_eval import attach_pdm_references, load_scoring_scenes

    scenes = demo_scenes(3, seed=5, n_agents=10)
    with_ref = attach_pdm_references(scenes)
    assert all(s.pdm_reference.poses.shape == (51, 3) for s in with_ref.values())
    save_scoring_scenes(tmp_path / "s.npz", with_ref)
    back = load_scoring_scenes(tmp_path / "s.npz")
    for t in scenes:
        np.testing.assert_array_equal(back[t].pdm_reference.poses, with_ref[t].pdm_reference.poses)
        assert back[t].pdm_reference.settings_key == with_ref[t].pdm_reference.settings_key
    a, b = run_baseline("constant_velocity", scenes), run_baseline("constant_velocity", back)
    assert [r.score for r in a.tokens.values()] == [r.score for r in b.tokens.values()]
    with pytest.raises(TypeError, match="pdm_reference"):
        dataclasses.replace(scenes["demo-00000"], pdm_reference=np.zeros((51, 3)))


def test_batched_evaluation_equals_one_scene_at_a_time() -> None:
    from superad_eval.scene_evaluator import evaluate_batch

    scenes = demo_scenes(5, seed=7, n_agents=20)
    trajs = [
        straight_trajectory(7.0),
        straight_trajectory(9.0, 0.5),
        _swerve(),
        straight_trajectory(3.0),
        _swerve(),
    ]
    single = [SceneEvaluator(s).evaluate(t) for s, t in zip(scenes.values(), trajs)]
    batch = evaluate_batch([SceneEvaluator(s) for s in scenes.values()], trajs)
    for a, b in zip(single, batch):
        assert a.token == b.token
        for k in V2:
            assert a.metrics[k] == pytest.approx(b.metrics[k], abs=1e-9), (a.token, k)
        np.testing.assert_allclose(a.states, b.states, atol=1e-9)


def test_two_stage_group_without_prev_side_uses_now_side_only() -> None:
    scenes = {k: v for k, v in _two_stage_scenes().items() if not k.startswith("s2p")}
    scenes = {
        k: (dataclasses.replace(v, previous_token="") if k.startswith("s2n") else v)
        for k, v in scenes.items()
    }
    groups = two_stage_groups(scenes, list(scenes))
    assert (
        len(groups) == 1 and groups[0].pairs == () and sorted(groups[0].now_only) == ["s2n0", "s2n1", "s2n2"]
    )
    res = score_scenes(scenes, {k: straight_trajectory(10.0) for k in scenes}, split="navhard")
    sc = {k: r.score for k, r in res.tokens.items()}
    w = stage_two_weights(res.tokens["orig"].raw.endpoint, np.array([[40.0, 0], [41.0, 0], [60.0, 0]]))
    assert res.score == pytest.approx(sc["orig"] * sum(wi * sc[f"s2n{k}"] for k, wi in enumerate(w)))
    assert res.two_stage["combined"]["groups_without_prev_side"] == 1.0
    assert not math.isnan(res.tokens["orig"].metrics["ec"])  # the stage-1 pair still has its EC
    assert math.isnan(res.tokens["s2n0"].metrics["ec"])


def test_end_to_end_hard_braking_fails_hc_and_stopped_ego_is_not_at_fault() -> None:
    # 15 m/s, then a plan that stops within ~1 s: the LQR asks for about -13 m/s^2, far past -4.05.
    scene = straight_road_scene(ego_speed=15.0)
    stop = Trajectory(
        np.stack([np.minimum(np.arange(1, 9) * 0.5, 1.0) * 7.5, np.zeros(8), np.zeros(8)], axis=1)
    )
    r = SceneEvaluator(scene).evaluate(stop)
    assert r.states[:, 5].min() < -4.05
    assert r.metrics["hc"] == 0.0
    assert SceneEvaluator(scene).evaluate(straight_trajectory(15.0)).metrics["hc"] == 1.0
    # Standing still while a car drives into the ego from behind: NC stays 1 through the whole pipeline.
    follower = ObjectSpec("car", "vehicle", -15.0, 0.0, vx=8.0)
    parked = straight_road_scene(objects=[follower], ego_speed=0.0)
    r = SceneEvaluator(parked).evaluate(straight_trajectory(0.0))
    assert r.raw_metrics["nc"] == 1.0
    assert np.abs(r.states[:, 3]).max() < 1e-9


def test_repeated_calls_reuse_pdm_closed_references(monkeypatch: pytest.MonkeyPatch) -> None:
    import superad_eval.scene_evaluator as se
    from superad_eval.evaluate import _REFERENCE_MEMO

    scenes = demo_scenes(3, seed=9, n_agents=10)
    preds = {t: straight_trajectory(8.0) for t in scenes}
    first = score_scenes(scenes, preds)
    assert all(s in _REFERENCE_MEMO for s in scenes.values())
    planned: list[str] = []
    orig = se.pdm_closed_candidates_batch
    monkeypatch.setattr(
        se,
        "pdm_closed_candidates_batch",
        lambda batch, *a, **k: planned.extend(s.token for s in batch) or orig(batch, *a, **k),
    )
    second = score_scenes(scenes, preds)
    assert planned == []  # nothing re-planned
    assert [r.score for r in first.tokens.values()] == [r.score for r in second.tokens.values()]
    # Other planner settings do not reuse the memo; fresh scene objects neither.
    from superad_eval.config import ScorerConfig, SimulatorConfig

    score_scenes(scenes, preds, config=ScorerConfig(simulator=SimulatorConfig(jerk_penalty=2e-4)))
    assert sorted(planned) == sorted(scenes)
    planned.clear()
    fresh = {t: dataclasses.replace(s) for t, s in scenes.items()}
    score_scenes(fresh, preds)
    assert sorted(planned) == sorted(scenes)


def _renamed(scenes: dict[str, object], prefix: str) -> dict[str, object]:
    """A copy of a two-stage group with every token (and link to one) prefixed: a second, distinct group."""

    def name(token: str) -> str:
        return f"{prefix}{token}" if token else ""

    return {
        name(k): dataclasses.replace(
            s,
            token=name(s.token),
            parent_token=name(s.parent_token),
            previous_token=name(s.previous_token),
            log_name=f"{prefix}{s.log_name}",
        )
        for k, s in scenes.items()
    }


def test_units_are_tokens_one_stage_and_groups_two_stage() -> None:
    """The bootstrap's test units: a two-stage group is one unit (its combined G), never its tokens."""
    first, second = _two_stage_scenes(), _renamed(_two_stage_scenes(), "b_")
    scenes = {**first, **second}
    preds = {k: straight_trajectory(10.0) for k in scenes}
    preds["s2n2"] = straight_trajectory(10.0, lateral=-3.0)  # only the first group loses a stage-2 scene
    res = score_scenes(scenes, preds, split="navhard")
    assert sorted(res.units) == ["b_orig", "orig"]
    alone = score_scenes(first, {k: preds[k] for k in first}, split="navhard")
    assert res.units["orig"]["score"] == pytest.approx(alone.score)
    assert res.units["b_orig"]["score"] > res.units["orig"]["score"]
    assert res.score == pytest.approx(np.mean([u["score"] for u in res.units.values()]))
    for key in V2:
        assert res.aggregate[key] == pytest.approx(np.nanmean([u[key] for u in res.units.values()]))
    table = res.unit_table()
    assert table.columns[0] == "unit" and table.columns[-1] == "EPDMS" and len(table.rows) == 2
    one = {k: v for k, v in scenes.items() if v.stage == 1}
    flat = score_scenes(one, {k: preds[k] for k in one}, split="navtest")
    assert sorted(flat.units) == sorted(one)
    assert {k: u["score"] for k, u in flat.units.items()} == {k: r.score for k, r in flat.tokens.items()}
