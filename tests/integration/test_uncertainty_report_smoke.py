"""``superad train`` and ``superad evaluate`` write the uncertainty report (smoke profile): files in the
run folder, and in MLflow a table, the figures and the headline metrics."""

from __future__ import annotations

import os
from pathlib import Path

import pandas as pd
from mlflow.tracking import MlflowClient

from superad.cli import main
from superad.evaluation.uncertainty_report import SIGNALS

FILES = ("strata.csv", "strata.md", "reliability.csv", "reliability.png", "strata.png")


def _check_folder(folder: Path, scenes: int) -> None:
    assert {p.name for p in folder.iterdir()} >= set(FILES), sorted(p.name for p in folder.iterdir())
    strata = pd.read_csv(folder / "strata.csv")
    assert set(strata["stratum"]) == {"all", "range", "visibility", "severity"}
    assert {f"AUROC_{s}" for s in SIGNALS} | {"ECE", "mean_sigma", "error_rate"} <= set(strata.columns)
    total = int(strata.loc[strata["stratum"] == "all", "pixels"].iloc[0])
    for stratum in ("range", "visibility", "severity"):
        # Generated scenes label every pixel's visibility and every scene's severity: the bins partition.
        assert strata.loc[strata["stratum"] == stratum, "pixels"].sum() == total, stratum
    assert len(list(folder.glob("scene_*.png"))) == scenes


def test_train_and_evaluate_write_the_uncertainty_report(smoke_cache_dir: Path, capsys) -> None:
    args = [
        "--config", "smoke", "--variant", "full", "trainer.max_epochs=1", "eval.splits=[navhard]",
        "eval.num_pictures=2", f"data.cache_dir={smoke_cache_dir}",
    ]  # fmt: skip
    assert main(["train", *args]) == 0
    line = next(s for s in capsys.readouterr().out.splitlines() if s.startswith("run ") and "checkpoint" in s)
    checkpoint = Path(line.split("checkpoint ")[1].split()[0])
    run_dir = checkpoint.parent.parent
    _check_folder(run_dir / "uncertainty" / "navhard", scenes=2)

    client = MlflowClient(os.environ["MLFLOW_TRACKING_URI"])
    train_run = line.split()[1]
    logged = {a.path for a in client.list_artifacts(train_run, "uncertainty/navhard")}
    assert {f"uncertainty/navhard/{f}" for f in (*FILES, "strata.json")} <= logged

    assert main(["evaluate", "--checkpoint", str(checkpoint), "--split", "navhard"]) == 0
    out = capsys.readouterr().out
    eval_run = out.strip().splitlines()[-1].split("MLflow run ")[1]
    _check_folder(run_dir / "evaluate" / checkpoint.stem / "uncertainty" / "navhard", scenes=2)
    run = client.get_run(eval_run)
    assert run.info.status == "FINISHED"
    assert run.data.tags["superad.checkpoint"] == str(checkpoint.resolve())
    assert run.data.tags["superad.source_run"] == train_run
    for name in ("navhard/EPDMS", "navhard/unc/ECE", *(f"navhard/unc/AUROC_{s}" for s in SIGNALS)):
        assert name in run.data.metrics, name
    logged = {a.path for a in client.list_artifacts(eval_run, "uncertainty/navhard")}
    assert {f"uncertainty/navhard/{f}" for f in (*FILES, "strata.json")} <= logged
    assert "tables" in {a.path for a in client.list_artifacts(eval_run)}
