"""Helpers of the resume tests: ``superad train`` as a subprocess on its own runs folder, and the metric
histories of an MLflow run."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

from mlflow.tracking import MlflowClient


def store_env(runs: Path) -> dict[str, str]:
    """Environment of a ``superad train`` process whose runs and MLflow store live under ``runs``."""
    runs.mkdir(parents=True, exist_ok=True)
    uri = f"sqlite:///{runs / 'mlflow.db'}"
    return {**os.environ, "SUPERAD_RUNS_DIR": str(runs), "MLFLOW_TRACKING_URI": uri, "OMP_NUM_THREADS": "1"}


def train_command(*args: str) -> list[str]:
    """``python -m superad.cli train ARGS``."""
    return [sys.executable, "-m", "superad.cli", "train", *args]


def train(args: list[str], runs: Path, timeout: float = 300) -> subprocess.CompletedProcess:
    """Run ``superad train`` to its end with the store under ``runs``."""
    return subprocess.run(train_command(*args), env=store_env(runs), capture_output=True, text=True,
                          timeout=timeout)  # fmt: skip


def histories(runs: Path, run_id: str) -> dict[str, list[tuple[int, str]]]:
    """Metric -> sorted (step, repr(value)) entries of a run (repr: NaN equals NaN, floats exactly)."""
    client = MlflowClient(f"sqlite:///{runs / 'mlflow.db'}")
    return {
        key: sorted((m.step, repr(m.value)) for m in client.get_metric_history(run_id, key))
        for key in client.get_run(run_id).data.metrics
    }


def runs_by_status(runs: Path) -> dict[str, list[str]]:
    """Status -> run ids of the ``superad`` experiment in the store under ``runs``."""
    client = MlflowClient(f"sqlite:///{runs / 'mlflow.db'}")
    experiment = client.get_experiment_by_name("superad")
    out: dict[str, list[str]] = {}
    for run in client.search_runs([experiment.experiment_id]) if experiment else []:
        out.setdefault(run.info.status, []).append(run.info.run_id)
    return out
