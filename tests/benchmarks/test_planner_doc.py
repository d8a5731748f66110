"""benchmarks/planner_quality.py: docs/results/planner.md names the command that wrote it, and the
failure counts count what they say."""

from __future__ import annotations

import math
import sys
from pathlib import Path
from types import SimpleNamespace

REPO = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(REPO / "benchmarks"))

import planner_quality  # noqa: E402

from superad_eval.config import Protocol  # noqa: E402
from superad_eval.metric_set import DEFAULT_METRICS  # noqa: E402


def test_planner_md_names_its_command() -> None:
    # The planning README's copy of this file is checked by tests/superad/test_readme_copies.py.
    report = (REPO / "docs" / "results" / "planner.md").read_text()
    assert "Command: `python benchmarks/planner_quality.py --checkpoint" in report


def test_failure_counts_count_tokens_below_one_and_skip_nan_and_ep() -> None:
    rows = [
        {"nc": 1.0, "dac": 0.0, "ep": 0.3, "hc": 1.0, "ec": math.nan},
        {"nc": 0.5, "dac": 1.0, "ep": 1.0, "hc": 0.0, "ec": 0.0},
        {"nc": 1.0, "dac": 0.0, "ep": 0.9, "hc": 1.0, "ec": 1.0},
    ]
    result = SimpleNamespace(
        metric_set=DEFAULT_METRICS,
        protocol=Protocol.EPDMS,
        tokens={str(i): SimpleNamespace(metrics=m) for i, m in enumerate(rows)},
    )
    counts = planner_quality.failure_counts(result)
    assert counts["nc"] == 1 and counts["dac"] == 2 and counts["hc"] == 1 and counts["ec"] == 1
    assert "ep" not in counts
    assert counts["ddc"] == 0  # a metric a token does not report is not a failure
