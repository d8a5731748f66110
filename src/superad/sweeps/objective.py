"""What one trial runs: a request naming the cell's config, and the default objective that trains it.

The scheduler turns a claimed Optuna trial into a ``TrialRequest`` (profile, variant, dotted overrides,
the MLflow parent run) and calls an ``Objective`` with it. The default objective, ``train_and_evaluate``,
loads the config and runs ``superad.training.run_training``, whose MLflow run becomes the trial's nested
run. Any other callable with the same signature (importable by reference, for worker processes) can
stand in, e.g. a cheap objective in the scheduler tests.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from superad.config import SuperADConfig
    from superad.sweeps.reuse import ReusedCheckpoint


@dataclass(frozen=True)
class TrialRequest:
    """Everything needed to train and evaluate one trial, as plain values plus live callbacks."""

    study: str
    """Optuna study name (``<study>-<profile>``)."""
    trial_number: int
    """Optuna trial number (unique within the study)."""
    cell: str
    """Cell key, e.g. ``row=bev,seed=0`` (grid) or ``trial=3`` (search)."""
    params: dict[str, Any]
    """The trial's Optuna parameters."""
    profile: str
    """Config profile (``configs/<profile>.yaml``)."""
    variant: str
    """Config variant (``configs/variants/<variant>.yaml``)."""
    overrides: tuple[str, ...]
    """Dotted ``key=value`` overrides, in the order they apply (seed, splits and searched values included)."""
    parent_run_id: str
    """MLflow run id of the study's parent run; the trial's run is nested under it."""
    run_name: str
    """Name of the trial's MLflow run."""
    tags: dict[str, str] = field(default_factory=dict)
    """Tags for the trial's MLflow run (study, cell, row, seed, trial number)."""
    callbacks: Sequence[Any] = ()
    """Lightning callbacks for the fit (the Optuna pruning callback in a search); not picklable."""
    reuse: ReusedCheckpoint | None = None
    """A finished cell with this cell's training identity (``superad.sweeps.reuse``): the objective must
    not train but evaluate that checkpoint (``tags`` already name the source); None: train."""

    def config(self) -> SuperADConfig:
        """The trial's run config."""
        from superad.config import load_config

        return load_config(self.profile, variant=self.variant, overrides=self.overrides)


@dataclass(frozen=True)
class TrialOutcome:
    """What a finished trial reports back."""

    run_id: str
    """MLflow run id of the trial's (nested) run."""
    metrics: dict[str, float]
    """Final metrics keyed ``<split>/<METRIC>`` (e.g. ``navhard/EPDMS``), fractions in [0, 1]."""


#: An objective trains and evaluates one trial; raising ``optuna.TrialPruned`` marks it pruned.
Objective = Callable[[TrialRequest], TrialOutcome]


def train_and_evaluate(request: TrialRequest) -> TrialOutcome:
    """The real objective: ``run_training`` on the request's config, nested under the parent run; with
    ``request.reuse``, only the evaluation of that checkpoint (``evaluate_reused``)."""
    if request.reuse is not None:
        from superad.sweeps.reuse_eval import evaluate_reused

        return evaluate_reused(request, request.reuse)
    from superad.training import run_training

    result = run_training(
        request.config(),
        parent_run_id=request.parent_run_id,
        run_name=request.run_name,
        tags=request.tags,
        callbacks=tuple(request.callbacks),
    )
    return TrialOutcome(run_id=result.run_id, metrics={k: float(v) for k, v in result.metrics.items()})


def objective_reference(objective: Objective) -> str:
    """``module:qualname`` of an objective, for error messages and the study's user attrs."""
    return f"{getattr(objective, '__module__', '?')}:{getattr(objective, '__qualname__', repr(objective))}"
