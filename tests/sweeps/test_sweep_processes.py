"""The scheduling properties with real processes: spawned workers on one sqlite storage, and a SIGKILL."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from collections import Counter
from pathlib import Path
from types import ModuleType

import pytest

from superad.sweeps.plan import SweepOptions
from superad.sweeps.runner import run_sweep
from superad.sweeps.spec import load_study_spec

CELLS = ["row=bev,seed=0", "row=bev,seed=1", "row=full,seed=0", "row=full,seed=1"]


@pytest.mark.slow
def test_two_worker_processes_run_each_cell_exactly_once(
    grid_file: Path,
    objectives: ModuleType,
    fast_options: dict,
    tmp_path: Path,
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    # Each worker's first trial waits until both workers have started one: the two really overlap.
    monkeypatch.setenv("SWEEP_TEST_BARRIER", "2")
    result = run_sweep(
        load_study_spec(grid_file),
        SweepOptions(**fast_options, workers=2),
        objective=objectives.fake_objective,
    )
    assert result.complete, result.problems
    events = objectives.read_log(tmp_path / "objective-log.jsonl")
    starts = Counter(e["cell"] for e in events if e["event"] == "start")
    assert starts == Counter(CELLS), starts  # no cell started twice, none lost
    assert len({e["pid"] for e in events}) == 2
    assert os.getpid() not in {e["pid"] for e in events}
    assert objectives.trial_states() == {c: ["COMPLETE"] for c in CELLS}


_SWEEP_SCRIPT = """
import sys
import sweep_objectives
from superad.sweeps.plan import SweepOptions
from superad.sweeps.runner import run_sweep
from superad.sweeps.spec import load_study_spec
options = SweepOptions(heartbeat_interval=1, grace_period=2, poll_interval=0.2, progress=False)
run_sweep(load_study_spec(sys.argv[1]), options, objective=sweep_objectives.fake_objective)
"""


@pytest.mark.slow
def test_killed_sweep_resumes_and_finishes_without_duplicates(
    grid_file: Path, objectives: ModuleType, fast_options: dict, tmp_path: Path
) -> None:
    log = tmp_path / "objective-log.jsonl"
    env = {
        **os.environ,
        "SWEEP_TEST_HANG_CELL": "row=full,seed=0",
        "PYTHONPATH": str(Path(objectives.__file__).parent),
    }
    proc = subprocess.Popen([sys.executable, "-c", _SWEEP_SCRIPT, str(grid_file)], env=env)
    try:
        deadline = time.monotonic() + 120
        while not any(e["event"] == "hang" for e in objectives.read_log(log)):
            assert proc.poll() is None, "the sweep ended before reaching the hanging cell"
            assert time.monotonic() < deadline, "the sweep never reached the hanging cell"
            time.sleep(0.2)
        proc.send_signal(signal.SIGKILL)  # no cleanup: the trial stays RUNNING with a stopped heartbeat
        proc.wait(timeout=30)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert objectives.trial_states()["row=full,seed=0"] == ["RUNNING"]

    result = run_sweep(
        load_study_spec(grid_file), SweepOptions(**fast_options), objective=objectives.fake_objective
    )

    assert result.complete, result.problems
    events = objectives.read_log(log)
    done = Counter(e["cell"] for e in events if e["event"] == "done")
    starts = Counter(e["cell"] for e in events if e["event"] == "start")
    assert done == Counter(CELLS)  # every cell finished exactly once
    assert starts == Counter({**Counter(CELLS), "row=full,seed=0": 2})  # only the killed cell ran again
    states = objectives.trial_states()
    assert states["row=full,seed=0"] == ["FAIL", "COMPLETE"]
    assert all(states[c] == ["COMPLETE"] for c in CELLS if c != "row=full,seed=0")
