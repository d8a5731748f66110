"""The same training code scales out: CPU DDP with 2 processes (gloo), one MLflow run, the whole val split."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest
from mlflow.tracking import MlflowClient


@pytest.mark.slow
def test_cpu_ddp_with_two_processes(smoke_cache_dir: Path) -> None:
    cmd = [
        sys.executable, "-m", "superad.cli", "train", "--config", "smoke", "--variant", "bev",
        "--devices", "2", "--strategy", "ddp", "trainer.max_epochs=1", "eval.splits=[navtest]",
        "eval.num_pictures=0", f"data.cache_dir={smoke_cache_dir}",
    ]  # fmt: skip
    done = subprocess.run(
        cmd, env={**os.environ, "OMP_NUM_THREADS": "1"}, capture_output=True, text=True, timeout=600
    )
    assert done.returncode == 0, done.stdout[-3000:] + done.stderr[-3000:]
    client = MlflowClient(os.environ["MLFLOW_TRACKING_URI"])
    runs = client.search_runs([client.get_experiment_by_name("superad").experiment_id])
    assert len(runs) == 1, "the launched rank must not open a run of its own"
    run = runs[0]
    assert run.info.status == "FINISHED"
    assert run.data.tags["superad.world_size"] == "2"
    # Each rank validated half of navval; rank 0 scored all of it after gathering.
    assert run.data.metrics["val/scenes"] == 8
    assert "navtest/EPDMS" in run.data.metrics
