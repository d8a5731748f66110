"""The metric table: NAVSIM's formulas from the rows, and a toy metric added from this file alone."""

from __future__ import annotations

import math

import numpy as np
import pytest

from superad_eval import (
    DEFAULT_METRICS,
    Metric,
    ProposalContext,
    Protocol,
    Role,
    ScorerConfig,
    Stage,
)
from superad_eval.evaluate import score_scenes
from superad_eval.handbuilt import demo_scenes, straight_road_scene, straight_trajectory
from superad_eval.simulation import X

XP_SCALE = 40.0


def x_progress(ctx: ProposalContext) -> np.ndarray:
    """Toy metric: metres travelled along global +x over the horizon, over 40 m, clipped to [0, 1]."""
    return np.clip((ctx.states[:, -1, X] - ctx.states[:, 0, X]) / XP_SCALE, 0.0, 1.0)


XP = Metric("xp", "XP", Role.WEIGHTED, frozenset({Protocol.EPDMS}), compute=x_progress, weight=3.0)


def test_default_table_is_navsims_formulas() -> None:
    rng = np.random.default_rng(0)
    m = {
        k: float(v)
        for k, v in zip(("nc", "dac", "ddc", "tlc", "ep", "ttc", "lk", "hc", "ec", "c"), rng.random(10))
    }
    v2, v1 = Protocol.EPDMS, Protocol.PDMS
    mult2 = m["nc"] * m["dac"] * m["ddc"] * m["tlc"]
    w2 = (5 * m["ep"] + 5 * m["ttc"] + 2 * m["lk"] + 2 * m["hc"] + 2 * m["ec"]) / 16
    assert DEFAULT_METRICS.score(m, v2) == pytest.approx(mult2 * w2)
    # A token without a partner frame drops EC from the weights (/14).
    no_ec = {**m, "ec": math.nan}
    assert DEFAULT_METRICS.score(no_ec, v2) == pytest.approx(
        mult2 * (5 * m["ep"] + 5 * m["ttc"] + 2 * m["lk"] + 2 * m["hc"]) / 14
    )
    w1 = (5 * m["ep"] + 5 * m["ttc"] + 2 * m["c"]) / 12  # v1 DDC has weight 0
    assert DEFAULT_METRICS.score(m, v1) == pytest.approx(m["nc"] * m["dac"] * w1)
    assert DEFAULT_METRICS.columns(v2) == ("NC", "DAC", "DDC", "TLC", "EP", "TTC", "LK", "HC", "EC", "EPDMS")
    assert DEFAULT_METRICS.columns(v1) == ("NC", "DAC", "EP", "TTC", "C", "PDMS")
    assert DEFAULT_METRICS.scene_keys(v1) == ("nc", "dac", "ep", "ttc", "c", "ddc")
    assert DEFAULT_METRICS.human_filtered(v2) == ("nc", "dac", "ddc", "tlc", "ep", "ttc", "lk", "hc")


def test_bad_rows_and_sets_are_rejected() -> None:
    with pytest.raises(ValueError, match="'xp'.*need `compute`"):
        Metric("xp", "XP", Role.WEIGHTED, frozenset({Protocol.EPDMS}), weight=1.0)
    with pytest.raises(ValueError, match="multiplier is a PROPOSAL metric with weight 0"):
        Metric("xp", "XP", Role.MULTIPLIER, frozenset({Protocol.EPDMS}), compute=x_progress, weight=1.0)
    with pytest.raises(ValueError, match="'score': the key is reserved"):
        Metric("score", "S", Role.WEIGHTED, {"epdms"}, compute=x_progress)
    assert Metric("xp", "XP", "weighted", {"epdms"}, compute=x_progress) == Metric(
        "xp", "XP", Role.WEIGHTED, frozenset({Protocol.EPDMS}), compute=x_progress
    )
    with pytest.raises(ValueError, match="epdms has key 'ttc' twice"):
        DEFAULT_METRICS.with_metric(
            Metric("ttc", "TTC2", Role.WEIGHTED, frozenset(Protocol), compute=x_progress)
        )
    with pytest.raises(ValueError, match="'EPDMS' is the epdms score column"):
        DEFAULT_METRICS.with_metric(
            Metric("e", "EPDMS", Role.WEIGHTED, frozenset(Protocol), compute=x_progress)
        )
    with pytest.raises(ValueError, match="more than one history metric"):
        DEFAULT_METRICS.with_metric(
            Metric("hc2", "HC2", Role.WEIGHTED, frozenset(Protocol), stage=Stage.HISTORY)
        )


def _scenes() -> dict:
    # Straight road heading +x; the ego creeps, cruises or is fast, and two consecutive frames pair for EC.
    return {
        "slow": straight_road_scene("slow", ego_speed=2.0, timestamp_s=100.0),
        "fast": straight_road_scene("fast", ego_speed=12.0, timestamp_s=100.5, previous_token="slow"),
        "other": straight_road_scene("other", ego_speed=8.0, log_name="log-1"),
    }


@pytest.mark.parametrize("workers", [1, 2])
def test_toy_metric_from_this_file_runs_end_to_end(workers: int) -> None:
    cfg = ScorerConfig(metric_set=DEFAULT_METRICS.with_metric(XP))
    scenes = _scenes()
    preds = {
        "slow": straight_trajectory(2.0),
        "fast": straight_trajectory(12.0),
        "other": straight_trajectory(8.0),
    }
    res = score_scenes(scenes, preds, config=cfg, workers=workers)
    for t, r in res.tokens.items():
        states = r.raw.states
        want = min(max((states[-1, X] - states[0, X]) / XP_SCALE, 0.0), 1.0)
        assert r.metrics["xp"] == pytest.approx(want)
        m = r.metrics
        mult = m["nc"] * m["dac"] * m["ddc"] * m["tlc"]
        num = 5 * m["ep"] + 5 * m["ttc"] + 2 * m["lk"] + 2 * m["hc"] + 3 * m["xp"]
        den = 17.0
        if not math.isnan(m["ec"]):
            num, den = num + 2 * m["ec"], den + 2
        assert r.score == pytest.approx(mult * num / den), t
    # The slow creep (~8 m) scores less on XP than the fast run (40 m+); EC paired "fast" with "slow".
    assert res.tokens["slow"].metrics["xp"] < 0.5 < res.tokens["fast"].metrics["xp"] == 1.0
    assert not math.isnan(res.tokens["fast"].metrics["ec"]) and math.isnan(res.tokens["other"].metrics["ec"])
    # Results tables and aggregates carry the new column, before the score.
    table = res.per_scene_table()
    assert table.columns[-3:] == ("EC", "XP", "EPDMS")
    assert table.column("XP") == pytest.approx([res.tokens[t].metrics["xp"] for t in table.column("token")])
    assert res.aggregate["xp"] == pytest.approx(np.mean([r.metrics["xp"] for r in res.tokens.values()]))
    assert res.summary_table().column("XP")[0] == pytest.approx(res.aggregate["xp"])
    assert res.headline()["XP"] == pytest.approx(res.aggregate["xp"])


def test_a_weight_zero_toy_metric_adds_a_column_and_changes_no_score() -> None:
    scenes = demo_scenes(4, seed=2, n_agents=10)
    preds = {t: straight_trajectory(6.0) for t in scenes}
    base = score_scenes(scenes, preds)
    zero = Metric("xp", "XP", Role.WEIGHTED, frozenset({Protocol.EPDMS}), compute=x_progress)
    res = score_scenes(scenes, preds, config=ScorerConfig(metric_set=DEFAULT_METRICS.with_metric(zero)))
    for t in scenes:
        assert res.tokens[t].score == base.tokens[t].score
        rest = {k: v for k, v in res.tokens[t].metrics.items() if k != "xp"}
        assert rest == pytest.approx(base.tokens[t].metrics, nan_ok=True)
        assert 0.0 <= res.tokens[t].metrics["xp"] <= 1.0
    assert "xp" not in base.tokens["demo-00000"].metrics


def goes_far(ctx: ProposalContext) -> np.ndarray:
    """Toy gate: 1 if the proposal travels more than 20 m along +x, else 0."""
    return ((ctx.states[:, -1, X] - ctx.states[:, 0, X]) > 20.0).astype(float)


def test_a_human_filtered_toy_multiplier_is_reset_where_the_human_fails_it_too() -> None:
    gate = Metric(
        "far", "FAR", Role.MULTIPLIER, frozenset({Protocol.EPDMS}), compute=goes_far, human_filtered=True
    )
    cfg = ScorerConfig(metric_set=DEFAULT_METRICS.with_metric(gate))
    creeping_human = straight_road_scene("a", ego_speed=2.0)  # the logged expert also drives only ~8 m
    fast_human = straight_road_scene("b", ego_speed=2.0, human_trajectory=straight_trajectory(10.0))
    pred = straight_trajectory(2.0)
    for scene, filtered in ((creeping_human, True), (fast_human, False)):
        on = score_scenes({scene.token: scene}, {scene.token: pred}, config=cfg).tokens[scene.token]
        off = score_scenes({scene.token: scene}, {scene.token: pred}, config=cfg, human_filter=False)
        assert on.raw.raw_metrics["far"] == 0.0 and off.tokens[scene.token].score == 0.0
        assert on.metrics["far"] == (1.0 if filtered else 0.0)
        assert (on.score > 0.0) == filtered
