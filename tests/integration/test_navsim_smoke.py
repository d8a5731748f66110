"""``superad train data.source=navsim`` on the NAVSIM fixture at the smoke profile, then ``superad
evaluate`` on its checkpoint: the real-data path runs end to end with the same model and scorer."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pandas as pd
import pytest

from superad_navsim.fixture import FIXTURE_SPLIT, FixtureConfig, write_fixture


def _superad(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, "-m", "superad.cli", *args],
        env={**os.environ, "OMP_NUM_THREADS": "1"},
        capture_output=True,
        text=True,
        timeout=600,
    )


@pytest.mark.slow
def test_train_and_evaluate_on_the_navsim_fixture(tmp_path: Path) -> None:
    # 30 frames at stride 1: 17 scenes, enough for the smoke profile's 8 anchors.
    root = write_fixture(tmp_path / "navsim", FixtureConfig(num_frames=30))
    source = [
        "data.source=navsim",
        f"data.navsim_root={root}",
        f"data.navsim_log_split={FIXTURE_SPLIT}",
        "data.navsim_frame_interval=1",
        f"data.cache_dir={tmp_path / 'data'}",
    ]
    done = _superad("train", "--config", "smoke", "--variant", "bev", "eval.splits=[navtest]", *source)
    assert done.returncode == 0, done.stdout[-3000:] + done.stderr[-3000:]
    line = next(s for s in done.stdout.splitlines() if s.startswith("run ") and "checkpoint" in s)
    checkpoint = Path(line.split("checkpoint ")[1].split()[0])
    assert checkpoint.is_file()
    # The generated world was never built: no superad-scenes cache exists.
    assert not (tmp_path / "data" / "scenes").exists()

    out = tmp_path / "eval"
    done = _superad("evaluate", "--checkpoint", str(checkpoint), "--split", "navtest", "--out", str(out))
    assert done.returncode == 0, done.stdout[-3000:] + done.stderr[-3000:]
    metrics = json.loads((out / "metrics.json").read_text())
    assert 0.0 <= metrics["navtest/EPDMS"] <= 1.0
    table = pd.read_csv(out / "results.csv")
    assert {"model", "human"} <= set(table["method"]), table.to_string()
    # The human plan is the logged future: it must drive on the fixture's road and collide with nothing.
    human = table[table["method"] == "human"].iloc[0]
    assert human["NC"] == pytest.approx(1.0) and human["DAC"] == pytest.approx(1.0)
