"""A SIGKILLed sweep worker left its nested MLflow trial run RUNNING forever; the sweep's resume closes
it as KILLED, and leaves alone a trial run whose worker still lives."""

from __future__ import annotations

import os
import socket
import subprocess

from mlflow.tracking import MlflowClient

from superad.run_folder import read_meta, train_root, write_meta
from superad.sweeps.tracking import close_dead_trial_runs


def _trial_run(client: MlflowClient, experiment: str, parent: str, pid: int) -> str:
    run_id = client.create_run(experiment, tags={"mlflow.parentRunId": parent}).info.run_id
    (train_root() / run_id).mkdir(parents=True)
    write_meta(train_root() / run_id, run_id=run_id, status="RUNNING", host=socket.gethostname(), pid=pid)
    return run_id


def test_a_killed_workers_trial_run_is_closed_on_resume() -> None:
    client = MlflowClient(os.environ["MLFLOW_TRACKING_URI"])
    experiment = client.create_experiment("sweep")
    parent = client.create_run(experiment).info.run_id
    gone = subprocess.Popen(["true"])
    gone.wait()
    alive = subprocess.Popen(["sleep", "60"])
    try:
        dead_run = _trial_run(client, experiment, parent, gone.pid)
        live_run = _trial_run(client, experiment, parent, alive.pid)
        assert close_dead_trial_runs(client, parent) == [dead_run]
        assert client.get_run(dead_run).info.status == "KILLED"
        assert read_meta(train_root() / dead_run)["status"] == "KILLED"
        assert client.get_run(live_run).info.status == "RUNNING"
    finally:
        alive.kill()
        alive.wait()
