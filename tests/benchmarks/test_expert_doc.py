"""docs/results/expert.md (benchmarks/expert_score.py) names its command; the table
renders every split's row from scored results."""

from __future__ import annotations

import math
import sys
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(REPO / "benchmarks"))

import expert_score  # noqa: E402


def test_expert_md_names_its_command() -> None:
    # The scenes README's copy of this file is checked by tests/superad/test_readme_copies.py.
    doc = (REPO / "docs" / "results" / "expert.md").read_text()
    assert "Command: `python benchmarks/expert_score.py" in doc


def test_expert_md_covers_every_split() -> None:
    doc = (REPO / "docs" / "results" / "expert.md").read_text()
    for split in expert_score.DEFAULT_COUNTS:
        assert f"| {split} | " in doc


def test_scored_rows_match_a_hand_count(tmp_path: Path) -> None:
    scenes = expert_score.build_split("navtest", 4, 0, expert_score.scene_config("smoke", []), workers=1)
    row = expert_score.score_split("navtest", scenes, workers=1)
    follow = [bool(v) for e in scenes for v in e.lane_follow]
    assert math.isclose(row.mgt_zero, follow.count(False) / len(follow))
    assert row.tokens == row.units == 4 and 0.0 <= row.metrics["EPDMS"] <= 1.0
    text = expert_score.markdown([row], "smoke", 0)
    assert f"| navtest | 4 | {100 * row.metrics['NC']:.1f} |" in text


def test_scene_overrides_reach_the_config_and_name_a_bad_field() -> None:
    cfg = expert_score.scene_config("smoke", ["expert_brake_limit=4.0"])
    assert cfg.expert_brake_limit == 4.0 and cfg.profile == "smoke"
    assert expert_score.scene_config("smoke", []) == expert_score.profile("smoke")
    with pytest.raises(ValueError, match="expert_brakes.: unknown key"):
        expert_score.scene_config("smoke", ["expert_brakes=4.0"])
    assert "what-if world: expert_brake_limit=4.0" in expert_score.markdown(
        [], "smoke", 0, ["expert_brake_limit=4.0"]
    )
