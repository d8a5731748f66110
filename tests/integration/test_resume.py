"""A training killed after its first checkpoint resumes from it into the same MLflow run."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
import torch
from mlflow.tracking import MlflowClient

#: Smoke run long enough to be killed between checkpoints (4 epochs of 4 steps), evaluated on navtest only.
ARGS = [
    "--config", "smoke", "--variant", "bev", "trainer.max_epochs=4", "eval.splits=[navtest]",
    "eval.num_pictures=0",
]  # fmt: skip


def _superad(*args: str) -> list[str]:
    return [sys.executable, "-m", "superad.cli", "train", *args]


def _wait_for_checkpoint(runs: Path, proc: subprocess.Popen, timeout: float) -> Path:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        found = list(runs.glob("train/*/checkpoints/last.ckpt"))
        if found:
            return found[0]
        if proc.poll() is not None:
            raise AssertionError(f"training exited ({proc.returncode}) before its first checkpoint")
        time.sleep(0.2)
    raise AssertionError("no checkpoint within the timeout")


@pytest.mark.slow
def test_killed_run_resumes_into_the_same_mlflow_run(tmp_path: Path, smoke_cache_dir: Path) -> None:
    runs = Path(os.environ["SUPERAD_RUNS_DIR"])
    args = [*ARGS, f"data.cache_dir={smoke_cache_dir}"]
    env = {**os.environ, "OMP_NUM_THREADS": "1"}
    proc = subprocess.Popen(_superad(*args), env=env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT)
    try:
        last = _wait_for_checkpoint(runs, proc, timeout=240)
        # Kill as hard as a preempted node would: no handler runs, the MLflow run stays RUNNING.
        time.sleep(0.5)
        proc.send_signal(signal.SIGKILL)
        proc.wait(timeout=30)
    finally:
        if proc.poll() is None:
            proc.kill()
    run_dir = last.parent.parent
    meta = json.loads((run_dir / "meta.json").read_text())
    run_id = meta["run_id"]
    client = MlflowClient(os.environ["MLFLOW_TRACKING_URI"])
    killed = client.get_run(run_id)
    assert killed.info.status == "RUNNING"
    steps_before = {m.step for m in client.get_metric_history(run_id, "train/loss_step")}
    epochs_before = len(client.get_metric_history(run_id, "val/EPDMS"))
    assert 1 <= epochs_before < 4
    # The kill can land between an epoch's validation log and its checkpoint; that epoch is then redone
    # after the resume, with the same values (resume is exact), and the logger does not log it twice.
    resumed_from_epoch = torch.load(last, map_location="cpu", weights_only=True)["epoch"]
    assert epochs_before - (resumed_from_epoch + 1) in (0, 1)

    done = subprocess.run(_superad(*args, "--resume"), env=env, capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stdout[-3000:] + done.stderr[-3000:]
    assert f"run {run_id}" in done.stdout

    resumed = client.get_run(run_id)
    assert resumed.info.status == "FINISHED"
    assert "navtest/EPDMS" in resumed.data.metrics
    # The resumed half logged the later epochs into the same run: one validation per epoch at 4 distinct
    # steps (nothing restarted from scratch, nothing logged twice), and step metrics past the kill.
    history = client.get_metric_history(run_id, "val/EPDMS")
    assert len({m.step for m in history}) == 4
    assert len(history) == 4
    steps_after = {m.step for m in client.get_metric_history(run_id, "train/loss_step")}
    assert max(steps_after) > max(steps_before)
    # Only one run exists: the resume did not open a second one.
    experiment = client.get_experiment_by_name("superad").experiment_id
    assert [r.info.run_id for r in client.search_runs([experiment])] == [run_id]
    assert json.loads((run_dir / "meta.json").read_text())["status"] == "FINISHED"


def test_resume_without_a_run_says_so(tmp_path: Path, smoke_cache_dir: Path) -> None:
    done = subprocess.run(
        _superad(*ARGS, f"data.cache_dir={smoke_cache_dir}", "--resume"),
        env={**os.environ, "OMP_NUM_THREADS": "1"},
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert done.returncode == 2
    assert "no unfinished run of this config" in done.stderr
