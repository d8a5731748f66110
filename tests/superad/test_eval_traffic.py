"""`eval.traffic` reaches superad-eval: the scorer config of every evaluation and baseline, and the name
of the cached baseline files (scores under one traffic policy are never read back under another)."""

from __future__ import annotations

from types import SimpleNamespace

import pytest

from superad.config import load_config
from superad.evaluation import protocol
from superad_eval import Traffic


def test_default_is_navsim_v2s_choice() -> None:
    cfg = load_config("smoke", variant="bev")
    assert cfg.eval.traffic == "auto"
    assert protocol.scorer_config(cfg).traffic == Traffic.AUTO


def test_override_is_passed_to_the_scorer(monkeypatch: pytest.MonkeyPatch) -> None:
    cfg = load_config("smoke", variant="bev", overrides=["eval.traffic=log-replay"])
    seen = {}

    def fake_score_scenes(scenes, trajectories, **kwargs):
        seen.update(kwargs)
        return None

    monkeypatch.setattr(protocol, "score_scenes", fake_score_scenes)
    cache = SimpleNamespace(scoring_scenes=lambda split: {})
    protocol.evaluate_predictions(cfg, cache, "navhard", {})
    assert seen["config"].traffic == Traffic.LOG_REPLAY and seen["split"] is None


def test_baseline_files_are_kept_per_traffic_policy(tmp_path) -> None:
    # The file name also holds the split's number of scenes (here none).
    cache = SimpleNamespace(path=tmp_path / "cache", scoring_scenes=lambda split: {})
    paths = {
        t: protocol.baseline_cache_file(
            load_config("smoke", variant="bev", overrides=[f"eval.traffic={t}"]), cache, "navhard", "m"
        )
        for t in ("auto", "reactive", "log-replay")
    }
    assert len(set(paths.values())) == 3


def test_unknown_traffic_is_refused() -> None:
    with pytest.raises(ValueError, match="traffic"):
        load_config("smoke", variant="bev", overrides=["eval.traffic=sometimes"])
