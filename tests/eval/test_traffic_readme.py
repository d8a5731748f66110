"""The package README quotes docs/results/eval_traffic.md (written by benchmarks/eval_traffic.py) verbatim."""

from __future__ import annotations

from pathlib import Path

REPO = Path(__file__).resolve().parents[2]


def test_readme_quotes_the_traffic_measurement() -> None:
    md = (REPO / "docs" / "results" / "eval_traffic.md").read_text().splitlines()
    readme = (REPO / "packages" / "eval" / "README.md").read_text().splitlines()
    quoted = [line for line in md if line.startswith(("|", "pdm_closed:", "constant_velocity:"))]
    assert len(quoted) >= 6
    assert all(line in readme for line in quoted), "packages/eval/README.md's traffic table is stale"
    assert any(line.startswith("Command: `python benchmarks/eval_traffic.py") for line in md)
