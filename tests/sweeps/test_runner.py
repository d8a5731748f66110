"""run_sweep end to end with a cheap objective: real Optuna storage, lock, MLflow runs, table, report."""

from __future__ import annotations

import datetime as dt
import io
import math
import threading
from pathlib import Path
from types import ModuleType

import pandas as pd
import pytest
from mlflow.tracking import MlflowClient

from superad.cli import main
from superad.paths import default_tracking_uri
from superad.sweeps.plan import SweepOptions, build_plan
from superad.sweeps.report import report_text
from superad.sweeps.runner import prepare, run_sweep
from superad.sweeps.scheduler import ClaimStatus, SweepStateError, claim_next
from superad.sweeps.spec import load_study_spec
from superad.sweeps.storage import StudyLock, default_storage_url
from superad.sweeps.worker import SweepWorker

CELLS = ["row=bev,seed=0", "row=bev,seed=1", "row=full,seed=0", "row=full,seed=1"]


def _done_cells(objectives: ModuleType, tmp_path: Path) -> list[str]:
    return sorted(
        e["cell"] for e in objectives.read_log(tmp_path / "objective-log.jsonl") if e["event"] == "done"
    )


def test_sweep_runs_every_cell_once_and_publishes_the_table(
    grid_file: Path, objectives: ModuleType, fast_options: dict, tmp_path: Path, capsys: pytest.CaptureFixture
) -> None:
    spec = load_study_spec(grid_file)
    result = run_sweep(spec, SweepOptions(**fast_options), objective=objectives.fake_objective)

    assert result.complete, result.problems
    assert _done_cells(objectives, tmp_path) == CELLS
    assert objectives.trial_states() == {c: ["COMPLETE"] for c in CELLS}

    # Our lines are mean and sample std over the seeds of the closed-form metrics, in percent.
    table = result.table.set_index(["row", "source", "split"])
    for row in ("bev", "full"):
        for split in ("navhard", "navsafe"):
            values = [100 * objectives.expected_metric(row, s, split, "EPDMS") for s in (0, 1)]
            line = table.loc[(row, "ours", split)]
            assert line["EPDMS"] == pytest.approx(sum(values) / 2)
            assert line["EPDMS std"] == pytest.approx(abs(values[0] - values[1]) / math.sqrt(2))
            assert line["n"] == 2
    assert table.loc[("full", "paper", "NAVSIM navhard+navsafe")]["DAC"] == pytest.approx(83.75)
    assert "paper (NAVSIM navhard+navsafe)" in result.table_text
    assert all(p.is_file() for p in result.artifacts.values())

    # MLflow: one parent run with the table, and one nested run per cell under it.
    client = MlflowClient(default_tracking_uri())
    parent = client.get_run(result.parent_run_id)
    assert parent.info.status == "FINISHED"
    assert parent.data.tags["superad.table_artifact"] == "tables/results.json"
    assert parent.data.metrics["full/navsafe/EPDMS"] == pytest.approx(
        table.loc[("full", "ours", "navsafe")]["EPDMS"]
    )
    children = client.search_runs(
        [parent.info.experiment_id], filter_string=f"tags.`mlflow.parentRunId` = '{result.parent_run_id}'"
    )
    assert sorted(c.data.tags["superad.cell"] for c in children) == CELLS
    artifacts = {a.path for a in client.list_artifacts(result.parent_run_id, "tables")}
    assert {"tables/results.json", "tables/results.csv", "tables/results.md"} <= artifacts

    # Every row has an interval from the cells' per-unit scores; the claims got their verdicts.
    line = table.loc[("full", "ours", "navhard")]
    assert line["EPDMS lo"] < line["EPDMS"] < line["EPDMS hi"]
    claims = pd.read_csv(result.artifacts["claims"]).set_index(["claim", "split"])
    gap = 100 * (objectives.ROW_BASE["full"] - objectives.ROW_BASE["bev"])
    for split in ("navhard", "navsafe"):
        assert claims.loc[("full > bev on EPDMS", split), "diff"] == pytest.approx(gap)
        assert claims.loc[("full > bev on EPDMS", split), "verdict"] == "reproduced"
    assert claims.loc[("bev > full on navhard DAC", "navhard"), "verdict"] == "refuted"
    assert parent.data.tags["superad.claims_artifact"] == "tables/claims.json"
    assert "**reproduced**" in result.table_text and "**refuted**" in result.table_text

    # The report reads the same table back from MLflow, also through the `superad report` command.
    text = report_text("test-grid")
    assert result.table_text in text
    assert result.parent_run_id in text
    assert main(["report", "--study", "test-grid"]) == 0
    assert result.table_text in capsys.readouterr().out
    assert main(["report", "--study", "test-grid", "--format", "csv"]) == 0
    # MLflow's JSON table keeps 10 significant digits; the values are the sweep's up to that.
    read_back = pd.read_csv(io.StringIO(capsys.readouterr().out))
    expected = pd.read_csv(io.StringIO(result.table.to_csv(index=False)))
    pd.testing.assert_frame_equal(read_back, expected, check_dtype=False, rtol=1e-9)
    assert main(["report", "--study", "nope"]) == 2
    assert "no sweep of study 'nope'" in capsys.readouterr().err


def test_rerunning_a_complete_study_runs_nothing(
    grid_file: Path, objectives: ModuleType, fast_options: dict, tmp_path: Path
) -> None:
    spec = load_study_spec(grid_file)
    first = run_sweep(spec, SweepOptions(**fast_options), objective=objectives.fake_objective)
    second = run_sweep(spec, SweepOptions(**fast_options), objective=objectives.fake_objective)
    assert second.complete and second.parent_run_id == first.parent_run_id
    assert _done_cells(objectives, tmp_path) == CELLS  # no cell ran twice
    assert second.table.equals(first.table)
    client = MlflowClient(default_tracking_uri())
    path = client.download_artifacts(first.parent_run_id, "tables/results.json", str(tmp_path / "dl"))
    assert Path(path).read_text().count('"ours"') == 4  # logged once, not appended again


def test_dead_worker_trial_is_detected_and_rerun_without_duplicates(
    grid_file: Path, objectives: ModuleType, fast_options: dict, tmp_path: Path
) -> None:
    """A worker claims a cell and dies (no heartbeat, no tell): the sweep re-runs that cell once."""
    spec = load_study_spec(grid_file)
    options = SweepOptions(**fast_options)
    plan = build_plan(spec, options, storage_url=default_storage_url())
    study, _ = prepare(plan, dt.datetime.now())
    lock = StudyLock(plan.storage_url, plan.study_name)
    with lock:
        ghost = claim_next(study, plan, worker="ghost:1:dead", started_at=dt.datetime.now())
    assert ghost.status is ClaimStatus.CLAIMED and ghost.cell == CELLS[0]

    result = run_sweep(spec, options, objective=objectives.fake_objective)

    assert result.complete, result.problems
    assert _done_cells(objectives, tmp_path) == CELLS
    states = objectives.trial_states()
    assert states[CELLS[0]] == ["FAIL", "COMPLETE"]
    assert all(states[c] == ["COMPLETE"] for c in CELLS[1:])


def test_grace_wait_names_the_trial_its_worker_and_the_grace_period(
    grid_file: Path, objectives: ModuleType, fast_options: dict, caplog: pytest.LogCaptureFixture
) -> None:
    """While a dead worker's trial is still RUNNING the sweep says which trial, whose, and how long."""
    spec = load_study_spec(grid_file)
    # A grace period longer than the other cells take, even on a loaded machine: with the fixture's 2 s
    # the ghost's trial could be re-queued before the sweep runs out of work, and then nothing waits.
    fast_options = {**fast_options, "grace_period": 10}
    options = SweepOptions(**fast_options)
    plan = build_plan(spec, options, storage_url=default_storage_url())
    study, _ = prepare(plan, dt.datetime.now())
    with StudyLock(plan.storage_url, plan.study_name):
        ghost = claim_next(study, plan, worker="ghost:1:dead", started_at=dt.datetime.now())

    with caplog.at_level("INFO", logger="superad"):
        result = run_sweep(spec, options, objective=objectives.fake_objective)

    assert result.complete, result.problems
    waits = [r.getMessage() for r in caplog.records if "waiting for" in r.getMessage()]
    assert len(waits) == 1, waits  # one line for the whole wait, not one per poll
    assert f"trial {ghost.trial.number} {CELLS[0]} on ghost:1:dead" in waits[0]
    assert f"{fast_options['grace_period']} s after its last heartbeat" in waits[0]


def test_result_of_a_trial_declared_dead_is_dropped_and_the_cell_rerun(
    grid_file: Path,
    objectives: ModuleType,
    fast_options: dict,
    tmp_path: Path,
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    """A worker whose trial was failed by a stale check (it stalled) must not record a second result."""
    monkeypatch.setenv("SWEEP_TEST_DECLARE_DEAD_CELL", "row=full,seed=0")
    result = run_sweep(
        load_study_spec(grid_file), SweepOptions(**fast_options), objective=objectives.fake_objective
    )
    assert result.complete, result.problems
    states = objectives.trial_states()
    assert states["row=full,seed=0"] == ["FAIL", "COMPLETE"]
    assert _done_cells(objectives, tmp_path).count("row=full,seed=0") == 2  # ran twice, recorded once


def test_failed_cell_leaves_the_study_incomplete_and_a_resume_reruns_only_it(
    grid_file: Path,
    objectives: ModuleType,
    fast_options: dict,
    tmp_path: Path,
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    spec = load_study_spec(grid_file)
    monkeypatch.setenv("SWEEP_TEST_FAIL_CELL", "row=bev,seed=1")
    first = run_sweep(spec, SweepOptions(**fast_options), objective=objectives.fake_objective)
    assert not first.complete and first.table is None
    assert any("row=bev,seed=1" in p and "planned failure" in p for p in first.problems)
    assert MlflowClient(default_tracking_uri()).get_run(first.parent_run_id).info.status == "FAILED"

    assert _done_cells(objectives, tmp_path) == [c for c in CELLS if c != "row=bev,seed=1"]  # others went on

    monkeypatch.delenv("SWEEP_TEST_FAIL_CELL")
    second = run_sweep(spec, SweepOptions(**fast_options), objective=objectives.fake_objective)
    assert second.complete, second.problems
    assert _done_cells(objectives, tmp_path) == CELLS  # only the failed cell ran again
    states = objectives.trial_states()
    assert states["row=bev,seed=1"] == ["FAIL", "COMPLETE"]


def test_fail_fast_stops_at_the_first_error(
    grid_file: Path,
    objectives: ModuleType,
    fast_options: dict,
    tmp_path: Path,
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    monkeypatch.setenv("SWEEP_TEST_FAIL_CELL", "row=bev,seed=1")
    spec = load_study_spec(grid_file)
    result = run_sweep(
        spec, SweepOptions(**fast_options, fail_fast=True), objective=objectives.fake_objective
    )
    assert not result.complete
    assert _done_cells(objectives, tmp_path) == ["row=bev,seed=0"]


def test_report_of_an_unfinished_study_is_a_labelled_partial_table(
    grid_file: Path, objectives: ModuleType, fast_options: dict, monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.setenv("SWEEP_TEST_FAIL_CELL", "row=full,seed=1")
    run_sweep(load_study_spec(grid_file), SweepOptions(**fast_options), objective=objectives.fake_objective)
    text = report_text("test-grid")
    assert "PARTIAL: 3/4 cells finished" in text
    assert "ours, navhard (n=1)" in text and "ours, navhard (n=2)" in text


def test_changed_config_is_refused_on_resume(
    grid_file: Path, objectives: ModuleType, fast_options: dict
) -> None:
    spec = load_study_spec(grid_file)
    run_sweep(spec, SweepOptions(**fast_options), objective=objectives.fake_objective)
    changed = SweepOptions(**fast_options, overrides=("optim.lr=0.01",))
    with pytest.raises(SweepStateError, match="another config"):
        run_sweep(spec, changed, objective=objectives.fake_objective)
    renamed = SweepOptions(**fast_options, overrides=("optim.lr=0.01",), study_name="test-grid-lr")
    assert run_sweep(spec, renamed, objective=objectives.fake_objective).complete


def test_report_names_the_known_studies_when_one_is_missing(
    grid_file: Path, objectives: ModuleType, fast_options: dict
) -> None:
    run_sweep(load_study_spec(grid_file), SweepOptions(**fast_options), objective=objectives.fake_objective)
    with pytest.raises(LookupError, match=r"no sweep of study 'nope'.*test-grid"):
        report_text("nope")


def test_two_workers_in_threads_split_the_cells_without_duplicates(
    grid_file: Path, objectives: ModuleType, fast_options: dict, tmp_path: Path
) -> None:
    """Two workers on one sqlite storage, racing for claims (threads: same code path as processes)."""
    spec = load_study_spec(grid_file)
    plan = build_plan(spec, SweepOptions(**fast_options), storage_url=default_storage_url())
    started = dt.datetime.now()
    _, parent = prepare(plan, started)
    workers = [
        SweepWorker(plan, objectives.fake_objective, parent_run_id=parent, started_at=started)
        for _ in range(2)
    ]
    reports: list = []
    threads = [threading.Thread(target=lambda w=w: reports.append(w.run())) for w in workers]
    for thread in threads:
        thread.start()
    for thread in threads:
        thread.join(timeout=120)
    assert sorted(c for r in reports for c in r.completed) == CELLS
    assert _done_cells(objectives, tmp_path) == CELLS
    assert objectives.trial_states() == {c: ["COMPLETE"] for c in CELLS}


def test_sweep_command_reports_bad_input_in_one_line(tmp_path: Path, capsys: pytest.CaptureFixture) -> None:
    bad = tmp_path / "bad.yaml"
    bad.write_text("study: x\nkind: grid\n")
    assert main(["sweep", str(bad)]) == 2
    err = capsys.readouterr().err
    assert err.startswith("superad sweep: error: ") and str(bad) in err and len(err.splitlines()) == 1
    assert main(["sweep", str(tmp_path / "missing.yaml")]) == 2
    assert "does not exist" in capsys.readouterr().err


def test_finished_study_writes_its_results_file_and_refreshes_the_readme_copy(
    grid_file: Path, objectives: ModuleType, fast_options: dict, tmp_path: Path
) -> None:
    from superad.readme_copies import begin_marker, end_marker, readme_copy

    docs, readme = tmp_path / "docs" / "results", tmp_path / "README.md"
    name = "test-grid-smoke.md"
    readme.write_text(f"intro\n{begin_marker(name, 'make x')}\nstale table\n{end_marker(name)}\nrest\n")
    options = SweepOptions(**fast_options, docs_dir=docs, readme=readme)
    result = run_sweep(load_study_spec(grid_file), options, objective=objectives.fake_objective)

    assert result.complete, result.problems
    body = (docs / name).read_text()
    assert body.startswith("Written by `superad sweep ")
    assert "--profile smoke --workers 1`" in body and "this invocation ran 4 of the 4 cells" in body
    assert result.table_text.strip() in body  # the study's table, intervals and verdicts, verbatim
    assert "reproduced" in body
    assert (docs / "test-grid-smoke.png").read_bytes() == result.artifacts["png"].read_bytes()
    text = readme.read_text()
    assert readme_copy(text, name) == body
    assert text.startswith("intro\n") and text.endswith(f"{end_marker(name)}\nrest\n")


def test_readme_refresh_needs_the_docs_folder(tmp_path: Path) -> None:
    with pytest.raises(ValueError, match="docs_dir"):
        SweepOptions(readme=tmp_path / "README.md")
