"""The study queue: which cells are done, pending or failed, and the claim of the next trial.

Every function that changes the queue (``prepare_queue``, ``claim_next``) must run while the caller
holds the study's ``StudyLock``; then the read-check-write sequences below cannot interleave between
workers, whatever the database (SQLite has no row locks for Optuna's own claim to rely on).

A *cell* is the unit that must finish exactly once: a grid cell (``row=bev,seed=0``) or one search trial
(``trial=7``; a retry of trial 7 keeps that key). Its trials, identified by the user attr ``superad.cell``,
are looked at together: one COMPLETE (or, in a search, PRUNED) trial means done; a RUNNING or WAITING
one means pending; otherwise the cell is re-queued (an Optuna trial enqueued with the same parameters)
if the invocation has just started (a resume) or its last worker died (stale heartbeat, up to
``max_retries`` times per invocation). A cell whose objective raised stays failed until the next
invocation, so a deterministic bug does not loop.
"""

from __future__ import annotations

import datetime as dt
import enum
import warnings
from collections import defaultdict
from dataclasses import dataclass, field
from typing import Any

import optuna
from optuna.trial import FrozenTrial, TrialState

from superad.sweeps.plan import SweepPlan, cell_key, config_digest

CELL_ATTR = "superad.cell"
"""Trial user attr: the cell the trial belongs to."""
FINGERPRINT_ATTR = "superad.fingerprint"
"""Trial user attr: fingerprint of the cell's resolved config."""
ERROR_ATTR = "superad.error"
"""Trial user attr: the objective's exception (set before the trial is failed)."""
WORKER_ATTR = "superad.worker"
"""Trial user attr: ``host:pid:token`` of the worker that ran it."""
METRICS_ATTR = "superad.metrics"
"""Trial user attr: the final metrics dict (``<split>/<METRIC>`` -> fraction)."""
RUN_ATTR = "superad.mlflow_run_id"
"""Trial user attr: the trial's nested MLflow run."""
KIND_ATTR = "superad.kind"
"""Study user attr: ``grid`` or ``tpe`` (a study name cannot switch kind)."""
SPEC_ATTR = "superad.study"
"""Study user attr: the study file's ``study`` name."""
PARENT_ATTR = "superad.parent_run_id"
"""Study user attr: the MLflow parent run of the study."""


class SweepStateError(RuntimeError):
    """The stored study does not fit the current definition (different kind, or another config)."""


class ClaimStatus(enum.Enum):
    """What a worker should do next."""

    CLAIMED = "claimed"
    """Run the claimed trial."""
    WAIT = "wait"
    """Nothing to claim now, but cells run elsewhere (or may die and come back): poll again."""
    DONE = "done"
    """Every cell is done."""
    BLOCKED = "blocked"
    """Nothing left to run here; some cells failed with an error (resume to retry them)."""


@dataclass
class Claim:
    """The result of ``claim_next``: a status and, when claimed, the trial and its cell's settings."""

    status: ClaimStatus
    """What to do next."""
    trial: optuna.Trial | None = None
    """The claimed trial (RUNNING, heartbeat recorded, parameters suggested)."""
    cell: str = ""
    """Cell key of the claimed trial."""
    variant: str = ""
    """Config variant of the claimed trial."""
    overrides: tuple[str, ...] = ()
    """Dotted overrides of the claimed trial."""
    waiting_for: tuple[str, ...] = ()
    """Under WAIT: the trials being waited for, each as ``trial N CELL on WORKER``."""


@dataclass
class CellState:
    """The trials of one cell, sorted by trial number."""

    key: str
    """Cell key."""
    trials: list[FrozenTrial] = field(default_factory=list)
    """All trials that carry this cell key."""

    def finished(self, kind: str) -> FrozenTrial | None:
        """The first trial that finished the cell (COMPLETE; in a search also PRUNED)."""
        ok = (TrialState.COMPLETE,) if kind == "grid" else (TrialState.COMPLETE, TrialState.PRUNED)
        return next((t for t in self.trials if t.state in ok), None)

    @property
    def pending(self) -> bool:
        """A trial of the cell is queued or running."""
        return any(t.state in (TrialState.RUNNING, TrialState.WAITING) for t in self.trials)

    @property
    def failures(self) -> list[FrozenTrial]:
        """Failed trials of the cell."""
        return [t for t in self.trials if t.state == TrialState.FAIL]


@dataclass
class QueueSummary:
    """Counts over the study's cells (for the progress bar and the final report)."""

    total: int
    """Cells the study needs finished."""
    done: int
    """Cells finished."""
    running: int
    """Cells with a RUNNING trial."""
    queued: int
    """Cells waiting for a worker."""
    failed: dict[str, str]
    """Cells whose latest trial failed, with the error (or 'worker died')."""


def open_study(plan: SweepPlan, storage: optuna.storages.BaseStorage, *, create: bool) -> optuna.Study:
    """The plan's study with its sampler and pruner (created when ``create`` and missing)."""
    spec = plan.spec
    if spec.kind == "grid":
        # The grid is recorded with the study, but cells are enqueued and claimed under the lock instead
        # of letting GridSampler pick them: its pick is not atomic across processes (duplicates).
        sampler: optuna.samplers.BaseSampler = optuna.samplers.GridSampler(spec.grid(), seed=0)
        pruner: optuna.pruners.BasePruner = optuna.pruners.NopPruner()
        direction = "maximize"
    else:
        search = spec.search
        assert search is not None
        sampler = search_sampler(plan, 0)
        direction = search.direction
        if search.prune_metric is None:
            pruner = optuna.pruners.NopPruner()
        else:
            pruner = optuna.pruners.MedianPruner(
                n_startup_trials=search.pruner.startup_trials, n_warmup_steps=search.pruner.warmup_epochs
            )
    kwargs: dict[str, Any] = dict(study_name=plan.study_name, storage=storage, sampler=sampler, pruner=pruner)
    if create:
        study = optuna.create_study(direction=direction, load_if_exists=True, **kwargs)
    else:
        study = optuna.load_study(**kwargs)
    attrs = study.user_attrs
    if attrs.get(KIND_ATTR, spec.kind) != spec.kind or attrs.get(SPEC_ATTR, spec.study) != spec.study:
        raise SweepStateError(
            f"study {plan.study_name!r} in {plan.storage_url} holds a {attrs.get(KIND_ATTR)} study of "
            f"{attrs.get(SPEC_ATTR)!r}, not a {spec.kind} study of {spec.study!r}; pass --study-name"
        )
    if create and KIND_ATTR not in attrs:
        study.set_user_attr(KIND_ATTR, spec.kind)
        study.set_user_attr(SPEC_ATTR, spec.study)
    return study


def search_sampler(plan: SweepPlan, number: int) -> optuna.samplers.TPESampler:
    """The TPE sampler that proposes search trial ``number``, seeded from ``search.sampler_seed`` and it.

    Every worker holds its own sampler; with one shared seed, workers at the same point of the history
    proposed identical parameters. Seeding per trial number makes a proposal a function of the seed, the
    number and the trials finished so far (so a one-worker search is reproducible) and never a copy.
    """
    search = plan.spec.search
    assert search is not None
    return optuna.samplers.TPESampler(seed=(search.sampler_seed * 1_000_003 + number) % 2**32)


def cell_states(study: optuna.Study) -> dict[str, CellState]:
    """The study's trials grouped by cell key (trials without one, e.g. added by hand, are ignored)."""
    cells: dict[str, CellState] = defaultdict(lambda: CellState(""))
    for trial in study.get_trials(deepcopy=False):
        key = trial.user_attrs.get(CELL_ATTR)
        if key is None:
            continue
        state = cells[key]
        state.key = key
        state.trials.append(trial)
    for state in cells.values():
        state.trials.sort(key=lambda t: t.number)
    return dict(cells)


def _died(trial: FrozenTrial) -> bool:
    """A failed trial without an error attr: its worker stopped beating (killed, crashed, lost)."""
    return trial.state == TrialState.FAIL and ERROR_ATTR not in trial.user_attrs


def _may_requeue(state: CellState, *, resume: bool, started_at: dt.datetime, max_retries: int) -> bool:
    if resume:
        return True
    recent = [t for t in state.failures if t.datetime_complete and t.datetime_complete >= started_at]
    if not recent or not _died(state.failures[-1]):
        return False
    return sum(_died(t) for t in recent) <= max_retries


def _check_fingerprint(plan: SweepPlan, state: CellState, expected: str) -> None:
    for trial in state.trials:
        if trial.state == TrialState.FAIL:
            continue
        stored = trial.user_attrs.get(FINGERPRINT_ATTR)
        if stored != expected:
            raise SweepStateError(
                f"study {plan.study_name!r}: cell {state.key} (trial {trial.number}) "
                "was run with another config "
                f"(fingerprint {stored} != {expected}: the profile, variant or overrides changed); "
                "start a new study with --study-name"
            )


def _requeue(study: optuna.Study, state: CellState, params: dict[str, Any], fingerprint: str | None) -> None:
    attrs: dict[str, Any] = {CELL_ATTR: state.key}
    if fingerprint is not None:
        attrs[FINGERPRINT_ATTR] = fingerprint
    study.enqueue_trial(params, user_attrs=attrs)


def update_queue(
    study: optuna.Study, plan: SweepPlan, *, resume: bool, started_at: dt.datetime
) -> dict[str, CellState]:
    """Fail stale trials and enqueue every cell that needs a (new) trial. Hold the study lock.

    ``resume`` (the start of an invocation) re-queues every unfinished cell, failed ones included.
    """
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", optuna.exceptions.ExperimentalWarning)
        optuna.storages.fail_stale_trials(study)
    states = cell_states(study)
    max_retries = plan.options.max_retries
    if plan.spec.kind == "grid":
        for cell in plan.cells:
            state = states.setdefault(cell.key, CellState(cell.key))
            _check_fingerprint(plan, state, cell.fingerprint)
            if state.finished("grid") or state.pending:
                continue
            if not state.trials or _may_requeue(
                state, resume=resume, started_at=started_at, max_retries=max_retries
            ):
                _requeue(study, state, cell.params, cell.fingerprint)
    else:
        for state in states.values():
            if state.finished("tpe") or state.pending or not state.failures:
                continue
            if _may_requeue(state, resume=resume, started_at=started_at, max_retries=max_retries):
                _requeue(study, state, dict(state.failures[-1].params), None)
    return cell_states(study)


def summarize(study: optuna.Study, plan: SweepPlan) -> QueueSummary:
    """Counts of done, running, queued and failed cells."""
    kind = plan.spec.kind
    states = cell_states(study)
    if kind == "grid":
        states = {c.key: states.get(c.key, CellState(c.key)) for c in plan.cells}
    done = sum(1 for s in states.values() if s.finished(kind))
    running = sum(1 for s in states.values() if any(t.state == TrialState.RUNNING for t in s.trials))
    queued = sum(
        1
        for s in states.values()
        if not s.finished(kind)
        and any(t.state == TrialState.WAITING for t in s.trials)
        and not any(t.state == TrialState.RUNNING for t in s.trials)
    )
    failed = {
        key: s.failures[-1].user_attrs.get(ERROR_ATTR, "worker died (no heartbeat)")
        for key, s in states.items()
        if s.failures and not s.finished(kind) and not s.pending
    }
    total = len(plan.cells) if kind == "grid" else plan.n_trials
    return QueueSummary(total=total, done=min(done, total), running=running, queued=queued, failed=failed)


def claim_next(study: optuna.Study, plan: SweepPlan, *, worker: str, started_at: dt.datetime) -> Claim:
    """Claim the next trial for ``worker``, or say why there is none. Hold the study lock."""
    states = update_queue(study, plan, resume=False, started_at=started_at)
    kind = plan.spec.kind
    waiting = study.get_trials(deepcopy=False, states=(TrialState.WAITING,))
    fresh_search = False
    if not waiting:
        live = [s for s in states.values() if s.finished(kind) or s.pending or s.failures]
        if kind == "tpe" and len(live) < plan.n_trials:
            fresh_search = True
        elif any(s.pending for s in states.values()):
            return Claim(ClaimStatus.WAIT, waiting_for=_running_trials(states))
        elif any(not s.finished(kind) for s in states.values() if kind == "tpe" or s.key in _grid_keys(plan)):
            return Claim(ClaimStatus.BLOCKED)
        else:
            return Claim(ClaimStatus.DONE)
    # Under the lock nobody else creates trials, so the next number is known before ask() samples it.
    expected = len(study.get_trials(deepcopy=False)) if fresh_search else waiting[0].number
    if fresh_search:
        study.sampler = search_sampler(plan, expected)
    with warnings.catch_warnings():
        # Optuna warns that heartbeats are meant for Study.optimize; we beat ourselves (worker.Heartbeat).
        warnings.filterwarnings("ignore", message="Heartbeat of storage is supposed", category=UserWarning)
        trial = study.ask()
    if trial.number != expected:
        # The oldest WAITING trial (or the next new one) is ours; anything else means the lock was bypassed.
        raise SweepStateError(f"claimed trial {trial.number}, expected trial {expected}")
    storage = study._storage
    storage.record_heartbeat(trial._trial_id)  # type: ignore[attr-defined]
    trial.set_user_attr(WORKER_ATTR, worker)
    if kind == "grid":
        row = trial.suggest_categorical("row", [r.name for r in plan.spec.rows])
        seed = trial.suggest_categorical("seed", list(plan.spec.seeds))
        cell = plan.cell(cell_key({"row": row, "seed": seed}))
        if trial.user_attrs.get(CELL_ATTR) != cell.key:
            raise SweepStateError(
                f"trial {trial.number} is queued as {trial.user_attrs.get(CELL_ATTR)}, not {cell.key}"
            )
        return Claim(ClaimStatus.CLAIMED, trial, cell.key, cell.variant, cell.overrides)
    search = plan.spec.search
    assert search is not None
    values = {name: trial.suggest_float(name, p.low, p.high, log=p.log) for name, p in search.params.items()}
    overrides = plan.search_overrides(values)
    key = trial.user_attrs.get(CELL_ATTR) or f"trial={trial.number}"
    trial.set_user_attr(CELL_ATTR, key)
    trial.set_user_attr(FINGERPRINT_ATTR, config_digest(plan.profile, search.variant, overrides))
    return Claim(ClaimStatus.CLAIMED, trial, key, search.variant, overrides)


def _running_trials(states: dict[str, CellState]) -> tuple[str, ...]:
    """The RUNNING trials of all cells, named with the worker that claimed each."""
    return tuple(
        f"trial {t.number} {s.key} on {t.user_attrs.get(WORKER_ATTR, '?')}"
        for s in states.values()
        for t in s.trials
        if t.state == TrialState.RUNNING
    )


def _grid_keys(plan: SweepPlan) -> set[str]:
    return {c.key for c in plan.cells}
