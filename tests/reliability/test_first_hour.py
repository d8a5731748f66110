"""The first hour on a fresh clone: a dashboard before any sweep, quiet set-up."""

from __future__ import annotations

import sqlite3
import subprocess
from pathlib import Path

import optuna

from superad.sweeps.storage import prepare_dashboard


def test_the_dashboard_storage_is_prepared_before_any_sweep(tmp_path: Path) -> None:
    """optuna-dashboard on a missing storage died with ``no such table: version_info`` and left a 0-byte
    ``runs/optuna.db``; ``make dashboard`` now creates the schema first and says there is no study."""
    db = tmp_path / "runs" / "optuna.db"  # runs/ exists (the test fixture), the database does not
    url = f"sqlite:///{db}"
    assert (
        prepare_dashboard(url)
        == f"{url}: no study yet (run `make ablation-unc` or `superad sweep ...` first)"
    )
    tables = {
        row[0] for row in sqlite3.connect(db).execute("select name from sqlite_master where type='table'")
    }
    assert "version_info" in tables
    optuna.create_study(study_name="ablation-unc-cpu", storage=url)
    assert prepare_dashboard(url) == f"{url}: 1 studies (ablation-unc-cpu)"


def test_make_dashboard_prepares_the_storage(repo_root: Path) -> None:
    plan = subprocess.run(
        ["make", "-n", "-C", str(repo_root), "dashboard"], capture_output=True, text=True
    ).stdout
    lines = [
        line for line in plan.splitlines() if "superad.sweeps.storage" in line or "optuna-dashboard" in line
    ]
    assert "-m superad.sweeps.storage" in lines[0] and "optuna-dashboard" in lines[1]


def test_setup_is_quiet_unless_asked(repo_root: Path) -> None:
    """``make test`` printed ~440 lines of pip output first; pip now writes to a log shown on failure."""
    quiet = subprocess.run(
        ["make", "-n", "-B", "-C", str(repo_root), "setup"], capture_output=True, text=True
    ).stdout
    loud = subprocess.run(["make", "-n", "-B", "-C", str(repo_root), "setup", "V=1"], capture_output=True,
                          text=True).stdout  # fmt: skip
    installs = [line for line in quiet.splitlines() if "pip install" in line]
    assert installs and all("> .venv/setup.log 2>&1 || { cat .venv/setup.log" in line for line in installs)
    assert [line for line in loud.splitlines() if "pip install" in line and "setup.log" in line] == []


def test_printed_tables_show_a_dash_for_a_metric_without_data() -> None:
    """``superad train`` / ``evaluate`` printed ``nan`` (EC of navsafe) where the READMEs show a dash."""
    from superad.commands.common import format_metrics_table

    text = format_metrics_table([{"split": "navsafe", "EC": float("nan"), "NC": 0.5}], ["split", "NC", "EC"])
    assert text.splitlines()[-1].split() == ["navsafe", "50.00", "–"]


def test_a_finished_trial_says_what_its_value_is(repo_root: Path) -> None:
    """The sweep log's ``value 0.0726`` did not say of what."""
    from superad.sweeps.plan import SweepOptions, build_plan
    from superad.sweeps.spec import load_study_spec
    from superad.sweeps.storage import default_storage_url
    from superad.sweeps.worker import objective_label

    spec = load_study_spec(repo_root / "sweeps" / "ablation_unc.yaml")
    plan = build_plan(spec, SweepOptions(profile="smoke"), storage_url=default_storage_url())
    assert objective_label(plan) == f"mean EPDMS over {'+'.join(spec.splits)}"
