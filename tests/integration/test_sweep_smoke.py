"""A real smoke sweep: two rows x two seeds trained with run_training by two worker processes."""

from __future__ import annotations

import math
from pathlib import Path

import pytest
from mlflow.tracking import MlflowClient

from superad.paths import default_tracking_uri
from superad.sweeps.plan import SweepOptions
from superad.sweeps.report import report_text
from superad.sweeps.runner import run_sweep
from superad.sweeps.spec import load_study_spec

STUDY = """\
study: smoke-integration
kind: grid
profile: smoke
seeds: [0, 1]
splits: [navhard, navsafe]
rows:
  - {name: bev, label: Our BEV Enc, paper: {DAC: 73.43, EPDMS: 59.70}}
  - {name: full, label: Ours, paper: {DAC: 83.75, EPDMS: 69.74}}
table:
  title: Smoke integration
  columns: [NC, DAC, DDC, TLC, EPDMS]
"""


@pytest.mark.slow
def test_real_smoke_sweep_trains_every_cell_nested_under_the_parent(
    tmp_path: Path, smoke_cache_dir: Path
) -> None:
    path = tmp_path / "study.yaml"
    path.write_text(STUDY)
    spec = load_study_spec(path)
    overrides = ("eval.num_pictures=0", f"data.cache_dir={smoke_cache_dir}")
    result = run_sweep(spec, SweepOptions(workers=2, progress=False, overrides=overrides))
    assert result.complete, result.problems

    client = MlflowClient(default_tracking_uri())
    parent = client.get_run(result.parent_run_id)
    children = client.search_runs(
        [parent.info.experiment_id], filter_string=f"tags.`mlflow.parentRunId` = '{result.parent_run_id}'"
    )
    assert sorted(c.data.tags["superad.cell"] for c in children) == [
        "row=bev,seed=0", "row=bev,seed=1", "row=full,seed=0", "row=full,seed=1"
    ]  # fmt: skip
    assert all(c.info.status == "FINISHED" for c in children)
    # The training runs are the real ones: their config params say which variant and seed they trained.
    assert {(c.data.params["variant.name"], c.data.params["seed"]) for c in children} == {
        ("bev", "0"), ("bev", "1"), ("full", "0"), ("full", "1")
    }  # fmt: skip
    ours = result.table[result.table["source"] == "ours"]
    assert len(ours) == 4 and (ours["n"] == 2).all()
    for metric in ("NC", "DAC", "DDC", "TLC", "EPDMS"):
        assert all(0.0 <= v <= 100.0 for v in ours[metric]), ours[metric]
        assert all(math.isfinite(v) for v in ours[f"{metric} std"])
    assert result.table_text in report_text("smoke-integration")
