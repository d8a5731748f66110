"""benchmarks/candidate_headroom.py: each selection rule picks what it says, on hand-built candidates
with hand-set scores, and docs/results/candidate_headroom.md names the command that wrote it."""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import pytest

REPO = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(REPO / "benchmarks"))

import candidate_headroom  # noqa: E402


def _line(y: float) -> np.ndarray:
    """(8, 3) straight poses at 1 m spacing, offset y metres sideways."""
    xs = np.arange(1.0, 9.0)
    return np.stack([xs, np.full(8, y), np.zeros(8)], axis=1).astype(np.float32)


def test_each_rule_picks_what_it_says() -> None:
    # Two tokens, three candidates 0 / 2 / 5 m to the side; expert at 0 m on token 0, at 5 m on token 1.
    trajectories = np.stack([np.stack([_line(0.0), _line(2.0), _line(5.0)])] * 2)
    cands = candidate_headroom.Candidates(
        tokens=["a", "b"],
        trajectories=trajectories,
        confidence=np.array([[0.0, 3.0, 1.0], [2.0, 0.0, 1.0]], dtype=np.float32),
        chosen=np.array([2, 0]),
        expert=np.stack([_line(0.0), _line(5.0)]),
        positive=np.array([1, 2]),
    )
    scores = np.array([[0.9, 0.5, 0.1], [0.1, 0.95, 0.8]])
    means = candidate_headroom.selection_means(scores, cands)
    assert means["chosen"] == pytest.approx(100 * (0.1 + 0.1) / 2)
    assert means["top confidence"] == pytest.approx(100 * (0.5 + 0.1) / 2)
    assert means["positive anchor"] == pytest.approx(100 * (0.5 + 0.8) / 2)
    assert means["nearest expert"] == pytest.approx(100 * (0.9 + 0.8) / 2)
    assert means["best fixed"] == pytest.approx(100 * (0.5 + 0.95) / 2)  # index 1, the best mean
    assert means["oracle"] == pytest.approx(100 * (0.9 + 0.95) / 2)
    assert means["chosen is nearest"] == 0.0 and means["chosen is positive"] == 0.0
    assert means["positive is nearest"] == 50.0  # token 1's positive (index 2) is its nearest


def test_markdown_has_one_row_per_checkpoint_and_the_reference() -> None:
    rows = {"seed0": dict.fromkeys((*candidate_headroom.RULES, *candidate_headroom.EXTRA), 50.0)}
    text = candidate_headroom.markdown(rows, 86.1, 512, "abc1234")
    assert "| seed0 | 50.0 |" in text and "**86.1**" in text and "512 tokens" in text


def test_candidate_headroom_md_names_its_command() -> None:
    doc = (REPO / "docs" / "results" / "candidate_headroom.md").read_text()
    assert "Command: `python benchmarks/candidate_headroom.py" in doc
    assert "| checkpoint |" in doc
