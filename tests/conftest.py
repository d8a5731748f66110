"""Test-wide fixtures: every test runs with its working directory and every output under tmp_path."""

from __future__ import annotations

from pathlib import Path

import pytest

REPO_ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture(autouse=True)
def _isolate_run_files(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """Keep runs, MLflow stores, Optuna studies and caches of a test inside its own tmp_path.

    Code under test resolves its default locations from these variables (or the working directory), so
    a test can never write into the repository's runs/ or data/.
    """
    runs = tmp_path / "runs"
    runs.mkdir()
    monkeypatch.chdir(tmp_path)
    monkeypatch.setenv("SUPERAD_RUNS_DIR", str(runs))
    monkeypatch.setenv("SUPERAD_DATA_DIR", str(tmp_path / "data"))
    monkeypatch.setenv("MLFLOW_TRACKING_URI", f"sqlite:///{runs / 'mlflow.db'}")
    monkeypatch.setenv("MPLBACKEND", "Agg")
    monkeypatch.delenv("MLFLOW_RUN_ID", raising=False)


@pytest.fixture
def repo_root() -> Path:
    """The repository root (tests run from tmp_path, so paths into the tree go through this)."""
    return REPO_ROOT
