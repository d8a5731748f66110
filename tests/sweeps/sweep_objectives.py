"""Cheap real objectives for the scheduler tests: they load the trial's config and log a nested MLflow run.

Not a test module (no ``test_`` prefix): worker processes import it by name, so the tests put this folder
on ``sys.path`` (spawned workers inherit it). Behaviour is steered by environment variables, which the
spawned workers inherit too:

- ``SWEEP_TEST_LOG``: JSON-lines file; every call appends ``start`` and ``done`` events with cell and pid.
- ``SWEEP_TEST_BARRIER``: the first call of each process waits until this many processes have started
  a trial (proves the workers really ran concurrently).
- ``SWEEP_TEST_HANG_CELL``: the call for this cell logs ``hang`` and sleeps (the test kills the process).
- ``SWEEP_TEST_FAIL_CELL``: the call for this cell raises.
- ``SWEEP_TEST_DECLARE_DEAD_CELL``: the first call for this cell fails its own trial in the storage
  mid-run, as another worker does when it thinks the trial's worker died.
"""

from __future__ import annotations

import json
import math
import os
import time
from pathlib import Path

from mlflow.tracking import MlflowClient

from superad.paths import default_tracking_uri
from superad.sweeps.objective import TrialOutcome, TrialRequest

ROW_BASE = {
    "bev": 0.50,
    "bev_vector_unc": 0.55,
    "bev_seg_unc": 0.60,
    "bev_seg": 0.58,
    "bev_seg_lane": 0.62,
    "full": 0.70,
}
SPLIT_OFFSET = {"navhard": 0.0, "navsafe": 0.05, "navval": 0.02, "navtest": 0.03}
METRICS = ("NC", "DAC", "DDC", "TLC", "EP", "TTC", "LK", "HC", "EC", "EPDMS")


def expected_metric(row: str, seed: int, split: str, metric: str) -> float:
    """The value ``fake_objective`` reports: a closed form the tests check the table against."""
    return ROW_BASE[row] + 0.02 * seed + SPLIT_OFFSET[split] + 0.001 * METRICS.index(metric)


#: Test units per split in ``fake_objective``'s per-unit scores.
N_UNITS = 15


def unit_values(row: str, seed: int, split: str, metric: str) -> list[float]:
    """Per-unit scores around ``expected_metric``: offsets 0.05 * (r - 2), r = (7 u + 3 seed) mod 5, which
    take every residue 3 times over 15 units, so their mean is the metric exactly."""
    base = expected_metric(row, seed, split, metric)
    return [base + 0.05 * ((7 * u + 3 * seed) % 5 - 2) for u in range(N_UNITS)]


def unit_csv(row: str, seed: int, split: str) -> str:
    """The ``units/<split>.csv`` artifact of a fake cell (the layout the final evaluation writes)."""
    lines = ["unit," + ",".join(METRICS)]
    columns = [unit_values(row, seed, split, m) for m in METRICS]
    for u in range(N_UNITS):
        lines.append(f"{split}-{u:02d}," + ",".join(repr(col[u]) for col in columns))
    return "\n".join(lines) + "\n"


def _log(event: str, request: TrialRequest) -> None:
    line = json.dumps(
        {"event": event, "cell": request.cell, "trial": request.trial_number, "pid": os.getpid()}
    )
    with open(os.environ["SWEEP_TEST_LOG"], "a", encoding="utf-8") as fh:
        fh.write(line + "\n")


def read_log(path: Path) -> list[dict]:
    """The events written so far."""
    if not path.exists():
        return []
    return [json.loads(line) for line in path.read_text(encoding="utf-8").splitlines() if line.strip()]


_waited = False


def _barrier(count: int, timeout: float = 120.0) -> None:
    global _waited
    if _waited:
        return
    _waited = True
    deadline = time.monotonic() + timeout
    while (
        len({e["pid"] for e in read_log(Path(os.environ["SWEEP_TEST_LOG"])) if e["event"] == "start"}) < count
    ):
        if time.monotonic() > deadline:
            raise TimeoutError(f"only one worker started a trial within {timeout} s")
        time.sleep(0.1)


def _already(cell: str) -> bool:
    marker = Path(os.environ["SWEEP_TEST_LOG"]).with_suffix(f".{cell.replace(',', '_').replace('=', '')}")
    if marker.exists():
        return True
    marker.touch()
    return False


def _declare_dead(request: TrialRequest) -> None:
    """Fail our own running trial as a stale-heartbeat check elsewhere would (no error attr)."""
    import optuna

    from superad.sweeps.storage import default_storage_url

    study = optuna.load_study(study_name=request.study, storage=default_storage_url())
    trial = next(t for t in study.get_trials(deepcopy=False) if t.number == request.trial_number)
    study._storage.set_trial_state_values(trial._trial_id, state=optuna.trial.TrialState.FAIL)


def fake_objective(request: TrialRequest) -> TrialOutcome:
    """Check the trial's config, log a nested MLflow run with closed-form metrics, return them."""
    _log("start", request)
    if os.environ.get("SWEEP_TEST_BARRIER"):
        _barrier(int(os.environ["SWEEP_TEST_BARRIER"]))
    if os.environ.get("SWEEP_TEST_HANG_CELL") == request.cell:
        _log("hang", request)
        time.sleep(600)
    if os.environ.get("SWEEP_TEST_FAIL_CELL") == request.cell:
        raise RuntimeError(f"planned failure of {request.cell}")
    if os.environ.get("SWEEP_TEST_DECLARE_DEAD_CELL") == request.cell and not _already(request.cell):
        _declare_dead(request)
    cfg = request.config()
    if "row" in request.params:
        row, seed = str(request.params["row"]), int(request.params["seed"])
        assert cfg.seed == seed, (cfg.seed, seed)
        assert cfg.variant.name == row, (cfg.variant.name, row)
    else:
        row, seed = "full", cfg.seed
    splits = list(cfg.eval.splits)
    metrics = {f"{s}/{m}": expected_metric(row, seed, s, m) for s in splits for m in METRICS}
    if "lr" in request.params:
        metrics["navval/EPDMS"] = lightning_quality(cfg.optim.lr)
    client = MlflowClient(default_tracking_uri())
    experiment = client.get_run(request.parent_run_id).info.experiment_id
    tags = {**request.tags, "mlflow.parentRunId": request.parent_run_id}
    run = client.create_run(experiment, run_name=request.run_name, tags=tags)
    for key, value in metrics.items():
        client.log_metric(run.info.run_id, key, value)
    for split in splits:
        client.log_text(run.info.run_id, unit_csv(row, seed, split), f"units/{split}.csv")
    client.set_terminated(run.info.run_id, "FINISHED")
    _log("done", request)
    return TrialOutcome(run_id=run.info.run_id, metrics=metrics)


def lightning_quality(lr: float) -> float:
    """Final score of ``lightning_objective``: best at lr = 1e-3, worse by 0.3 per decade away."""
    return 1.0 - 0.3 * abs(math.log10(lr) + 3.0)


def lightning_objective(request: TrialRequest) -> TrialOutcome:
    """A real (tiny) Lightning fit that logs ``val/EPDMS`` each epoch, so the pruning callback acts."""
    import lightning.pytorch as pl
    import torch
    from torch.utils.data import DataLoader, TensorDataset

    _log("start", request)
    cfg = request.config()
    quality = lightning_quality(cfg.optim.lr)

    class Tiny(pl.LightningModule):
        def __init__(self) -> None:
            super().__init__()
            self.w = torch.nn.Parameter(torch.zeros(1))

        def training_step(self, batch, batch_idx):
            return ((self.w - batch[0]) ** 2).mean()

        def validation_step(self, batch, batch_idx):
            # Rises over the epochs towards the trial's quality: a bad trial is behind at every epoch.
            self.log("val/EPDMS", quality * (self.current_epoch + 1) / 3.0)

        def configure_optimizers(self):
            return torch.optim.SGD(self.parameters(), lr=0.1)

    data = DataLoader(TensorDataset(torch.ones(4, 1)), batch_size=2)
    trainer = pl.Trainer(
        max_epochs=3,
        callbacks=list(request.callbacks),
        logger=False,
        enable_checkpointing=False,
        enable_progress_bar=False,
        enable_model_summary=False,
        num_sanity_val_steps=0,
        accelerator="cpu",
    )
    trainer.fit(Tiny(), train_dataloaders=data, val_dataloaders=data)
    metrics = {"navval/EPDMS": quality}
    client = MlflowClient(default_tracking_uri())
    experiment = client.get_run(request.parent_run_id).info.experiment_id
    run = client.create_run(
        experiment,
        run_name=request.run_name,
        tags={**request.tags, "mlflow.parentRunId": request.parent_run_id},
    )
    client.log_metric(run.info.run_id, "navval/EPDMS", quality)
    client.set_terminated(run.info.run_id, "FINISHED")
    _log("done", request)
    return TrialOutcome(run_id=run.info.run_id, metrics=metrics)


def trial_states(study_name: str = "test-grid-smoke") -> dict[str, list[str]]:
    """Cell key -> the states of its trials in trial order, read from the default storage."""
    import optuna

    from superad.sweeps.runner import cell_trial_numbers
    from superad.sweeps.storage import default_storage_url, make_storage

    storage = make_storage(default_storage_url(), heartbeat_interval=1, grace_period=2)
    study = optuna.load_study(study_name=study_name, storage=storage)
    return {key: [state for _, state in trials] for key, trials in cell_trial_numbers(study).items()}


def _git_head(repo: Path) -> str:
    import subprocess

    return subprocess.run(
        ["git", "-C", str(repo), "rev-parse", "HEAD"], capture_output=True, text=True, check=True
    ).stdout.strip()


def checkpoint_objective(request: TrialRequest) -> TrialOutcome:
    """Like ``fake_objective``, but leaves what a real cell leaves for reuse, from the calls a real one
    makes: ``create_run`` (params, ``config.yaml``, tags; the git commit is the test's code repository,
    ``superad.sweeps.reuse.code_repo()``), a run folder with a tiny superad checkpoint, ``anchors.npy``
    and a FINISHED ``meta.json``. With ``request.reuse`` it "trains" nothing: it links the source's
    files in (``adopt_checkpoint``). Logs ``train`` or ``reuse`` events; ``SWEEP_TEST_INTERRUPT_CELL``
    raises KeyboardInterrupt for that cell once (Ctrl-C in the middle of it)."""
    import numpy as np
    import torch

    from superad.config import config_to_dict
    from superad.run_folder import train_root, write_meta
    from superad.sweeps import reuse
    from superad.tracking.mlflow_run import create_run, finish_run

    cfg = request.config()
    row, seed = str(request.params["row"]), int(request.params["seed"])
    tags = dict(request.tags)
    if request.reuse is None:
        tags.update({"superad.git_commit": _git_head(reuse.code_repo()), "superad.git_dirty": "false"})
    run_id = create_run(cfg, parent_run_id=request.parent_run_id, run_name=request.run_name, tags=tags)
    run_dir = train_root() / run_id
    (run_dir / "checkpoints").mkdir(parents=True)
    if os.environ.get("SWEEP_TEST_INTERRUPT_CELL") == request.cell and not _already(request.cell):
        _log("interrupt", request)
        finish_run(cfg, run_id, "KILLED")
        raise KeyboardInterrupt
    if request.reuse is None:
        _log("train", request)
        checkpoint = run_dir / "checkpoints" / "best.ckpt"
        weights = {"w": torch.full((2,), float(seed)), "row": torch.tensor(list(row.encode()))}
        torch.save({"state_dict": weights, "hyper_parameters": {"config": config_to_dict(cfg)}}, checkpoint)
        np.save(run_dir / "anchors.npy", np.full((2, 8, 3), float(seed)))
    else:
        _log("reuse", request)
        checkpoint, _ = reuse.adopt_checkpoint(request.reuse, run_dir)
    write_meta(run_dir, run_id=run_id, status="FINISHED", checkpoint=str(checkpoint))
    metrics = {f"{s}/{m}": expected_metric(row, seed, s, m) for s in cfg.eval.splits for m in METRICS}
    client = MlflowClient(default_tracking_uri())
    for key, value in metrics.items():
        client.log_metric(run_id, key, value)
    for split in cfg.eval.splits:
        client.log_text(run_id, unit_csv(row, seed, split), f"units/{split}.csv")
    finish_run(cfg, run_id, "FINISHED")
    return TrialOutcome(run_id=run_id, metrics=metrics)
