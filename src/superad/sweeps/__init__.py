"""Optuna studies reproducing the paper's ablations (Tables 3 and 4) and the lambda search, in MLflow.

Entry points: ``load_study_spec(path)`` reads a ``sweeps/*.yaml`` definition, ``run_sweep(spec, options)``
(in ``superad.sweeps.runner``) runs or resumes it, ``report_text(study)`` (in ``superad.sweeps.report``)
prints its table back from MLflow, and ``superad.sweeps.cli.register`` adds ``superad sweep`` and
``superad report``. The runner's modules import Optuna and MLflow; this package root does not.
"""

from __future__ import annotations

from superad.sweeps.objective import Objective, TrialOutcome, TrialRequest
from superad.sweeps.plan import SweepOptions
from superad.sweeps.spec import StudySpec, SweepSpecError, load_study_spec

__all__ = [
    "Objective",
    "StudySpec",
    "SweepOptions",
    "SweepSpecError",
    "TrialOutcome",
    "TrialRequest",
    "load_study_spec",
]
