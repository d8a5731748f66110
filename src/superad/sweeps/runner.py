"""``run_sweep``: prepare a study, run its workers, and publish the results table when it is complete.

One invocation: (1) under the study lock, create or load the Optuna study, create or reuse its MLflow
parent run and queue every unfinished cell; (2) run ``options.workers`` workers (in this process when 1,
else spawned processes) while a progress bar follows the storage; (3) when every cell is done, build the
table from the trials, write CSV / Markdown / PNG under ``<runs>/sweeps/<study>/`` and log them on the
parent run. Other invocations (shells, machines) may work on the same storage at the same time.
"""

from __future__ import annotations

import datetime as dt
import multiprocessing as mp
import time
from dataclasses import dataclass, field
from pathlib import Path

import optuna
import pandas as pd
from mlflow.tracking import MlflowClient
from tqdm import tqdm
from tqdm.contrib.logging import logging_redirect_tqdm

from superad.paths import runs_dir
from superad.sweeps.chart import ablation_chart, search_chart
from superad.sweeps.docs import write_results_doc
from superad.sweeps.objective import Objective, train_and_evaluate
from superad.sweeps.plan import SweepOptions, SweepPlan, build_plan
from superad.sweeps.preflight import power_text
from superad.sweeps.results import (
    CellResult,
    ablation_table,
    claims_table,
    render_table,
    search_table,
    std_column,
    units_note,
)
from superad.sweeps.reuse import CheckpointIndex, reuse_text
from superad.sweeps.scheduler import (
    CELL_ATTR,
    METRICS_ATTR,
    RUN_ATTR,
    QueueSummary,
    cell_states,
    open_study,
    summarize,
    update_queue,
)
from superad.sweeps.spec import StudySpec
from superad.sweeps.storage import StudyLock, default_storage_url, make_storage
from superad.sweeps.tracking import (
    ensure_parent_run,
    experiment_config,
    finish_parent,
    load_units,
    publish_claims,
    publish_table,
)
from superad.sweeps.worker import LOG, SweepWorker, configure_logging, worker_main
from superad.tracking.mlflow_run import tracking_uri


@dataclass
class SweepResult:
    """What ``run_sweep`` did and produced."""

    study_name: str
    """Optuna study name."""
    parent_run_id: str
    """MLflow parent run."""
    complete: bool
    """Every cell is done and the table was published."""
    summary: QueueSummary
    """Cell counts at the end."""
    table: pd.DataFrame | None = None
    """The results table (complete studies only)."""
    table_text: str = ""
    """The table as Markdown (what the CLI prints)."""
    artifacts: dict[str, Path] = field(default_factory=dict)
    """Local copies of the published files: csv, md, png."""
    problems: list[str] = field(default_factory=list)
    """Why the study is not complete (failed cells, cells still running elsewhere)."""
    wall_s: float = 0.0
    """Wall time of this invocation in seconds."""
    power_text: str = ""
    """The power estimate printed before training (grid studies with claims)."""


def output_dir(plan: SweepPlan) -> Path:
    """Local folder of a study's published files: ``<runs>/sweeps/<study name>``."""
    return runs_dir() / "sweeps" / plan.study_name


def prepare(plan: SweepPlan, started_at: dt.datetime) -> tuple[optuna.Study, str]:
    """Create or load the study, its parent run, and queue every unfinished cell (under the lock)."""
    opts = plan.options
    storage = make_storage(
        plan.storage_url, heartbeat_interval=opts.heartbeat_interval, grace_period=opts.grace_period
    )
    lock = StudyLock(plan.storage_url, plan.study_name)
    try:
        with lock:
            study = open_study(plan, storage, create=True)
            parent = ensure_parent_run(plan, study)
            update_queue(study, plan, resume=True, started_at=started_at)
    finally:
        lock.dispose()
    return study, parent


def startup_reuse(plan: SweepPlan, study: optuna.Study) -> str:
    """What the study will reuse (``superad.sweeps.reuse.reuse_text``), for its unfinished cells."""
    states = cell_states(study)
    unfinished = [c.key for c in plan.cells if not (c.key in states and states[c.key].finished("grid"))]
    index = CheckpointIndex(tracking_uri(experiment_config(plan))) if plan.reuse else None
    return reuse_text(plan, unfinished, index)


def grid_results(study: optuna.Study, plan: SweepPlan) -> list[CellResult]:
    """Final metrics and per-unit scores of every finished planned cell (its first COMPLETE trial)."""
    results = []
    client = MlflowClient(tracking_uri(experiment_config(plan)))
    states = cell_states(study)
    for cell in plan.cells:
        state = states.get(cell.key)
        trial = state.finished("grid") if state else None
        if trial is not None:
            metrics = trial.user_attrs[METRICS_ATTR]
            run_id = trial.user_attrs.get(RUN_ATTR, "")
            units = load_units(client, run_id, plan.spec.splits)
            results.append(CellResult(cell.params["row"], cell.params["seed"], metrics, run_id, units))
    return results


def search_trials(study: optuna.Study) -> list[dict[str, object]]:
    """Finished trials of a search (one per cell: the one that finished it) as plain dicts."""
    trials = []
    for state in cell_states(study).values():
        trial = state.finished("tpe")
        if trial is not None:
            trials.append(
                {
                    "number": trial.number,
                    "state": trial.state.name,
                    "value": trial.value,
                    "params": dict(trial.params),
                    "run_id": trial.user_attrs.get(RUN_ATTR, ""),
                }
            )
    return trials


def build_table(study: optuna.Study, plan: SweepPlan) -> tuple[pd.DataFrame, pd.DataFrame | None, str]:
    """The study's results table from its trials, its claims table (grid) and a note on what is missing."""
    if plan.spec.kind != "grid":
        return search_table(plan.spec, search_trials(study)), None, ""
    results = grid_results(study, plan)
    return (
        ablation_table(plan.spec, results),
        claims_table(plan.spec, results),
        units_note(plan.spec, results),
    )


def summary_metrics(spec: StudySpec, table: pd.DataFrame) -> dict[str, float]:
    """Parent-run metrics: ``<row>/<split>/<METRIC>`` means and ``..._std`` (grid), or the best value."""
    metrics: dict[str, float] = {}
    if spec.kind == "grid":
        for line in table[table["source"] == "ours"].to_dict("records"):
            for metric in spec.table.columns:
                metrics[f"{line['row']}/{line['split']}/{metric}"] = float(line[metric])
                if pd.notna(line[std_column(metric)]):
                    metrics[f"{line['row']}/{line['split']}/{metric}_std"] = float(line[std_column(metric)])
    else:
        assert spec.search is not None
        complete = table[table["state"] == "COMPLETE"]
        if len(complete):
            metrics[f"best/{spec.search.metric}"] = float(complete[spec.search.metric].iloc[0])
    return metrics


def publish(
    study: optuna.Study, plan: SweepPlan, parent_run_id: str, wall_s: float = 0.0, cells_run: int = 0
) -> tuple[pd.DataFrame, str, dict[str, Path]]:
    """Build the table, write CSV / Markdown / PNG locally and log them on the parent run; with
    ``options.docs_dir`` also the repository's results file (and its README copy)."""
    table, claims, note = build_table(study, plan)
    text = render_table(plan.spec, table, note=note, claims=claims)
    out = output_dir(plan)
    out.mkdir(parents=True, exist_ok=True)
    paths = {"csv": out / "results.csv", "md": out / "results.md", "png": out / "results.png"}
    table.to_csv(paths["csv"], index=False)
    paths["md"].write_text(text + "\n", encoding="utf-8")
    if plan.spec.kind == "grid":
        ablation_chart(plan.spec, table, paths["png"], claims=claims)
        if claims is not None and not claims.empty:
            paths["claims"] = out / "claims.csv"
            claims.to_csv(paths["claims"], index=False)
    else:
        search_chart(plan.spec, table, paths["png"])
    publish_table(plan, parent_run_id, table, text, paths["png"], summary_metrics(plan.spec, table))
    if claims is not None:
        publish_claims(plan, parent_run_id, claims)
    paths.update(write_results_doc(plan, text, paths["png"], wall_s, cells_run))
    return table, text, paths


class _Progress:
    """A tqdm bar over the study's cells, fed from the storage (so it counts every worker's cells)."""

    def __init__(self, plan: SweepPlan, study: optuna.Study) -> None:
        self.plan = plan
        self.study = study
        first = summarize(study, plan)
        self.bar = tqdm(
            total=first.total,
            initial=first.done,
            desc=plan.study_name,
            unit="cell",
            # None: tqdm turns itself off when stderr is not a terminal (logs get the per-cell lines).
            disable=None if plan.options.progress else True,
            dynamic_ncols=True,
        )
        self._update(first)

    def _update(self, summary: QueueSummary) -> None:
        self.bar.n = summary.done
        self.bar.set_postfix(running=summary.running, queued=summary.queued, failed=len(summary.failed))
        self.bar.refresh()

    def poll(self) -> QueueSummary:
        summary = summarize(self.study, self.plan)
        self._update(summary)
        return summary

    def close(self) -> None:
        self.poll()
        self.bar.close()


def _run_processes(
    plan: SweepPlan, objective: Objective, parent: str, started_at: dt.datetime, progress: _Progress
) -> list[int]:
    ctx = mp.get_context("spawn")  # fork would copy torch/MLflow/SQLAlchemy state into the workers
    stop = ctx.Event()
    procs = [
        ctx.Process(
            target=worker_main, args=(plan, objective, parent, started_at, stop), name=f"sweep-worker-{i}"
        )
        for i in range(plan.options.workers)
    ]
    for proc in procs:
        proc.start()
    try:
        while any(p.is_alive() for p in procs):
            for proc in procs:
                proc.join(timeout=plan.options.poll_interval / len(procs))
            progress.poll()
    except KeyboardInterrupt:
        # Ctrl-C reached the workers too (same process group); they fail their trials and exit.
        stop.set()
        for proc in procs:
            proc.join()
        raise
    return [p.exitcode if p.exitcode is not None else -1 for p in procs]


def run_sweep(
    spec: StudySpec, options: SweepOptions | None = None, *, objective: Objective = train_and_evaluate
) -> SweepResult:
    """Run or resume a study until no cell is left for this invocation; publish the table when complete.

    ``objective`` trains and evaluates one trial (default: ``run_training``); with several workers it must
    be importable by reference (a module-level function), since workers are spawned processes.
    """
    options = options or SweepOptions()
    configure_logging()
    t0 = time.monotonic()
    plan = build_plan(spec, options, storage_url=options.storage or default_storage_url())
    started_at = dt.datetime.now()
    study, parent = prepare(plan, started_at)
    power = power_text(plan, grid_results(study, plan)) if plan.spec.kind == "grid" else ""
    if power:
        print(power + "\n", flush=True)  # before any training: what this study can resolve
    if plan.spec.kind == "grid":
        print(startup_reuse(plan, study) + "\n", flush=True)
    progress = _Progress(plan, study)
    done_before = progress.bar.n
    LOG.info(
        "[%s] %d cells, %d done; storage %s; %d worker(s)",
        plan.study_name, progress.bar.total, progress.bar.n, plan.storage_url, options.workers,
    )  # fmt: skip
    exit_codes: list[int] = []
    try:
        with logging_redirect_tqdm(loggers=[LOG]):
            if options.workers == 1:
                worker = SweepWorker(
                    plan, objective, parent_run_id=parent, started_at=started_at, after_trial=progress.poll
                )
                report = worker.run()
                exit_codes = [1 if report.errors else 0]
            else:
                exit_codes = _run_processes(plan, objective, parent, started_at, progress)
    except KeyboardInterrupt:
        finish_parent(plan, parent, "KILLED")
        progress.close()
        raise
    progress.close()
    summary = summarize(study, plan)
    result = SweepResult(
        plan.study_name,
        parent,
        complete=False,
        summary=summary,
        wall_s=time.monotonic() - t0,
        power_text=power,
    )
    if summary.done == summary.total and not summary.failed:
        # Every invocation on the study gets here at the end; the lock and the table hash make the first
        # one publish and the others find the same table already logged.
        lock = StudyLock(plan.storage_url, plan.study_name)
        try:
            with lock:
                result.table, result.table_text, result.artifacts = publish(
                    study, plan, parent, time.monotonic() - t0, summary.done - done_before
                )
        finally:
            lock.dispose()
        result.complete = True
        finish_parent(plan, parent, "FINISHED")
    else:
        result.problems = _problems(summary, exit_codes)
        finish_parent(plan, parent, "FAILED" if summary.failed else "KILLED")
    result.wall_s = time.monotonic() - t0
    LOG.info(
        "[%s] %s in %.0f s", plan.study_name, "complete" if result.complete else "incomplete", result.wall_s
    )
    return result


def _problems(summary: QueueSummary, exit_codes: list[int]) -> list[str]:
    lines = [f"cell {key} failed: {error}" for key, error in sorted(summary.failed.items())]
    if summary.running or summary.queued:
        lines.append(f"{summary.running} cell(s) still running and {summary.queued} queued on other workers")
    bad = [c for c in exit_codes if c not in (0, 1)]
    if bad:
        lines.append(f"worker process(es) ended abnormally with exit codes {bad}")
    lines.append(f"{summary.done}/{summary.total} cells done; run the same command again to resume")
    return lines


def cell_trial_numbers(study: optuna.Study) -> dict[str, list[tuple[int, str]]]:
    """Cell key -> [(trial number, state name)], for diagnostics and tests."""
    out: dict[str, list[tuple[int, str]]] = {}
    for trial in study.get_trials(deepcopy=False):
        key = trial.user_attrs.get(CELL_ATTR)
        if key is not None:
            out.setdefault(key, []).append((trial.number, trial.state.name))
    return out
