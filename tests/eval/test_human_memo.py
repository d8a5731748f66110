"""The human's own metrics (the human filter's reference) are scored once per scene object and settings:
a second evaluation of the same scenes reuses them, gives the very numbers of an evaluation from scratch
(bit for bit, every token field), and under reactive traffic runs one traffic simulation less per
stage-1 scene."""

from __future__ import annotations

import copy

import numpy as np
import pytest
from tests.eval.reactive_golden import golden_scenes
from tests.eval.scoring_golden import perturbed_plan, token_numbers

import superad_eval.reactive_observation as reactive_observation
from superad_eval import ScorerConfig, Traffic, score_scenes


def _numbers(result) -> dict[str, object]:  # type: ignore[no-untyped-def]
    return {t: token_numbers(tr) for t, tr in result.tokens.items()}


@pytest.mark.parametrize("traffic", [Traffic.REACTIVE, Traffic.LOG_REPLAY])
def test_a_second_evaluation_reuses_the_human_and_gives_the_same_numbers(
    traffic: Traffic, monkeypatch: pytest.MonkeyPatch
) -> None:
    scenes = golden_scenes()
    stage_one = [t for t, s in scenes.items() if s.human_trajectory is not None and not s.synthetic]
    assert stage_one and len(stage_one) < len(scenes)  # both kinds of scene are exercised
    rng = np.random.default_rng(2)
    first = {t: perturbed_plan(s, rng) for t, s in scenes.items()}
    second = {t: perturbed_plan(s, rng) for t, s in scenes.items()}
    cfg = ScorerConfig(traffic=traffic)

    calls = {"n": 0}
    real = reactive_observation.simulate_idm_traffic

    def counting(*args, **kwargs):  # type: ignore[no-untyped-def]
        calls["n"] += 1
        return real(*args, **kwargs)

    monkeypatch.setattr(reactive_observation, "simulate_idm_traffic", counting)
    score_scenes(scenes, first, split="navtest", config=cfg)
    first_calls = calls["n"]
    calls["n"] = 0
    again = score_scenes(scenes, second, split="navtest", config=cfg)  # the human comes from the memo
    fresh = score_scenes(copy.deepcopy(scenes), second, split="navtest", config=cfg)  # new scene objects
    assert _numbers(again) == _numbers(fresh)
    assert any(tr.raw.human_metrics is not None for tr in again.tokens.values())
    if traffic == Traffic.REACTIVE:
        # First call: one simulation per scene plus one per stage-1 human; the memoised call: one per scene.
        assert first_calls == len(scenes) + len(stage_one)
        assert calls["n"] == len(scenes) + (len(scenes) + len(stage_one))  # `again`, then `fresh`
    else:
        assert first_calls == calls["n"] == 0


def test_other_settings_do_not_reuse_the_human() -> None:
    """The memo is keyed by every scorer field: the human scored under log replay is not the human under
    reactive traffic (its own traffic reacts to it)."""
    scenes = golden_scenes()
    plans = {t: perturbed_plan(s, np.random.default_rng(4)) for t, s in scenes.items()}
    score_scenes(scenes, plans, split="navtest", config=ScorerConfig(traffic=Traffic.LOG_REPLAY))
    reactive = ScorerConfig(traffic=Traffic.REACTIVE)
    got = score_scenes(scenes, plans, split="navtest", config=reactive)
    want = score_scenes(copy.deepcopy(scenes), plans, split="navtest", config=reactive)
    assert _numbers(got) == _numbers(want)
    humans = {t: tr.raw.human_metrics for t, tr in got.tokens.items() if tr.raw.human_metrics}
    logged = score_scenes(
        copy.deepcopy(scenes), plans, split="navtest", config=ScorerConfig(traffic=Traffic.LOG_REPLAY)
    )
    assert any(logged.tokens[t].raw.human_metrics != h for t, h in humans.items())
