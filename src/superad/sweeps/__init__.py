"""Optuna studies reproducing the paper's ablations (Tables 3 and 4) and the lambda search, in MLflow.

Entry points: ``load_study_spec(path)`` reads a ``sweeps/*.yaml`` definition, ``run_sweep(spec, options)``
(in ``superad.sweeps.runner``) runs or resumes it, ``report_text(study)`` (in ``superad.sweeps.report``)
prints its table back from MLflow, and ``superad.sweeps.cli.register`` adds ``superad sweep`` and
``superad report``. The runner's modules import Optuna and MLflow; this package root imports nothing
until a name is used (``superad --help`` loads ``superad.sweeps.cli`` through it and must stay fast).
"""

from __future__ import annotations

import importlib
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from superad.sweeps.objective import Objective, TrialOutcome, TrialRequest
    from superad.sweeps.plan import SweepOptions
    from superad.sweeps.spec import StudySpec, SweepSpecError, load_study_spec

#: Exported name -> the module that defines it.
_HOMES = {
    "Objective": "superad.sweeps.objective",
    "TrialOutcome": "superad.sweeps.objective",
    "TrialRequest": "superad.sweeps.objective",
    "SweepOptions": "superad.sweeps.plan",
    "StudySpec": "superad.sweeps.spec",
    "SweepSpecError": "superad.sweeps.spec",
    "load_study_spec": "superad.sweeps.spec",
}


def __getattr__(name: str) -> Any:
    if name not in _HOMES:
        raise AttributeError(f"module 'superad.sweeps' has no attribute {name!r}")
    return getattr(importlib.import_module(_HOMES[name]), name)


__all__ = [
    "Objective",
    "StudySpec",
    "SweepOptions",
    "SweepSpecError",
    "TrialOutcome",
    "TrialRequest",
    "load_study_spec",
]
