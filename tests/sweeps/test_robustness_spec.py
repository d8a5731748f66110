"""The robustness study file: strict parsing, profile overrides, and the degraded configs it builds."""

from __future__ import annotations

import dataclasses
import os
from pathlib import Path

import pytest
from mlflow.tracking import MlflowClient

from superad.config import load_config
from superad.run_folder import train_root
from superad.sweeps.robustness import degraded_config, load_spec, study_checkpoints

STUDY = Path(__file__).resolve().parents[2] / "sweeps" / "robustness.yaml"


def test_study_file_covers_table3_rows_and_profiles() -> None:
    spec = load_spec(STUDY)
    assert spec.rows == ("bev", "bev_vector_unc", "bev_seg_unc", "full")
    assert spec.for_profile("cpu").severities == (0.0, 0.25, 0.5, 0.75, 1.0)
    assert spec.for_profile("smoke").severities == (0.0, 1.0)


@pytest.mark.parametrize(
    ("extra", "needle"),
    [
        ("kinds: [snow]", "kinds: 'snow'"),
        ("severities: [0.5, 0.2]", "ascending"),
        ("metrics: [FOO]", "metrics: 'FOO'"),
        ("colour: red", "colour"),
    ],
)
def test_bad_study_names_file_and_key(tmp_path: Path, extra: str, needle: str) -> None:
    path = tmp_path / "r.yaml"
    path.write_text(f"study: r\nsource_study: s\nrows: [bev]\n{extra}\n")
    with pytest.raises(ValueError, match=needle) as err:
        load_spec(path)
    assert str(path) in str(err.value)


def test_degraded_config_changes_only_the_scene_override() -> None:
    cfg = load_config("smoke", variant="full")
    copy = degraded_config(cfg, "fog", 0.5)
    assert copy.scenes.degradation_override.weather() == ("fog", 0.5)
    assert cfg.scenes.degradation_override is None
    assert copy.scenes.config_hash() != cfg.scenes.config_hash()
    assert (copy.perception, copy.planner, copy.data, copy.eval, copy.seed) == (
        cfg.perception,
        cfg.planner,
        cfg.data,
        cfg.eval,
        cfg.seed,
    )


def test_study_checkpoints_pick_each_rows_lowest_finished_seed(tmp_path: Path) -> None:
    client = MlflowClient(os.environ["MLFLOW_TRACKING_URI"])
    exp = client.create_experiment("robustness-lookup")
    tags = {"superad.sweep": "parent", "superad.study": "ablation-unc", "superad.profile": "smoke"}
    parent = client.create_run(exp, run_name="ablation-unc-smoke", tags=tags).info.run_id
    made: dict[tuple[str, int], Path] = {}
    for row, seed, status in [("bev", 1, "FINISHED"), ("bev", 0, "FINISHED"), ("full", 0, "FAILED"),
                              ("full", 2, "FINISHED")]:  # fmt: skip
        child = client.create_run(exp, tags={"mlflow.parentRunId": parent, "superad.param.row": row,
                                             "superad.param.seed": str(seed)}).info.run_id  # fmt: skip
        client.set_terminated(child, status)
        ckpt = train_root() / child / "checkpoints" / "best.ckpt"
        ckpt.parent.mkdir(parents=True)
        ckpt.write_bytes(b"x")
        made[(row, seed)] = ckpt
    cfg = load_config("smoke", variant="full")
    spec = dataclasses.replace(load_spec(STUDY), rows=("bev", "full"), seed=None)
    assert study_checkpoints(cfg, spec, "smoke") == {"bev": made[("bev", 0)], "full": made[("full", 2)]}
    # seed 0 of `full` failed: asking for it is an error naming the row, not a silent other seed.
    with pytest.raises(ValueError, match="row 'full'"):
        study_checkpoints(cfg, dataclasses.replace(spec, seed=0), "smoke")
