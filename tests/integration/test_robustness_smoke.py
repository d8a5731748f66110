"""``superad robustness`` end to end on the smoke profile, from a checkpoint trained for one epoch."""

from __future__ import annotations

import os
from pathlib import Path

import pandas as pd
import pytest
from mlflow.tracking import MlflowClient

from superad.cli import main
from superad.paths import runs_dir
from superad.run_folder import train_root
from superad.sweeps.robustness import load_spec

STUDY = Path(__file__).resolve().parents[2] / "sweeps" / "robustness.yaml"


@pytest.fixture(scope="module")
def smoke_checkpoint(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A one-epoch smoke ``bev`` checkpoint scored on navtest only (the conftest's per-test env points
    runs and MLflow at the test's tmp folder, so this module trains in a folder of its own)."""
    folder = tmp_path_factory.mktemp("robustness")
    mp = pytest.MonkeyPatch()
    mp.setenv("SUPERAD_RUNS_DIR", str(folder / "runs"))
    mp.setenv("MLFLOW_TRACKING_URI", f"sqlite:///{folder / 'runs' / 'mlflow.db'}")
    try:
        argv = ["train", "--config", "smoke", "--variant", "bev", "trainer.max_epochs=1",
                "eval.splits=[navtest]", "eval.num_pictures=0",
                f"data.cache_dir={folder / 'data'}"]  # fmt: skip
        assert main(argv) == 0
        (ckpt,) = sorted(train_root().glob("*/checkpoints/best.ckpt"))
    finally:
        mp.undo()
    return ckpt


@pytest.mark.slow  # ~45 s on the loaded 2-core box: one epoch of training, then 6 copies scored
def test_robustness_writes_table_pngs_and_mlflow_run(smoke_checkpoint: Path, tmp_path: Path) -> None:
    docs = tmp_path / "docs"
    argv = ["robustness", str(STUDY), "--profile", "smoke", "--docs", str(docs),
            "--checkpoint", f"bev={smoke_checkpoint}",
            "--checkpoint", f"again={smoke_checkpoint}"]  # fmt: skip
    assert main(argv) == 0
    spec = load_spec(STUDY).for_profile("smoke")
    name = "robustness-smoke"
    text = (docs / f"{name}.md").read_text()
    for metric in spec.metrics:
        png = docs / f"{name}-{metric}.png"
        assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and png.stat().st_size > 5000, metric
        assert f"### {metric}" in text
    table = pd.read_csv(runs_dir() / "sweeps" / name / "robustness.csv")
    assert len(table) == 2 * len(spec.kinds) * len(spec.severities)
    assert table[list(spec.metrics)].notna().all().all()
    assert ((table[["EPDMS", "DAC"]] >= 0) & (table[["EPDMS", "DAC"]] <= 100)).all().all()
    # The same checkpoint twice: the same numbers (inference is deterministic per draw).
    by_row = {r: t.drop(columns="row").reset_index(drop=True) for r, t in table.groupby("row")}
    pd.testing.assert_frame_equal(by_row["bev"], by_row["again"])
    # Severity 0 is one clean copy for every kind; severity 1 changes the images, so perception's ECE moves.
    zero = table[table["severity"] == 0.0]
    assert zero.groupby("row")[list(spec.metrics)].nunique().eq(1).all().all()
    one = table[table["severity"] == 1.0].set_index(["row", "kind"])["ECE"]
    assert (one.round(6) != zero.set_index(["row", "kind"])["ECE"].round(6)).any()

    client = MlflowClient(os.environ["MLFLOW_TRACKING_URI"])
    (run,) = client.search_runs(
        [e.experiment_id for e in client.search_experiments()],
        filter_string=f"attributes.run_name = '{name}'",
    )
    assert run.info.status == "FINISHED"
    charts = {Path(a.path).name for a in client.list_artifacts(run.info.run_id, "charts")}
    assert charts == {f"{name}-{m}.png" for m in spec.metrics}
    tables = {Path(a.path).name for a in client.list_artifacts(run.info.run_id, "tables")}
    assert {"robustness.json", "robustness.csv", "robustness.md"} <= tables
    assert "bev/fog/sev1/EPDMS" in run.data.metrics


def test_bad_checkpoint_argument_is_one_line(tmp_path: Path, capsys: pytest.CaptureFixture) -> None:
    assert main(["robustness", str(STUDY), "--profile", "smoke", "--checkpoint", "bev"]) != 0
    assert "expected ROW=PATH" in capsys.readouterr().err
