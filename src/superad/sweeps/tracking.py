"""The study's MLflow parent run: created once per study, reused on resume, and given the final table.

Trials' training runs are nested under it (``mlflow.parentRunId``), so the MLflow UI shows the study as
one expandable run. Its id is stored as a study user attr, which ties the Optuna study to its MLflow
tree: resuming with another tracking store is refused rather than silently splitting the study.
"""

from __future__ import annotations

import hashlib
import importlib.metadata
import json
import os
import socket
import tempfile
import time
from pathlib import Path

import mlflow
import optuna
import pandas as pd
from mlflow.tracking import MlflowClient

from superad.config import SuperADConfig, load_config
from superad.run_folder import owner_alive, read_meta, train_root, write_meta
from superad.sweeps.plan import SweepPlan
from superad.sweeps.scheduler import PARENT_ATTR, SweepStateError
from superad.sweeps.storage import safe_url
from superad.tracking.mlflow_run import ensure_experiment, git_commit, tracking_uri
from superad.tracking.server import check_tracking_server

PARENT_TAG = "superad.sweep"
"""Tag marking a study's parent run (value ``parent``); the report searches for it."""
TABLE_TAG = "superad.table_artifact"
"""Tag naming the parent run's MLflow table artifact (set when the table is logged)."""
TABLE_HASH_TAG = "superad.table_hash"
"""Tag holding a hash of the logged table, so a re-finalised unchanged study does not log it again."""
CLAIMS_TAG = "superad.claims_artifact"
"""Tag naming the parent run's MLflow table of claim verdicts."""
CLAIMS_HASH_TAG = "superad.claims_hash"
"""Tag holding a hash of the logged claims table."""
MARKDOWN_ARTIFACT = "tables/results.md"
"""The parent run's Markdown (table, notes, claims' verdicts), printed as is by ``superad report``."""
SPEC_ARTIFACT = "study.yaml"
"""The study definition as run, logged on the parent run (the report renders with it)."""


def experiment_config(plan: SweepPlan) -> SuperADConfig:
    """A config of the study (its first cell) for the MLflow store and experiment the trials log to."""
    if plan.cells:
        cell = plan.cells[0]
        return load_config(plan.profile, variant=cell.variant, overrides=cell.overrides)
    assert plan.spec.search is not None
    return load_config(
        plan.profile, variant=plan.spec.search.variant, overrides=(*plan.spec.overrides, *plan.base_overrides)
    )


def close_dead_trial_runs(client: MlflowClient, parent_run_id: str) -> list[str]:
    """Mark KILLED the nested trial runs of a parent that are RUNNING but whose process is gone (a
    SIGKILLed worker leaves its run RUNNING forever; the scheduler re-runs its cell as a new trial).
    Returns their ids. Runs whose owner is alive, or unknown (another host), are left alone."""
    parent = client.get_run(parent_run_id)
    children = client.search_runs(
        [parent.info.experiment_id],
        filter_string=f"tags.mlflow.parentRunId = '{parent_run_id}' and attributes.status = 'RUNNING'",
    )
    closed = []
    for run in children:
        run_dir = train_root() / run.info.run_id
        meta = read_meta(run_dir)
        if not meta or owner_alive(meta) or meta.get("host") != socket.gethostname():
            continue
        client.set_terminated(run.info.run_id, "KILLED")
        write_meta(run_dir, status="KILLED")
        closed.append(run.info.run_id)
    return closed


def ensure_parent_run(plan: SweepPlan, study: optuna.Study) -> str:
    """The study's parent run id: the stored one (marked RUNNING again) or a new one. Hold the study lock."""
    cfg = experiment_config(plan)
    uri = tracking_uri(cfg)
    check_tracking_server(uri)
    client = MlflowClient(uri)
    stored = study.user_attrs.get(PARENT_ATTR)
    if stored:
        try:
            client.get_run(stored)
        except mlflow.exceptions.MlflowException as err:
            raise SweepStateError(
                f"study {plan.study_name!r}: its MLflow parent run {stored} "
                f"is not in the tracking store {uri} "
                "(set MLFLOW_TRACKING_URI to the store it was started with, or pass --study-name)"
            ) from err
        client.update_run(stored, status="RUNNING")
        close_dead_trial_runs(client, stored)
        return stored
    experiment_id = ensure_experiment(client, cfg)
    sha, dirty = git_commit()
    spec = plan.spec
    tags = {
        PARENT_TAG: "parent",
        "superad.study": spec.study,
        "superad.optuna_study": plan.study_name,
        "superad.storage": safe_url(plan.storage_url),
        "superad.profile": plan.profile,
        "superad.kind": spec.kind,
        "superad.git_commit": sha,
        "superad.git_dirty": str(dirty).lower(),
        "mlflow.source.git.commit": sha,
        "mlflow.note.content": spec.description,
        "version.optuna": importlib.metadata.version("optuna"),
    }
    run = client.create_run(experiment_id, run_name=plan.study_name, tags=tags)
    run_id = run.info.run_id
    params = {
        "study_file": str(spec.source or ""),
        "kind": spec.kind,
        "profile": plan.profile,
        "seeds": json.dumps(list(spec.seeds)),
        "splits": json.dumps(list(spec.splits)),
        "n_trials": str(plan.n_trials),
        "overrides": json.dumps([*spec.overrides, *plan.base_overrides])[:6000],
    }
    if spec.kind == "grid":
        params["rows"] = json.dumps([r.name for r in spec.rows])
    for key, value in params.items():
        client.log_param(run_id, key, value)
    if spec.source is not None:
        client.log_text(run_id, Path(spec.source).read_text(encoding="utf-8"), SPEC_ARTIFACT)
    study.set_user_attr(PARENT_ATTR, run_id)
    return run_id


def table_hash(table: pd.DataFrame) -> str:
    """Stable short hash of a table's content."""
    return hashlib.sha256(table.to_csv(index=False).encode()).hexdigest()[:12]


def publish_table(
    plan: SweepPlan,
    parent_run_id: str,
    table: pd.DataFrame,
    markdown: str,
    chart_png: Path,
    summary_metrics: dict[str, float],
) -> str:
    """Log the table (MLflow table + CSV + Markdown), the chart and summary metrics on the parent run.

    Returns the MLflow table's artifact path. ``log_table`` appends to an existing file, so an unchanged
    table is not logged twice and a changed one (the study grew) gets a file of its own.
    """
    client = MlflowClient(tracking_uri(experiment_config(plan)))
    digest = table_hash(table)
    tags = client.get_run(parent_run_id).data.tags
    if tags.get(TABLE_HASH_TAG) == digest and tags.get(TABLE_TAG):
        return tags[TABLE_TAG]
    artifact = "tables/results.json" if not tags.get(TABLE_TAG) else f"tables/results-{digest}.json"
    client.log_table(parent_run_id, data=table, artifact_file=artifact)
    client.log_text(parent_run_id, table.to_csv(index=False), "tables/results.csv")
    client.log_text(parent_run_id, markdown + "\n", MARKDOWN_ARTIFACT)
    client.log_artifact(parent_run_id, str(chart_png), "charts")
    stamp = int(time.time() * 1000)
    batch = [mlflow.entities.Metric(k, v, stamp, 0) for k, v in summary_metrics.items()]
    for start in range(0, len(batch), 500):
        client.log_batch(parent_run_id, metrics=batch[start : start + 500])
    client.set_tag(parent_run_id, TABLE_TAG, artifact)
    client.set_tag(parent_run_id, TABLE_HASH_TAG, digest)
    return artifact


def load_units(client: MlflowClient, run_id: str, splits: tuple[str, ...]) -> dict[str, pd.DataFrame]:
    """A cell run's per-unit scores (``units/<split>.csv``, written by the final evaluation) per split;
    splits the run logged none for are absent (a run of an older version, or a test objective)."""
    if not run_id:
        return {}
    try:
        logged = {a.path for a in client.list_artifacts(run_id, "units")}
    except mlflow.exceptions.MlflowException:
        return {}
    out = {}
    for split in splits:
        if f"units/{split}.csv" in logged:
            out[split] = pd.read_csv(download_artifact(client, run_id, f"units/{split}.csv"))
    return out


def publish_claims(plan: SweepPlan, parent_run_id: str, claims: pd.DataFrame) -> None:
    """Log the claims' verdicts on the parent run: MLflow table ``tables/claims.json`` (+ CSV) and one tag
    ``superad.verdict.<n>`` per line, so the runs list shows them."""
    if claims.empty:
        return
    client = MlflowClient(tracking_uri(experiment_config(plan)))
    tags = client.get_run(parent_run_id).data.tags
    digest = table_hash(claims)
    if tags.get(CLAIMS_HASH_TAG) == digest:
        return
    artifact = "tables/claims.json" if not tags.get(CLAIMS_TAG) else f"tables/claims-{digest}.json"
    client.log_table(parent_run_id, data=claims, artifact_file=artifact)
    client.log_text(parent_run_id, claims.to_csv(index=False), "tables/claims.csv")
    for i, line in enumerate(claims.to_dict("records")):
        client.set_tag(
            parent_run_id, f"superad.verdict.{i}", f"{line['claim']} [{line['split']}]: {line['verdict']}"
        )
    client.set_tag(parent_run_id, CLAIMS_TAG, artifact)
    client.set_tag(parent_run_id, CLAIMS_HASH_TAG, digest)


def finish_parent(plan: SweepPlan, parent_run_id: str, status: str) -> None:
    """Mark the parent run FINISHED (study complete), FAILED or KILLED."""
    MlflowClient(tracking_uri(experiment_config(plan))).set_terminated(parent_run_id, status)


def download_artifact(client: MlflowClient, run_id: str, path: str) -> Path:
    """Download one artifact of a run into a temporary folder; returns the local file."""
    folder = tempfile.mkdtemp(prefix="superad-report-")
    previous = os.environ.get("MLFLOW_ENABLE_ARTIFACTS_PROGRESS_BAR")
    os.environ["MLFLOW_ENABLE_ARTIFACTS_PROGRESS_BAR"] = "false"  # one small file: no bar in the report
    try:
        return Path(client.download_artifacts(run_id, path, folder))
    finally:
        if previous is None:
            del os.environ["MLFLOW_ENABLE_ARTIFACTS_PROGRESS_BAR"]
        else:
            os.environ["MLFLOW_ENABLE_ARTIFACTS_PROGRESS_BAR"] = previous
