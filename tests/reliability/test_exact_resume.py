"""Resume continues from the last completed step: ``last.ckpt`` every epoch and every N steps, with the
random generators; orphans are closed; a finished run is not retrained."""

from __future__ import annotations

import json
import os
import random
import signal
import socket
import subprocess
import time
from pathlib import Path

import pytest
import torch

from superad.config import load_config
from superad.run_folder import write_meta
from superad.tracking.mlflow_run import create_run, finish_run
from tests.reliability.resume_helpers import histories, runs_by_status, store_env, train, train_command

#: A smoke run of 3 epochs x 4 steps, a resume checkpoint after every step, scored on navtest only.
RESUME_ARGS = [
    "--config", "smoke", "--variant", "bev", "trainer.max_epochs=3", "trainer.checkpoint_every_n_steps=1",
    "eval.splits=[navtest]", "eval.num_pictures=0",
]  # fmt: skip


@pytest.mark.slow
def test_last_checkpoint_is_the_last_step_even_when_the_score_does_not_improve(
    tmp_path: Path, smoke_cache_dir: Path
) -> None:
    """lr = 1e-12 leaves the model as it is, so val/EPDMS never improves after epoch 0: Lightning's
    ``save_last`` then kept epoch 0 in last.ckpt."""
    args = [
        "--config", "smoke", "--variant", "bev", "trainer.max_epochs=2", "eval.splits=[navtest]",
        "eval.num_pictures=0", "optim.min_lr=0", "optim.lr=1e-12", f"data.cache_dir={smoke_cache_dir}",
    ]  # fmt: skip
    runs = tmp_path / "store"
    done = train(args, runs)
    assert done.returncode == 0, done.stderr[-2000:]
    (last,) = runs.glob("train/*/checkpoints/last.ckpt")
    content = torch.load(last, map_location="cpu", weights_only=True)
    assert (content["epoch"], content["global_step"]) == (1, 8)
    state = content["callbacks"]["ResumeCheckpoint"]
    assert (state["epoch"], state["batches_done"]) == (2, 0)
    assert set(state["rng"]) >= {"torch", "numpy", "python"}


def _dead_pid() -> int:
    proc = subprocess.Popen(["true"])
    proc.wait()
    return proc.pid  # reaped: no process has this pid now (pids are not reused this fast)


def _orphan(cfg_overrides: list[str], runs: Path) -> str:
    """A run as a SIGKILL leaves it: MLflow RUNNING, meta.json RUNNING with a dead owner."""
    from superad.config import config_fingerprint
    from superad.tracking.mlflow_run import tracking_uri

    cfg = load_config("smoke", variant="bev", overrides=cfg_overrides)
    run_id = create_run(cfg)
    run_dir = runs / "train" / run_id
    (run_dir / "checkpoints").mkdir(parents=True)
    write_meta(run_dir, run_id=run_id, fingerprint=config_fingerprint(cfg), experiment="superad",
               tracking_uri=tracking_uri(cfg), status="RUNNING", host=socket.gethostname(),
               pid=_dead_pid())  # fmt: skip
    return run_id


def test_an_orphan_without_a_checkpoint_is_closed(
    tmp_path: Path, smoke_args: list[str], capsys: pytest.CaptureFixture[str]
) -> None:
    from superad.cli import main

    runs = Path(os.environ["SUPERAD_RUNS_DIR"])
    orphan = _orphan(smoke_args[4:], runs)
    assert main(["train", *smoke_args, "--resume"]) == 2
    err = capsys.readouterr().err.strip().splitlines()[-1]
    assert (
        "no unfinished run of this config" in err
        and f"closed 1 run(s) stopped before their first checkpoint: ['{orphan}']" in err
    )
    assert runs_by_status(runs) == {"KILLED": [orphan]}
    assert json.loads((runs / "train" / orphan / "meta.json").read_text())["status"] == "KILLED"
    # Closed for good: the next --resume does not pick or mention it again.
    assert main(["train", *smoke_args, "--resume"]) == 2
    assert "closed" not in capsys.readouterr().err


def test_a_run_still_training_is_not_resumed(
    tmp_path: Path, smoke_args: list[str], capsys: pytest.CaptureFixture[str]
) -> None:
    from superad.cli import main

    runs = Path(os.environ["SUPERAD_RUNS_DIR"])
    run_id = _orphan(smoke_args[4:], runs)
    alive = subprocess.Popen(["sleep", "60"])
    try:
        write_meta(runs / "train" / run_id, pid=alive.pid)
        assert main(["train", *smoke_args, "--resume", run_id]) == 2
        assert f"run {run_id} is still training (pid {alive.pid})" in capsys.readouterr().err
    finally:
        alive.kill()
        alive.wait()
    assert runs_by_status(runs) == {"RUNNING": [run_id]}


def test_resuming_a_finished_run_says_so_and_does_nothing(
    tmp_path: Path, smoke_args: list[str], capsys: pytest.CaptureFixture[str]
) -> None:
    from mlflow.tracking import MlflowClient

    from superad.cli import main

    runs = Path(os.environ["SUPERAD_RUNS_DIR"])
    run_id = _orphan(smoke_args[4:], runs)
    client = MlflowClient(os.environ["MLFLOW_TRACKING_URI"])
    client.log_metric(run_id, "navtest/EPDMS", 0.25, step=0)
    cfg = load_config("smoke", variant="bev", overrides=smoke_args[4:])
    finish_run(cfg, run_id, "FINISHED")
    write_meta(runs / "train" / run_id, status="FINISHED")
    assert main(["train", *smoke_args, "--resume", run_id]) == 0
    out = capsys.readouterr().out
    assert f"run {run_id} already finished; nothing to resume" in out and "25.00" in out
    assert [(m.step, m.value) for m in client.get_metric_history(run_id, "navtest/EPDMS")] == [(0, 0.25)]
    assert client.get_run(run_id).data.metrics.keys() == {"navtest/EPDMS"}  # nothing trained or logged
    assert not list((runs / "train" / run_id / "checkpoints").iterdir())


def _resumable(runs: Path) -> bool:
    for meta in runs.glob("train/*/meta.json"):
        if (
            json.loads(meta.read_text()).get("status") != "FINISHED"
            and (meta.parent / "checkpoints/last.ckpt").is_file()
        ):
            return True
    return False


@pytest.mark.slow
def test_five_random_kills_resume_to_the_uninterrupted_run(tmp_path: Path, smoke_cache_dir: Path) -> None:
    """SIGKILL ``superad train`` at 5 random moments; the run that finishes logs exactly the metric
    history of an uninterrupted run (every metric, every step, same values, no step twice)."""
    args = [*RESUME_ARGS, f"data.cache_dir={smoke_cache_dir}"]
    reference = tmp_path / "uninterrupted"
    start = time.monotonic()
    done = train(args, reference)
    wall = time.monotonic() - start
    assert done.returncode == 0, done.stderr[-3000:]
    (ref_id,) = runs_by_status(reference)["FINISHED"]
    expected = histories(reference, ref_id)

    killed = tmp_path / "killed"
    rng = random.Random(16)
    kills = 0
    for _ in range(5):
        if runs_by_status(killed).get("FINISHED"):
            break  # a kill landed after the run had finished (while the process was exiting)
        command = train_command(*args, *(["--resume"] if _resumable(killed) else []))
        proc = subprocess.Popen(
            command, env=store_env(killed), stdout=subprocess.DEVNULL, stderr=subprocess.PIPE
        )
        try:
            proc.wait(timeout=rng.uniform(0.15, 0.7) * wall)
        except subprocess.TimeoutExpired:
            proc.send_signal(signal.SIGKILL)
            proc.wait(timeout=30)
            kills += 1
        else:
            break  # it finished before its kill came
        finally:
            if proc.poll() is None:
                proc.kill()
    if not runs_by_status(killed).get("FINISHED"):
        done = train([*args, *(["--resume"] if _resumable(killed) else [])], killed)
        assert done.returncode == 0, done.stderr[-3000:]
    assert kills >= 3
    if runs_by_status(killed).get("RUNNING"):
        # Runs killed before their first checkpoint (later attempts started afresh): --resume closes them.
        closing = train([*args, "--resume"], killed)
        assert closing.returncode == 2 and "stopped before their first checkpoint" in closing.stderr
    status = runs_by_status(killed)
    (run_id,) = status["FINISHED"]
    assert set(status) <= {"FINISHED", "KILLED"}  # orphans of kills before a first checkpoint are closed
    assert histories(killed, run_id) == expected
    # And a resume of the finished run does nothing.
    again = train([*args, "--resume", run_id], killed)
    assert again.returncode == 0 and "already finished" in again.stdout
    assert histories(killed, run_id) == expected
