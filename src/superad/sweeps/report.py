"""``superad report``: a study's results table, read back from its MLflow parent run.

A complete study has its table as an MLflow table artifact; it is rendered exactly as the sweep printed
it. A study still running (or stopped) has none yet: the report then builds a partial table from the
finished nested runs' metrics and says so.
"""

from __future__ import annotations

import json
from pathlib import Path

import pandas as pd
import yaml
from mlflow.entities import Run
from mlflow.tracking import MlflowClient

from superad.paths import default_tracking_uri
from superad.sweeps.results import CellResult, ablation_table, claims_table, render_table, search_table
from superad.sweeps.spec import StudySpec, spec_from_mapping
from superad.sweeps.tracking import (
    MARKDOWN_ARTIFACT,
    PARENT_TAG,
    SPEC_ARTIFACT,
    TABLE_TAG,
    download_artifact,
    load_units,
)
from superad.tracking.server import TrackingServerError, check_tracking_server


class ReportError(LookupError):
    """No parent run, or no table, for the requested study."""


def find_parent_run(client: MlflowClient, study: str, profile: str | None = None) -> Run:
    """The latest parent run of ``study`` (optionally of one profile), across all experiments."""
    experiments = [e.experiment_id for e in client.search_experiments()]
    if not experiments:
        raise ReportError(f"the tracking store {client.tracking_uri} has no experiments")
    where = f"tags.`{PARENT_TAG}` = 'parent' and tags.`superad.study` = '{study}'"
    if profile:
        where += f" and tags.`superad.profile` = '{profile}'"
    runs = client.search_runs(
        experiments, filter_string=where, order_by=["attributes.start_time DESC"], max_results=1
    )
    if runs:
        return runs[0]
    every = client.search_runs(experiments, filter_string=f"tags.`{PARENT_TAG}` = 'parent'", max_results=1000)
    known = sorted({r.data.tags.get("superad.study", "?") for r in every})
    which = f"study {study!r}" + (f" with profile {profile!r}" if profile else "")
    raise ReportError(f"no sweep of {which} in {client.tracking_uri} (studies there: {known or 'none'})")


def load_spec(client: MlflowClient, run: Run) -> StudySpec:
    """The study definition logged on the parent run."""
    path = download_artifact(client, run.info.run_id, SPEC_ARTIFACT)
    return spec_from_mapping(
        yaml.safe_load(path.read_text(encoding="utf-8")), source=f"run {run.info.run_id}:{SPEC_ARTIFACT}"
    )


def load_table(client: MlflowClient, run: Run, tag: str = TABLE_TAG) -> pd.DataFrame:
    """The parent run's MLflow table named by ``tag`` (default the results, ``tables/results.json``;
    ``CLAIMS_TAG``: the claims' verdicts), as written by ``MlflowClient.log_table``."""
    path = download_artifact(client, run.info.run_id, run.data.tags[tag])
    payload = json.loads(path.read_text(encoding="utf-8"))
    return pd.DataFrame(payload["data"], columns=payload["columns"])


def child_runs(client: MlflowClient, run: Run) -> list[Run]:
    """The finished nested runs of a parent run."""
    where = f"tags.`mlflow.parentRunId` = '{run.info.run_id}' and attributes.status = 'FINISHED'"
    return client.search_runs([run.info.experiment_id], filter_string=where, max_results=10000)


def partial_table(
    client: MlflowClient, run: Run, spec: StudySpec
) -> tuple[pd.DataFrame, str, pd.DataFrame | None]:
    """A table from the finished nested runs (for a study without a published table), a note, and the
    claims so far (grid; from the runs' per-unit scores)."""
    children = child_runs(client, run)
    if spec.kind == "grid":
        results, seen = [], set()
        for child in sorted(children, key=lambda r: r.info.start_time):
            tags = child.data.tags
            key = (tags.get("superad.param.row"), tags.get("superad.param.seed"))
            if None in key or key in seen:
                continue
            seen.add(key)
            units = load_units(client, child.info.run_id, spec.splits)
            results.append(
                CellResult(str(key[0]), int(str(key[1])), child.data.metrics, child.info.run_id, units)
            )
        complete = [
            r
            for r in results
            if all(f"{s}/{m}" in r.metrics for s in spec.splits for m in spec.table.columns)
        ]
        table = ablation_table(spec, complete)
        total = len(spec.rows) * len(spec.seeds)
        note = f"PARTIAL: {len(complete)}/{total} cells finished; the sweep has not published its table yet."
        return table, note, claims_table(spec, complete)
    assert spec.search is not None
    trials = [
        {
            "number": int(c.data.tags.get("superad.trial", -1)),
            "state": "COMPLETE",
            "value": c.data.metrics.get(spec.search.metric),
            "params": {
                k.removeprefix("superad.param."): float(v)
                for k, v in c.data.tags.items()
                if k.startswith("superad.param.")
            },
            "run_id": c.info.run_id,
        }
        for c in children
    ]
    note = f"PARTIAL: {len(trials)} finished trial runs; the sweep is not complete."
    return search_table(spec, trials), note, None


def report_text(
    study: str, *, profile: str | None = None, tracking_uri: str | None = None, fmt: str = "markdown"
) -> str:
    """The study's table as Markdown (``markdown``) or CSV (``csv``), from the latest parent run."""
    if fmt not in ("markdown", "csv"):
        raise ValueError(f"report format must be markdown or csv, got {fmt!r}")
    uri = tracking_uri or default_tracking_uri()
    if uri.startswith("sqlite:///") and not Path(uri.removeprefix("sqlite:///")).is_file():
        # Opening a missing sqlite store would create an empty one; say there is nothing instead.
        raise ReportError(f"no MLflow store at {uri} (run a sweep first, or set MLFLOW_TRACKING_URI)")
    try:
        check_tracking_server(uri)
    except TrackingServerError as err:
        raise ReportError(str(err)) from None
    client = MlflowClient(uri)
    run = find_parent_run(client, study, profile)
    spec = load_spec(client, run).for_profile(run.data.params.get("profile"))
    if run.data.tags.get(TABLE_TAG):
        table, note, claims = load_table(client, run), "", None
    else:
        table, note, claims = partial_table(client, run, spec)
    if fmt == "csv":
        return table.to_csv(index=False).rstrip("\n")
    tags = run.data.tags
    if tags.get(TABLE_TAG):
        # A complete study: exactly the Markdown the sweep published (table, notes and verdicts).
        body = download_artifact(client, run.info.run_id, MARKDOWN_ARTIFACT).read_text(encoding="utf-8")
    else:
        body = render_table(spec, table, note=note, claims=claims)
    header = (
        f"study {study} (profile {tags.get('superad.profile', '?')}, Optuna study "
        f"{tags.get('superad.optuna_study', '?')}, MLflow parent run {run.info.run_id}, {run.info.status})"
    )
    return f"{header}\n\n{body.rstrip()}"
