"""One sweep worker: claim a trial under the study lock, run the objective with heartbeats, report back.

Workers are plain processes that share nothing but the storage URL; the same loop serves the runner's
own processes, another shell on the same machine and other machines on a shared database.
"""

from __future__ import annotations

import datetime as dt
import logging
import math
import sys
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from multiprocessing.synchronize import Event

import optuna
from optuna.trial import TrialState

from superad.config import load_config
from superad.sweeps.objective import Objective, TrialOutcome, TrialRequest
from superad.sweeps.plan import SweepPlan
from superad.sweeps.reuse import REUSE_DECLINED_TAG, CheckpointIndex, ReusedCheckpoint, verify
from superad.sweeps.scheduler import (
    ERROR_ATTR,
    METRICS_ATTR,
    RUN_ATTR,
    Claim,
    ClaimStatus,
    claim_next,
    open_study,
)
from superad.sweeps.storage import StudyLock, make_storage, worker_identity
from superad.sweeps.tracking import experiment_config
from superad.tracking.mlflow_run import tracking_uri

LOG = logging.getLogger("superad.sweeps")


def configure_logging() -> None:
    """Per-cell log lines on stderr, unless the application configured logging already."""
    if not LOG.handlers and not logging.getLogger().handlers:
        handler = logging.StreamHandler(sys.stderr)
        handler.setFormatter(logging.Formatter("%(asctime)s %(message)s", "%H:%M:%S"))
        LOG.addHandler(handler)
        LOG.setLevel(logging.INFO)
        LOG.propagate = False


class Heartbeat:
    """Records a trial's heartbeat every ``interval`` seconds on a daemon thread until stopped."""

    def __init__(self, storage: optuna.storages.RDBStorage, trial_id: int, interval: float) -> None:
        self._storage = storage
        self._trial_id = trial_id
        self._interval = interval
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._beat, name=f"heartbeat-{trial_id}", daemon=True)

    def _beat(self) -> None:
        while not self._stop.wait(self._interval):
            try:
                self._storage.record_heartbeat(self._trial_id)
            except Exception as err:  # a missed beat is survivable; the grace period covers several
                LOG.warning("heartbeat of trial id %s failed: %s", self._trial_id, err)

    def __enter__(self) -> Heartbeat:
        self._thread.start()
        return self

    def __exit__(self, *exc: object) -> None:
        self._stop.set()
        self._thread.join()


def required_metrics(plan: SweepPlan) -> list[str]:
    """Metric keys every finished trial must report: the table's columns per split, or the objective."""
    if plan.spec.kind == "grid":
        return [f"{split}/{m}" for split in plan.spec.splits for m in plan.spec.table.columns]
    assert plan.spec.search is not None
    return [plan.spec.search.metric]


def objective_label(plan: SweepPlan) -> str:
    """What ``objective_value`` is, for log lines: the search metric, or ``mean <metric> over <splits>``."""
    if plan.spec.kind == "tpe":
        assert plan.spec.search is not None
        return plan.spec.search.metric
    metric = "EPDMS" if "EPDMS" in plan.spec.table.columns else plan.spec.table.columns[0]
    return f"mean {metric} over {'+'.join(plan.spec.splits)}"


def objective_value(plan: SweepPlan, metrics: dict[str, float]) -> float:
    """The trial's Optuna value: the search metric, or a grid cell's EPDMS averaged over the splits."""
    if plan.spec.kind == "tpe":
        assert plan.spec.search is not None
        return float(metrics[plan.spec.search.metric])
    metric = "EPDMS" if "EPDMS" in plan.spec.table.columns else plan.spec.table.columns[0]
    values = [metrics[f"{split}/{metric}"] for split in plan.spec.splits]
    return float(sum(values) / len(values))


def _check_outcome(plan: SweepPlan, request: TrialRequest, outcome: TrialOutcome) -> float:
    """The trial's value; raises when metrics are missing or the value is not finite."""
    if not isinstance(outcome, TrialOutcome):
        raise TypeError(f"objective returned {type(outcome).__name__}, expected TrialOutcome")
    missing = [k for k in required_metrics(plan) if k not in outcome.metrics]
    if missing:
        raise KeyError(
            f"trial {request.trial_number} ({request.cell}) reported no {missing}; "
            f"it reported {sorted(outcome.metrics)}"
        )
    value = objective_value(plan, outcome.metrics)
    if not math.isfinite(value):
        # Optuna would store a NaN value as a failure without a reason; say which metric it was.
        raise ValueError(f"trial {request.trial_number} ({request.cell}): objective value is {value}")
    return value


def _run_name(study_name: str, number: int, cell: str) -> str:
    """``ablation-unc-cpu-t3-rowbev-seed0``: readable in the MLflow run list."""
    return f"{study_name}-t{number}-{cell.replace(',', '-').replace('=', '')}"


@dataclass
class WorkerReport:
    """What one worker did in this invocation."""

    worker: str
    """Worker identity."""
    completed: list[str] = field(default_factory=list)
    """Cells this worker finished (complete or pruned)."""
    errors: list[str] = field(default_factory=list)
    """Cells whose objective raised here, with the error."""


class SweepWorker:
    """Claims and runs trials of one study until none is left for it."""

    def __init__(
        self,
        plan: SweepPlan,
        objective: Objective,
        *,
        parent_run_id: str,
        started_at: dt.datetime,
        stop: Event | None = None,
        after_trial: Callable[[], object] | None = None,
    ) -> None:
        self.plan = plan
        """The sweep."""
        self.objective = objective
        """Trains and evaluates one trial."""
        self.parent_run_id = parent_run_id
        """MLflow parent run of the study."""
        self.started_at = started_at
        """Start of this invocation (failures before it are from earlier runs)."""
        self.stop = stop
        """Set by the runner to stop claiming (Ctrl-C, or another worker's error under ``fail_fast``)."""
        self.after_trial = after_trial
        """Called after each trial (the in-process progress bar)."""
        self.identity = worker_identity()
        """``host:pid:token`` of this worker."""
        opts = plan.options
        self.storage = make_storage(
            plan.storage_url, heartbeat_interval=opts.heartbeat_interval, grace_period=opts.grace_period
        )
        self.study = open_study(plan, self.storage, create=False)
        self.lock = StudyLock(plan.storage_url, plan.study_name)
        self._index: CheckpointIndex | None = None

    def run(self) -> WorkerReport:
        """Loop: claim, run, report; returns when the study is done or nothing is left for this worker."""
        report = WorkerReport(self.identity)
        announced: tuple[str, ...] | None = None
        try:
            while not (self.stop is not None and self.stop.is_set()):
                with self.lock:
                    claim = claim_next(
                        self.study, self.plan, worker=self.identity, started_at=self.started_at
                    )
                if claim.status in (ClaimStatus.DONE, ClaimStatus.BLOCKED):
                    break
                if claim.status is ClaimStatus.WAIT:
                    if claim.waiting_for != announced:
                        self._log_wait(claim.waiting_for)
                        announced = claim.waiting_for
                    time.sleep(self.plan.options.poll_interval)
                    continue
                announced = None
                error = self._execute(claim)
                if self.after_trial is not None:
                    self.after_trial()
                if error is None:
                    report.completed.append(claim.cell)
                else:
                    report.errors.append(f"{claim.cell}: {error}")
                    if self.plan.options.fail_fast:
                        if self.stop is not None:
                            self.stop.set()
                        break
        finally:
            self.lock.dispose()
        return report

    def _log_wait(self, waiting_for: tuple[str, ...]) -> None:
        # Said once per change of the waited-for set, so a long wait is one line, not one per poll.
        opts = self.plan.options
        LOG.info(
            "[%s] nothing to claim; waiting for %s to finish (a trial whose worker stops beating is "
            "re-queued %d s after its last heartbeat; polling every %g s)",
            self.plan.study_name, ", ".join(waiting_for) or "running trials", opts.grace_period,
            opts.poll_interval,
        )  # fmt: skip

    def _reuse(self, claim: Claim) -> tuple[ReusedCheckpoint | None, str]:
        """The finished cell whose checkpoint this cell takes (checked now), or None and why it trains."""
        if not self.plan.reuse:
            return None, ""
        if self._index is None:
            self._index = CheckpointIndex(tracking_uri(experiment_config(self.plan)))
        cfg = load_config(self.plan.profile, variant=claim.variant, overrides=claim.overrides)
        decision = self._index.decide(cfg)
        if decision.source is None:
            return None, decision.reason
        problem = verify(decision.source, cfg)
        if problem:
            return None, f"{decision.source.describe()} matches but {problem}"
        return decision.source, ""

    def _request(
        self, claim: Claim, trial: optuna.Trial, reuse: ReusedCheckpoint | None = None, declined: str = ""
    ) -> TrialRequest:
        spec = self.plan.spec
        callbacks = []
        if spec.kind == "tpe" and spec.search is not None and spec.search.prune_metric is not None:
            from optuna_integration import PyTorchLightningPruningCallback

            callbacks.append(PyTorchLightningPruningCallback(trial, monitor=spec.search.prune_metric))
        tags = {
            "superad.study": spec.study,
            "superad.optuna_study": self.plan.study_name,
            "superad.trial": str(trial.number),
            "superad.cell": claim.cell,
            **{f"superad.param.{k}": str(v) for k, v in trial.params.items()},
        }
        if reuse is not None:
            tags.update(reuse.tags())
        elif declined:
            tags[REUSE_DECLINED_TAG] = declined[:5000]
        return TrialRequest(
            study=self.plan.study_name,
            trial_number=trial.number,
            cell=claim.cell,
            params=dict(trial.params),
            profile=self.plan.profile,
            variant=claim.variant,
            overrides=claim.overrides,
            parent_run_id=self.parent_run_id,
            run_name=_run_name(self.plan.study_name, trial.number, claim.cell),
            tags=tags,
            callbacks=tuple(callbacks),
            reuse=reuse,
        )

    def _announce(self, claim: Claim, trial: optuna.Trial) -> TrialRequest:
        """The trial's request, with the reuse decided now, and its start logged."""
        name = self.plan.study_name
        reuse, declined = self._reuse(claim)
        if reuse is not None:
            LOG.info(
                "[%s] trial %d %s: started (%s), evaluation only: reuses the checkpoint of %s",
                name, trial.number, claim.cell, self.identity, reuse.describe(),
            )  # fmt: skip
        else:
            LOG.info("[%s] trial %d %s: started (%s)", name, trial.number, claim.cell, self.identity)
            if declined:
                LOG.warning(
                    "[%s] trial %d %s: trains, not reusing: %s", name, trial.number, claim.cell, declined
                )
        return self._request(claim, trial, reuse, declined)

    def _execute(self, claim: Claim) -> str | None:
        """Run a claimed trial to its end; the error text when the objective raised, else None."""
        trial = claim.trial
        assert trial is not None
        name = self.plan.study_name
        start = time.monotonic()
        with Heartbeat(self.storage, trial._trial_id, self.plan.options.heartbeat_interval):
            try:
                request = self._announce(claim, trial)
                outcome = self.objective(request)
                value = _check_outcome(self.plan, request, outcome)
            except optuna.TrialPruned as pruned:
                self._finish(trial, claim, {}, state=TrialState.PRUNED)
                LOG.info("[%s] trial %d %s: pruned (%s)", name, trial.number, claim.cell, pruned)
                return None
            except BaseException as err:
                text = f"{type(err).__name__}: {err}"
                self._finish(trial, claim, {ERROR_ATTR: text[:4000]}, state=TrialState.FAIL)
                LOG.error("[%s] trial %d %s: FAILED: %s", name, trial.number, claim.cell, text, exc_info=err)
                if not isinstance(err, Exception):
                    raise  # KeyboardInterrupt / SystemExit: stop this process after recording the trial
                return text
            attrs = {METRICS_ATTR: dict(outcome.metrics), RUN_ATTR: outcome.run_id}
            if not self._finish(trial, claim, attrs, value=value):
                return None
        LOG.info(
            "[%s] trial %d %s: done in %.0f s, %s = %.4f (run %s)",
            name, trial.number, claim.cell, time.monotonic() - start, objective_label(self.plan), value,
            outcome.run_id,
        )  # fmt: skip
        return None

    def _finish(
        self,
        trial: optuna.Trial,
        claim: Claim,
        attrs: dict[str, object],
        *,
        state: TrialState | None = None,
        value: float | None = None,
    ) -> bool:
        """Record the trial's end; False when another worker had already declared it dead."""
        try:
            for key, item in attrs.items():
                trial.set_user_attr(key, item)
            if state is None:
                self.study.tell(trial, value)
            else:
                self.study.tell(trial, state=state)
        except optuna.exceptions.UpdateFinishedTrialError:
            # Our heartbeats stopped reaching the storage for longer than the grace period (a stalled
            # machine or database), so the trial was failed and its cell re-queued; that copy counts.
            LOG.warning(
                "[%s] trial %d %s: was declared dead while running; its result is dropped, the re-queued "
                "copy of the cell counts",
                self.plan.study_name, trial.number, claim.cell,
            )  # fmt: skip
            return False
        return True


def worker_main(
    plan: SweepPlan, objective: Objective, parent_run_id: str, started_at: dt.datetime, stop: Event | None
) -> None:
    """Entry point of a spawned worker process; exits 1 when one of its trials failed."""
    configure_logging()
    worker = SweepWorker(plan, objective, parent_run_id=parent_run_id, started_at=started_at, stop=stop)
    try:
        report = worker.run()
    except KeyboardInterrupt:
        sys.exit(130)
    sys.exit(1 if report.errors else 0)
