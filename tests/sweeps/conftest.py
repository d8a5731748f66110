"""Fixtures of the sweep tests: small study files, fast liveness options, the cheap objective module."""

from __future__ import annotations

import importlib
import sys
from pathlib import Path
from types import ModuleType

import pytest

HERE = Path(__file__).resolve().parent

GRID_YAML = """\
study: test-grid
kind: grid
description: two rows, two seeds
profile: smoke
seeds: [0, 1]
splits: [navhard, navsafe]
rows:
  - {name: bev, label: Our BEV Enc, paper: {DAC: 73.43, EPDMS: 59.70}}
  - {name: full, label: Ours, paper: {DAC: 83.75, EPDMS: 69.74}}
table:
  title: Test table
  columns: [DAC, EPDMS]
  paper_source: SUPER-AD Table 3 (NAVSIM)
claims: ["full > bev on EPDMS", "bev > full on navhard DAC"]
bootstrap: {replicates: 200}
"""


@pytest.fixture
def objectives(monkeypatch: pytest.MonkeyPatch, tmp_path: Path) -> ModuleType:
    """``sweep_objectives``, importable by name in this process and in spawned workers; log in tmp_path."""
    monkeypatch.syspath_prepend(str(HERE))
    monkeypatch.setenv("SWEEP_TEST_LOG", str(tmp_path / "objective-log.jsonl"))
    for name in (
        "SWEEP_TEST_BARRIER",
        "SWEEP_TEST_HANG_CELL",
        "SWEEP_TEST_FAIL_CELL",
        "SWEEP_TEST_DECLARE_DEAD_CELL",
        "SWEEP_TEST_INTERRUPT_CELL",
    ):
        monkeypatch.delenv(name, raising=False)
    module = importlib.import_module("sweep_objectives")
    module._waited = False
    return module


@pytest.fixture
def grid_file(tmp_path: Path) -> Path:
    """A 2 rows x 2 seeds grid study on the smoke profile."""
    path = tmp_path / "test_grid.yaml"
    path.write_text(GRID_YAML, encoding="utf-8")
    return path


@pytest.fixture
def fast_options() -> dict[str, object]:
    """SweepOptions keywords with short heartbeats, so dead workers are noticed within seconds."""
    return {"heartbeat_interval": 1, "grace_period": 2, "poll_interval": 0.2, "progress": False}


@pytest.fixture(autouse=True)
def _forget_objective_module() -> None:
    yield
    sys.modules.pop("sweep_objectives", None)
