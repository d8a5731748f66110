"""Cross-study reuse with the real objective: a smoke study trains, a second only evaluates its checkpoints.

The evaluation of a reused checkpoint is a function of the checkpoint, the config and the inference draw,
so the second study's numbers on a split both score must be the first study's, bit for bit.
"""

from __future__ import annotations

import subprocess
from pathlib import Path

import pytest
from mlflow.tracking import MlflowClient

from superad.paths import default_tracking_uri
from superad.run_folder import read_meta, train_root
from superad.sweeps import reuse
from superad.sweeps.plan import SweepOptions
from superad.sweeps.runner import run_sweep
from superad.sweeps.spec import load_study_spec
from superad.tracking import mlflow_run

STUDY = """\
study: {name}
kind: grid
profile: smoke
seeds: [0, 1]
splits: {splits}
rows:
  - {{name: bev, label: Our BEV Enc}}
table:
  title: Reuse smoke
  columns: [DAC, EPDMS]
"""


def _cells(parent_run_id: str) -> dict[str, object]:
    client = MlflowClient(default_tracking_uri())
    experiment = client.get_run(parent_run_id).info.experiment_id
    runs = client.search_runs([experiment], filter_string=f"tags.`mlflow.parentRunId` = '{parent_run_id}'")
    return {r.data.tags["superad.cell"]: r for r in runs}


@pytest.mark.slow  # two one-epoch smoke trainings, then their evaluation again
def test_second_study_evaluates_the_first_ones_checkpoints(
    tmp_path: Path, smoke_cache_dir: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    # Code identity from a committed one-file repository (the real checkout may have local changes).
    repo = tmp_path / "code"
    (repo / "src" / "superad").mkdir(parents=True)
    (repo / "src" / "superad" / "training.py").write_text("# training\n")
    git = ["git", "-C", str(repo), "-c", "user.email=t@example.org", "-c", "user.name=t"]
    for args in (["init", "-q"], ["add", "-A"], ["commit", "-q", "-m", "code"], ["rev-parse", "HEAD"]):
        head = subprocess.run([*git, *args], capture_output=True, text=True, check=True).stdout.strip()
    monkeypatch.setattr(reuse, "code_repo", lambda: repo)
    monkeypatch.setattr(mlflow_run, "git_commit", lambda: (head, False))

    overrides = ("eval.num_pictures=0", "trainer.max_epochs=1", f"data.cache_dir={smoke_cache_dir}")
    options = SweepOptions(progress=False, overrides=overrides)
    results = []
    for name, splits in (("reuse-a", "[navhard, navsafe]"), ("reuse-b", "[navhard]")):
        path = tmp_path / f"{name}.yaml"
        path.write_text(STUDY.format(name=name, splits=splits))
        results.append(run_sweep(load_study_spec(path), options))
        assert results[-1].complete, results[-1].problems
    first, second = (_cells(r.parent_run_id) for r in results)
    for cell, run in second.items():
        source = first[cell]
        assert run.data.tags["superad.reuse.source_run"] == source.info.run_id
        assert run.data.tags["superad.reuse.source_study"] == "reuse-a-smoke"
        navhard = {k: v for k, v in source.data.metrics.items() if k.startswith("navhard/")}
        assert navhard and {k: run.data.metrics[k] for k in navhard} == navhard
        assert not any(k.startswith("navsafe/") for k in run.data.metrics)
        # Only evaluated: no resume checkpoint, and the best checkpoint is the source's bytes.
        folder = train_root() / run.info.run_id
        assert not (folder / "checkpoints" / "last.ckpt").exists()
        own = Path(read_meta(folder)["checkpoint"])
        original = Path(read_meta(train_root() / source.info.run_id)["checkpoint"])
        assert own.read_bytes() == original.read_bytes()
        assert "val/EPDMS" in source.data.metrics and "val/EPDMS" not in run.data.metrics
