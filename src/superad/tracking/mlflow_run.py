"""The MLflow run of one training: store, experiment, run creation or reuse, params, tags, tables.

We create the run ourselves (``MlflowClient.create_run``) and hand its id to Lightning's logger, so the
same code path serves fresh runs, nested child runs of a sweep (tag ``mlflow.parentRunId``), resumed runs
(the same run id again) and DDP ranks (which must not create runs of their own).
"""

from __future__ import annotations

import importlib.metadata
import math
import subprocess
import time
from collections import Counter
from collections.abc import Mapping

import mlflow
import pandas as pd
from lightning.pytorch.loggers import MLFlowLogger
from lightning.pytorch.utilities import rank_zero_only
from mlflow.tracking import MlflowClient

from superad.config import SuperADConfig, config_fingerprint, config_to_yaml, flat_params
from superad.paths import REPO_ROOT, default_tracking_uri, runs_dir
from superad.tracking.server import check_tracking_server
from superad.tracking.sqlite_store import ensure_sqlite_store

#: Distributions whose versions are recorded as run tags.
VERSIONED_DISTRIBUTIONS = (
    "superad",
    "superad-eval",
    "superad-scenes",
    "superad-losses",
    "superad-perception",
    "superad-planning",
    "torch",
    "lightning",
    "mlflow",
    "numpy",
)


def tracking_uri(cfg: SuperADConfig) -> str:
    """The config's tracking URI, else ``$MLFLOW_TRACKING_URI``, else ``sqlite:///<runs>/mlflow.db``
    (a missing sqlite store is created whole first: ``ensure_sqlite_store``)."""
    uri = cfg.logging.tracking_uri or default_tracking_uri()
    ensure_sqlite_store(uri)
    return uri


def artifact_location(cfg: SuperADConfig) -> str:
    """Artifact root for a new experiment: the config's, else ``<runs>/artifacts/<experiment>``."""
    if cfg.logging.artifact_location:
        return cfg.logging.artifact_location
    return (runs_dir() / "artifacts" / cfg.logging.experiment).resolve().as_uri()


def ensure_experiment(client: MlflowClient, cfg: SuperADConfig) -> str:
    """The id of the config's experiment, created (with our artifact root) when missing."""
    found = client.get_experiment_by_name(cfg.logging.experiment)
    if found is not None:
        if found.lifecycle_stage == "deleted":
            client.restore_experiment(found.experiment_id)
        return found.experiment_id
    try:
        return client.create_experiment(cfg.logging.experiment, artifact_location=artifact_location(cfg))
    except mlflow.exceptions.MlflowException:
        # Another sweep worker created it between our lookup and our create.
        found = client.get_experiment_by_name(cfg.logging.experiment)
        if found is None:
            raise
        return found.experiment_id


def git_commit() -> tuple[str, bool]:
    """(commit hash, whether the tree has uncommitted changes); ("unknown", False) outside a checkout."""
    try:
        sha = subprocess.run(
            ["git", "-C", str(REPO_ROOT), "rev-parse", "HEAD"], capture_output=True, text=True, check=True
        ).stdout.strip()
        dirty = subprocess.run(
            ["git", "-C", str(REPO_ROOT), "status", "--porcelain", "--untracked-files=no"],
            capture_output=True,
            text=True,
            check=True,
        ).stdout.strip()
    except (OSError, subprocess.CalledProcessError):
        return "unknown", False
    return sha, bool(dirty)


def run_tags(cfg: SuperADConfig) -> dict[str, str]:
    """Versions, git commit, profile, variant and config fingerprint of a run."""
    sha, dirty = git_commit()
    tags = {
        "mlflow.source.git.commit": sha,
        "superad.git_commit": sha,
        "superad.git_dirty": str(dirty).lower(),
        "superad.profile": cfg.profile,
        "superad.variant": cfg.variant.name,
        "superad.fingerprint": config_fingerprint(cfg),
    }
    for dist in VERSIONED_DISTRIBUTIONS:
        try:
            tags[f"version.{dist}"] = importlib.metadata.version(dist)
        except importlib.metadata.PackageNotFoundError:
            tags[f"version.{dist}"] = "not installed"
    return tags


def create_run(
    cfg: SuperADConfig,
    *,
    parent_run_id: str | None = None,
    run_name: str | None = None,
    tags: Mapping[str, str] | None = None,
) -> str:
    """A new RUNNING run with the resolved config as params and YAML artifact; returns its id."""
    check_tracking_server(tracking_uri(cfg))
    client = MlflowClient(tracking_uri(cfg))
    experiment_id = ensure_experiment(client, cfg)
    all_tags = run_tags(cfg)
    if parent_run_id:
        all_tags["mlflow.parentRunId"] = parent_run_id
    all_tags.update({str(k): str(v) for k, v in (tags or {}).items()})
    name = run_name or f"{cfg.profile}-{cfg.variant.name}"
    run = client.create_run(experiment_id, run_name=name, tags=all_tags)
    run_id = run.info.run_id
    params = flat_params(cfg)
    items = sorted(params.items())
    for start in range(0, len(items), 100):
        chunk = items[start : start + 100]
        client.log_batch(run_id, params=[mlflow.entities.Param(k, v[:6000]) for k, v in chunk])
    client.log_text(run_id, config_to_yaml(cfg), "config.yaml")
    return run_id


def reopen_run(cfg: SuperADConfig, run_id: str) -> None:
    """Mark an existing run RUNNING again (a resumed training); errors if it does not exist."""
    check_tracking_server(tracking_uri(cfg))
    client = MlflowClient(tracking_uri(cfg))
    client.get_run(run_id)  # raises MlflowException naming the id when missing
    client.update_run(run_id, status="RUNNING")


def finish_run(cfg: SuperADConfig, run_id: str, status: str) -> None:
    """Terminate the run with ``FINISHED``, ``FAILED`` or ``KILLED``."""
    MlflowClient(tracking_uri(cfg)).set_terminated(run_id, status)


def log_final_metrics(cfg: SuperADConfig, run_id: str, metrics: Mapping[str, float]) -> None:
    """Log the finite values of ``metrics`` at step 0 (NaN marks a metric without data; MLflow stores
    none), in batches under MLflow's 1000-entry limit."""
    client = MlflowClient(tracking_uri(cfg))
    items = sorted((k, v) for k, v in metrics.items() if math.isfinite(v))
    now = int(time.time() * 1000)
    for start in range(0, len(items), 500):
        chunk = [mlflow.entities.Metric(k, v, now, 0) for k, v in items[start : start + 500]]
        client.log_batch(run_id, metrics=chunk)


def log_results_table(cfg: SuperADConfig, run_id: str, table: pd.DataFrame, name: str) -> None:
    """Log ``table`` as an MLflow table (``tables/<name>.json``) and as CSV (``tables/<name>.csv``)."""
    client = MlflowClient(tracking_uri(cfg))
    client.log_table(run_id, data=table, artifact_file=f"tables/{name}.json")
    client.log_text(run_id, table.to_csv(index=False), f"tables/{name}.csv")


class RunLogger(MLFlowLogger):
    """Lightning's MLflow logger bound to a run we created, which it must not terminate.

    Lightning's ``finalize`` marks the run FINISHED at the end of ``fit``; the test evaluation and the
    artifacts come after that, so the run is closed by ``finish_run`` instead.

    A resumed run (``resumed=True``) redoes the steps between its checkpoint and the kill, and logs
    them again with the same values (resume is exact); the logger drops each (metric, step) entry the
    run already holds, as often as it holds it, so MLflow keeps one history per metric.
    """

    def __init__(self, cfg: SuperADConfig, run_id: str, *, resumed: bool = False) -> None:
        super().__init__(
            experiment_name=cfg.logging.experiment,
            tracking_uri=tracking_uri(cfg),
            run_id=run_id,
            log_model=False,
        )
        self._already_logged: Counter[tuple[str, int]] | None = None if not resumed else Counter()
        self._history_loaded = False

    def _logged_before(self) -> Counter[tuple[str, int]]:
        assert self._already_logged is not None
        if not self._history_loaded:
            client = self.experiment
            for key in client.get_run(self.run_id).data.metrics:
                for metric in client.get_metric_history(self.run_id, key):
                    self._already_logged[(key, metric.step)] += 1
            self._history_loaded = True
        return self._already_logged

    @rank_zero_only
    def log_metrics(self, metrics: Mapping[str, float], step: int | None = None) -> None:
        """Log ``metrics`` at ``step``, less the entries a resumed run logged before its kill."""
        if self._already_logged is not None:
            logged = self._logged_before()
            fresh = {}
            for key, value in metrics.items():
                if logged[(key, step or 0)] > 0:
                    logged[(key, step or 0)] -= 1
                else:
                    fresh[key] = value
            metrics = fresh
            if not metrics:
                return
        super().log_metrics(metrics, step)

    def finalize(self, status: str = "success") -> None:
        """Leave the run open (see the class docstring)."""
        return None
