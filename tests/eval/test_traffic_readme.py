"""The package README quotes docs/results/eval_traffic{,_spec}.md (benchmarks/eval_traffic.py) verbatim."""

from __future__ import annotations

from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[2]


@pytest.mark.parametrize("name", ["eval_traffic", "eval_traffic_spec"])
def test_readme_quotes_the_traffic_measurement(name: str) -> None:
    md = (REPO / "docs" / "results" / f"{name}.md").read_text().splitlines()
    readme = (REPO / "packages" / "eval" / "README.md").read_text().splitlines()
    quoted = [line for line in md if line.startswith(("|", "pdm_closed:", "constant_velocity:"))]
    assert len(quoted) >= 6
    assert all(line in readme for line in quoted), "packages/eval/README.md's traffic table is stale"
    assert any(line.startswith("Command: `python benchmarks/eval_traffic.py") for line in md)
