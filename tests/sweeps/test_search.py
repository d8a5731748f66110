"""A TPE search study end to end: budget kept exactly, pruning through the Lightning callback, report."""

from __future__ import annotations

import datetime as dt
import threading
from collections import Counter
from pathlib import Path
from types import ModuleType

import optuna
import pytest

from superad.sweeps.plan import SweepOptions, build_plan
from superad.sweeps.report import report_text
from superad.sweeps.runner import prepare, run_sweep
from superad.sweeps.spec import load_study_spec
from superad.sweeps.storage import default_storage_url, make_storage
from superad.sweeps.worker import SweepWorker

SEARCH_YAML = """\
study: test-search
kind: tpe
profile: smoke
seeds: [0]
splits: [navval]
search:
  variant: full
  n_trials: 6
  metric: navval/EPDMS
  prune_metric: val/EPDMS
  pruner: {startup_trials: 2, warmup_epochs: 0}
  sampler_seed: 3
  params:
    lr: {key: optim.lr, low: 1.0e-5, high: 1.0e-1}
table:
  title: Test search
  columns: [EPDMS]
"""


@pytest.mark.slow
def test_search_finishes_its_budget_once_with_pruning(
    objectives: ModuleType, fast_options: dict, tmp_path: Path
) -> None:
    path = tmp_path / "search.yaml"
    path.write_text(SEARCH_YAML)
    spec = load_study_spec(path)
    result = run_sweep(spec, SweepOptions(**fast_options), objective=objectives.lightning_objective)
    assert result.complete, result.problems

    storage = make_storage(default_storage_url(), heartbeat_interval=1, grace_period=2)
    study = optuna.load_study(study_name="test-search-smoke", storage=storage)
    states = Counter(t.state.name for t in study.trials)
    assert states["COMPLETE"] + states["PRUNED"] == 6 and sum(states.values()) == 6
    assert states["PRUNED"] >= 1, states  # the median pruner acted through the Lightning callback
    for trial in study.trials:
        steps = sorted(trial.intermediate_values)
        # The callback reported every epoch; a pruned trial stopped before the last one.
        assert steps == [0, 1, 2] if trial.state.name == "COMPLETE" else steps in ([0], [0, 1])
        if trial.state.name == "COMPLETE":
            assert trial.value == pytest.approx(objectives.lightning_quality(trial.params["lr"]))
    best = max((t for t in study.trials if t.state.name == "COMPLETE"), key=lambda t: t.value)
    assert result.table["trial"].iloc[0] == best.number
    assert result.table["navval/EPDMS"].iloc[0] == pytest.approx(100 * best.value)
    text = report_text("test-search")
    assert result.table_text in text


def _search_file(tmp_path: Path, n_trials: int) -> Path:
    path = tmp_path / "search.yaml"
    text = SEARCH_YAML.replace("n_trials: 6", f"n_trials: {n_trials}").replace(
        "prune_metric: val/EPDMS", "prune_metric: null"
    )
    path.write_text(text)
    return path


def _params(study_name: str) -> list[float]:
    storage = make_storage(default_storage_url(), heartbeat_interval=1, grace_period=2)
    study = optuna.load_study(study_name=study_name, storage=storage)
    return [t.params["lr"] for t in sorted(study.trials, key=lambda t: t.number)]


def test_parallel_workers_never_propose_the_same_parameters(
    objectives: ModuleType, fast_options: dict, tmp_path: Path
) -> None:
    """Each worker has its own TPE sampler; with one shared seed they proposed identical trials."""
    spec = load_study_spec(_search_file(tmp_path, 6))
    plan = build_plan(spec, SweepOptions(**fast_options), storage_url=default_storage_url())
    started = dt.datetime.now()
    _, parent = prepare(plan, started)
    workers = [
        SweepWorker(plan, objectives.fake_objective, parent_run_id=parent, started_at=started)
        for _ in range(2)
    ]
    threads = [threading.Thread(target=w.run) for w in workers]
    for thread in threads:
        thread.start()
    for thread in threads:
        thread.join(timeout=120)
    values = _params("test-search-smoke")
    assert len(values) == 6 and len(set(values)) == 6, values


def test_one_worker_search_is_reproducible(
    objectives: ModuleType, fast_options: dict, tmp_path: Path
) -> None:
    spec = load_study_spec(_search_file(tmp_path, 4))
    for name in ("first", "second"):
        result = run_sweep(
            spec, SweepOptions(**fast_options, study_name=name), objective=objectives.fake_objective
        )
        assert result.complete, result.problems
    assert _params("first") == _params("second")
    assert len(set(_params("first"))) == 4
