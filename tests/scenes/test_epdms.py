"""The world is scoreable: the expert's plan scores like NAVSIM's human row, constant velocity far lower."""

from __future__ import annotations

import pytest

from superad_eval.evaluate import run_baseline
from superad_scenes import generate_scene, profile

CFG = profile("smoke")


def _scenes(split: str, n: int, seed: int) -> dict:
    out = {}
    for i in range(n):
        _, scene = generate_scene(split, i, seed, CFG)
        out[scene.token] = scene
    return out


def _check(scenes: dict, split: str, human_min: float) -> tuple[float, float]:
    human = run_baseline("human", scenes, split=split, human_filter=False)
    cv = run_baseline("constant_velocity", scenes, split=split, human_filter=False)
    assert human.score >= human_min, human.aggregate
    assert cv.score < human.score - 0.3, (cv.aggregate, human.aggregate)
    # The expert never collides at fault and stays on the road in these worlds.
    assert human.aggregate["nc"] >= 0.95 and human.aggregate["dac"] >= 0.95, human.aggregate
    return human.score, cv.score


def test_expert_scores_high_and_constant_velocity_low_on_navtest() -> None:
    _check(_scenes("navtest", 12, 3), "navtest", 0.85)


@pytest.mark.slow
def test_expert_epdms_about_navsim_human_on_navtest() -> None:
    """NAVSIM's Human row is about 0.9 EPDMS; over 60 navtest scenes the expert lands near it."""
    human, cv = _check(_scenes("navtest", 60, 0), "navtest", 0.88)
    assert human <= 1.0 and cv < 0.6
