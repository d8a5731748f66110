"""The ``superad sweep`` and ``superad report`` subcommands (registered into the ``superad`` CLI).

Heavy imports (Optuna, MLflow, torch) happen inside the handlers, so ``superad --help`` stays fast.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path


def register(subparsers: argparse._SubParsersAction) -> None:
    """Add ``sweep`` and ``report`` to the ``superad`` subcommand parsers (each sets ``func``)."""
    sweep = subparsers.add_parser(
        "sweep",
        help="run an Optuna study from a sweeps/*.yaml definition, logged to MLflow",
        description=(
            "Run (or resume) the study defined in STUDY_YAML: an ablation grid (every row at every seed) "
            "or a TPE search. Finished trials are kept; only unfinished ones run. Several invocations, on "
            "one machine or many, may work on the same --storage at once."
        ),
    )
    sweep.add_argument("study_file", metavar="STUDY_YAML", type=Path, help="e.g. sweeps/ablation_unc.yaml")
    sweep.add_argument(
        "--profile", default=None, help="config profile (smoke, cpu, full); default: the file's"
    )
    sweep.add_argument(
        "--workers", type=int, default=1, help="worker processes in this invocation (default 1)"
    )
    sweep.add_argument(
        "--storage",
        default=None,
        help="Optuna storage URL (default sqlite:///<runs>/optuna.db; e.g. postgresql://…)",
    )
    sweep.add_argument("--study-name", default=None, help="Optuna study name (default <study>-<profile>)")
    sweep.add_argument(
        "--override",
        "-o",
        action="append",
        default=[],
        metavar="KEY=VALUE",
        help="config override for every trial",
    )
    sweep.add_argument(
        "--threads", type=int, default=None, help="torch threads per worker (default CPUs / workers)"
    )
    sweep.add_argument(
        "--n-trials", type=int, default=None, help="trial budget of a search (default: the file's)"
    )
    sweep.add_argument("--heartbeat-interval", type=int, default=10, help="seconds between trial heartbeats")
    sweep.add_argument(
        "--grace-period", type=int, default=40, help="seconds without heartbeat before a trial is re-queued"
    )
    sweep.add_argument("--fail-fast", action="store_true", help="stop all workers at the first failed trial")
    sweep.add_argument("--no-progress", action="store_true", help="no progress bar (log lines only)")
    sweep.add_argument(
        "--no-reuse",
        action="store_true",
        help="train every cell, even one whose training identity equals a finished cell's (of any study)",
    )
    sweep.add_argument(
        "--docs",
        type=Path,
        default=None,
        metavar="DIR",
        help="also write the finished study's table to DIR/<study name>.md (+ .png), e.g. docs/results",
    )
    sweep.add_argument(
        "--readme",
        type=Path,
        default=None,
        help="refresh this README's quoted copy of DIR/<study name>.md (needs --docs)",
    )
    sweep.add_argument(
        "--power-only",
        action="store_true",
        help="print the power estimate of the study at --profile (from its power: assumptions) and exit",
    )
    sweep.set_defaults(func=_run_sweep)

    report = subparsers.add_parser(
        "report",
        help="print a study's results table from MLflow",
        description="Print the results table of the latest parent run of a study, read back from MLflow.",
    )
    report.add_argument("--study", required=True, help="study name as in its YAML, e.g. ablation-unc")
    report.add_argument(
        "--profile", default=None, help="only runs of this profile (default: the latest of any)"
    )
    report.add_argument("--tracking-uri", default=None, help="MLflow tracking URI (default as training)")
    report.add_argument("--format", choices=("markdown", "csv"), default="markdown", help="output format")
    report.set_defaults(func=_run_report)


def _fail(command: str, err: Exception) -> int:
    print(f"superad {command}: error: {err}", file=sys.stderr)
    return 2


def _run_sweep(args: argparse.Namespace) -> int:
    from superad.sweeps.scheduler import SweepStateError
    from superad.sweeps.storage import LockTimeout

    try:
        return _sweep(args)
    except (ValueError, LookupError, SweepStateError, LockTimeout) as err:
        # Bad study files, options or stored state: one line naming the culprit, not a traceback.
        return _fail("sweep", err)


def _sweep(args: argparse.Namespace) -> int:
    from superad.sweeps.plan import SweepOptions
    from superad.sweeps.runner import run_sweep
    from superad.sweeps.spec import load_study_spec

    spec = load_study_spec(args.study_file)
    options = SweepOptions(
        profile=args.profile,
        workers=args.workers,
        storage=args.storage,
        study_name=args.study_name,
        overrides=tuple(args.override),
        threads=args.threads,
        n_trials=args.n_trials,
        heartbeat_interval=args.heartbeat_interval,
        grace_period=args.grace_period,
        progress=not args.no_progress,
        fail_fast=args.fail_fast,
        docs_dir=args.docs,
        readme=args.readme,
        reuse=not args.no_reuse,
    )
    if args.power_only:
        from superad.sweeps.plan import build_plan
        from superad.sweeps.preflight import power_text

        text = power_text(build_plan(spec, options, storage_url=""))
        print(text or f"{spec.study}: no claims, nothing to estimate")
        return 0
    result = run_sweep(spec, options)
    if result.table_text:
        print(result.table_text)
    for line in result.problems:
        print(f"superad sweep: {line}", file=sys.stderr)
    return 0 if result.complete else 1


def _run_report(args: argparse.Namespace) -> int:
    from superad.sweeps.report import ReportError, report_text

    try:
        text = report_text(args.study, profile=args.profile, tracking_uri=args.tracking_uri, fmt=args.format)
    except ReportError as err:
        return _fail("report", err)
    print(text)
    return 0
