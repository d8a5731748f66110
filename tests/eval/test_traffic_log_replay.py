"""`traffic='log-replay'` scores exactly what the evaluator scored before reactive traffic existed.

The evaluator at BEFORE_REACTIVE (main just before the reactive agents landed) scores the same scenes in
a child process; every per-token metric and the aggregate must agree bit for bit with this tree's log
replay, one-stage and two-stage (where the default is now reactive). The default traffic is checked to
resolve to log replay one-stage and to reactive two-stage.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
from dataclasses import replace
from pathlib import Path

import pytest
from benchmarks.baseline_rev import REPO, extract_package_sources

from superad_eval import ScorerConfig, Traffic, run_baseline, save_scoring_scenes
from superad_eval.handbuilt import demo_scenes

BEFORE_REACTIVE = "5c00989"

_CHILD = """
import json, sys
from superad_eval import load_scoring_scenes, run_baseline
scenes = load_scoring_scenes(sys.argv[1])
out = {}
for split in ("navtest", "navhard"):
    for agent in ("constant_velocity", "pdm_closed"):
        r = run_baseline(agent, scenes, split=split)
        out[f"{split}/{agent}"] = {
            "tokens": {t: {k: repr(v) for k, v in row.metrics.items()} for t, row in r.tokens.items()},
            "aggregate": {k: repr(v) for k, v in r.aggregate.items()},
        }
json.dump(out, open(sys.argv[2], "w"))
"""


def _two_stage_scenes():
    """Demo scenes (one log of 4 frames with 40 objects) plus a stage-2 pair following frames 1 and 2."""
    scenes = demo_scenes(4, seed=3, n_agents=24)
    a, b = scenes["demo-00001"], scenes["demo-00002"]
    prev = replace(
        a, token="s2-prev", stage=2, parent_token=a.token, previous_token="", human_trajectory=None
    )
    now = replace(
        b, token="s2-now", stage=2, parent_token=b.token, previous_token="s2-prev", human_trajectory=None
    )
    return {**scenes, prev.token: prev, now.token: now}


def _rows(result):
    return {
        "tokens": {t: {k: repr(v) for k, v in row.metrics.items()} for t, row in result.tokens.items()},
        "aggregate": {k: repr(v) for k, v in result.aggregate.items()},
    }


def test_log_replay_matches_the_evaluator_before_reactive_traffic(tmp_path: Path) -> None:
    if subprocess.run(
        ["git", "-C", str(REPO), "cat-file", "-e", BEFORE_REACTIVE], capture_output=True
    ).returncode:
        pytest.skip(f"revision {BEFORE_REACTIVE} is not in this checkout")
    scenes = _two_stage_scenes()
    path = tmp_path / "scenes.npz"
    save_scoring_scenes(path, scenes)
    old_src = extract_package_sources(BEFORE_REACTIVE, "packages/eval/src", tmp_path)
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(old_src), os.environ.get("PYTHONPATH", "")])}
    env["OMP_NUM_THREADS"] = "1"
    out = tmp_path / "old.json"
    subprocess.run([sys.executable, "-c", _CHILD, str(path), str(out)], check=True, env=env)
    old = json.loads(out.read_text())
    log = ScorerConfig(traffic=Traffic.LOG_REPLAY)
    for split in ("navtest", "navhard"):
        for agent in ("constant_velocity", "pdm_closed"):
            new = _rows(run_baseline(agent, scenes, split=split, config=log))
            assert new == old[f"{split}/{agent}"], f"{split}/{agent}"
    # The default follows NAVSIM v2: one-stage stays log replay, two-stage turns reactive.
    assert (
        _rows(run_baseline("constant_velocity", scenes, split="navtest")) == old["navtest/constant_velocity"]
    )
    reactive = run_baseline(
        "constant_velocity", scenes, split="navhard", config=ScorerConfig(traffic="reactive")
    )
    default = run_baseline("constant_velocity", scenes, split="navhard")
    assert _rows(default) == _rows(reactive)
