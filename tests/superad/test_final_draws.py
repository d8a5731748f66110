"""evaluate_splits: draws that repeat the same plans are scored once, and the means are unchanged."""

from __future__ import annotations

import warnings
from types import SimpleNamespace

import numpy as np
import pytest

import superad.evaluation.final as final
from superad.config import load_config
from superad.evaluation.inference import SplitPredictions
from superad_eval.agents import constant_velocity_trajectory
from superad_eval.evaluate import score_scenes
from superad_eval.handbuilt import demo_scenes

SCENES = demo_scenes(n=4, n_agents=6)


class CountingScorer:
    """Scores hand-built scenes with superad-eval and counts the scorings."""

    def __init__(self) -> None:
        self.calls = 0

    def evaluate(self, split, trajectories):  # noqa: ANN001, ANN201 - the SplitScorer interface
        self.calls += 1
        return score_scenes(SCENES, trajectories, human_filter=False)

    def baselines(self, split):  # noqa: ANN001, ANN201
        return {}


def plans(offset: float) -> dict[str, np.ndarray]:
    out = {}
    for token, scene in SCENES.items():
        poses = np.asarray(constant_velocity_trajectory(scene).poses, dtype=np.float32).copy()
        poses[:, 1] += offset  # a lateral shift changes DAC / progress, so draws really differ
        out[token] = poses
    return out


def run_draws(monkeypatch: pytest.MonkeyPatch, draws: list[dict[str, np.ndarray]]):  # noqa: ANN201
    cfg = load_config(
        "smoke", variant="bev", overrides=[f"eval.inference_draws={len(draws)}", "eval.num_pictures=0"]
    )
    plans_by_draw = draws
    monkeypatch.setattr(
        final,
        "predict_split_draws",
        lambda *a, draws, **k: [
            SplitPredictions(trajectories=plans_by_draw[d], perception={}) for d in draws
        ],
    )
    scorer = CountingScorer()
    module = SimpleNamespace(cfg=cfg, model=None)
    datamodule = SimpleNamespace(dataset=lambda split: None)
    metrics, _, _, units, _ = final.evaluate_splits(module, datamodule, scorer, ("navtest",))
    return metrics, units["navtest"], scorer.calls


def test_identical_draws_are_scored_once_with_the_same_means(monkeypatch: pytest.MonkeyPatch) -> None:
    one, units_one, calls_one = run_draws(monkeypatch, [plans(0.0)])
    three, units_three, calls_three = run_draws(monkeypatch, [plans(0.0), plans(0.0), plans(0.0)])
    assert (calls_one, calls_three) == (1, 1)
    # Exactly what scoring each of the three identical draws and averaging gives (a mean of three equal
    # floats may differ from the float in its last bit, so compare with that mean, not with one draw).
    assert three == {k: float(np.mean([v, v, v])) for k, v in one.items()}
    numeric = units_one.drop(columns="unit").to_numpy(dtype=float)
    assert list(units_three["unit"]) == list(units_one["unit"])
    with np.errstate(invalid="ignore"), warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)  # EC is NaN for unpaired tokens in every draw
        expected = np.nanmean(np.stack([numeric] * 3), axis=0)
    np.testing.assert_array_equal(units_three.drop(columns="unit").to_numpy(dtype=float), expected)


def test_different_draws_are_each_scored_and_averaged(monkeypatch: pytest.MonkeyPatch) -> None:
    a, _, _ = run_draws(monkeypatch, [plans(0.0)])
    b, _, _ = run_draws(monkeypatch, [plans(1.5)])
    both, _, calls = run_draws(monkeypatch, [plans(0.0), plans(1.5), plans(0.0)])
    assert calls == 2
    assert a["navtest/EPDMS"] != b["navtest/EPDMS"], "the shifted plans must score differently"
    expected = (2 * a["navtest/EPDMS"] + b["navtest/EPDMS"]) / 3
    assert both["navtest/EPDMS"] == pytest.approx(expected, abs=1e-12)


def test_the_fingerprint_sees_one_ulp_and_the_token() -> None:
    base = plans(0.0)
    assert final.plans_fingerprint(base) == final.plans_fingerprint({k: v.copy() for k, v in base.items()})
    token = sorted(base)[0]
    nudged = {k: v.copy() for k, v in base.items()}
    nudged[token][3, 0] = np.nextafter(nudged[token][3, 0], np.float32(np.inf))
    assert final.plans_fingerprint(nudged) != final.plans_fingerprint(base)
    renamed = dict(base)
    renamed["other"] = renamed.pop(token)
    assert final.plans_fingerprint(renamed) != final.plans_fingerprint(base)
    as_double = {k: v.astype(np.float64) for k, v in base.items()}
    assert final.plans_fingerprint(as_double) != final.plans_fingerprint(base)
