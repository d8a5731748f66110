"""Writing an uncertainty report: files in a folder (CSV and Markdown tables, PNG figures) and the same
in MLflow (a table, the figures as artifacts, the headline numbers as metrics)."""

from __future__ import annotations

import math
import time
from pathlib import Path

import mlflow
from mlflow.tracking import MlflowClient

from superad.evaluation.uncertainty_figures import reliability_figure, scene_figure, strata_figure
from superad.evaluation.uncertainty_report import SIGNALS, UncertaintyResult
from superad_eval.results import ResultsTable

#: Artifact folder (in MLflow and under a run folder) of the reports: ``uncertainty/<split>/``.
UNCERTAINTY_DIR = "uncertainty"


def write_report(
    result: UncertaintyResult, split: str, folder: Path, extent: tuple[float, float, float, float]
) -> list[Path]:
    """Write ``folder/<split>/``: ``strata.csv`` and ``strata.md`` (the stratified table),
    ``reliability.csv``, ``reliability.png``, ``strata.png`` and ``scene_NN_<token>.png`` per kept scene.
    Returns the files written."""
    out = folder / split
    out.mkdir(parents=True, exist_ok=True)
    files = [out / "strata.csv", out / "strata.md", out / "reliability.csv"]
    result.strata.to_csv(files[0], index=False)
    frame = result.strata
    rows = tuple(
        tuple(v.item() if hasattr(v, "item") else v for v in r) for r in frame.itertuples(index=False)
    )
    ResultsTable(tuple(frame.columns), rows).to_markdown(files[1])
    result.reliability.to_csv(files[2], index=False)
    files.append(reliability_figure(result, split, out / "reliability.png"))
    files.append(strata_figure(result, split, out / "strata.png"))
    for i, scene in enumerate(result.scenes):
        files.append(scene_figure(scene, extent, out / f"scene_{i:02d}_{scene.token}.png"))
    return files


def headline_metrics(result: UncertaintyResult, split: str) -> dict[str, float]:
    """``<split>/unc/ECE`` and ``<split>/unc/AUROC_<signal>`` over every pixel (finite ones only)."""
    row = result.strata[result.strata["stratum"] == "all"].iloc[0]
    out = {f"{split}/unc/ECE": float(result.ece)}
    out.update({f"{split}/unc/AUROC_{s}": float(row[f"AUROC_{s}"]) for s in SIGNALS})
    return {k: v for k, v in out.items() if math.isfinite(v)}


def log_report(
    client: MlflowClient, run_id: str, split: str, files: list[Path], result: UncertaintyResult
) -> None:
    """Log a written report to the run: every file under ``uncertainty/<split>/``, the stratified table
    as an MLflow table, the headline numbers as metrics."""
    for path in files:
        client.log_artifact(run_id, str(path), f"{UNCERTAINTY_DIR}/{split}")
    client.log_table(run_id, data=result.strata, artifact_file=f"{UNCERTAINTY_DIR}/{split}/strata.json")
    now = int(time.time() * 1000)
    metrics = [
        mlflow.entities.Metric(k, v, now, 0) for k, v in sorted(headline_metrics(result, split).items())
    ]
    client.log_batch(run_id, metrics=metrics)
